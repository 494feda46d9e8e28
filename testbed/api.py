"""The library calls behind ``import testbed``: a run and a sweep of a scenario given by
shipped name, path or as loaded, and a replay of a ROS 2 bag through its estimators. The
command line's ``testbed run``, ``testbed sweep`` and ``testbed replay`` do the same and write
their files besides (:mod:`testbed.cli.jobs`)."""

from __future__ import annotations

import os
from pathlib import Path

from testbed.config.types import Scenario
from testbed.core.errors import TestbedError
from testbed.evaluation.summary import SweepSummary
from testbed.experiments import sweep as sweeps
from testbed.loop.replay import ReplayResult
from testbed.loop.replay import replay as replay_stream
from testbed.loop.run import Progress, run_scenario
from testbed.loop.trace import RunResult
from testbed.outputs.bag_replay import BagTopics
from testbed.scenario.loading import find_scenario, load_scenario

ScenarioSource = Scenario | str | os.PathLike[str]


def _scenario_path(scenario: ScenarioSource) -> Path:
    if isinstance(scenario, Scenario):
        return scenario.path
    return find_scenario(scenario) if isinstance(scenario, str) else Path(scenario)


def run(scenario: ScenarioSource = "paper", seed: int | None = None,
        progress: Progress | None = None) -> RunResult:
    """One closed-loop run, headless.

    Parameters
    ----------
    scenario
        A :class:`~testbed.config.types.Scenario`, a shipped scenario's name (``"paper"``), or
        the path of a scenario file (a ``str`` that ends in ``.toml`` or holds a ``/``, or any
        ``os.PathLike``).
    seed
        The run's seed: it draws the robot, the sensors' noise, the start estimate and the
        planner's samples, each from a stream of its own. Default: the scenario's ``seed``.
    progress
        Called with a :class:`~testbed.loop.run.Status` as each plan begins and every tick.

    Returns
    -------
    RunResult
        Every trajectory, reading and plan of the run, and its :class:`RunSummary`
        (``result.summary``), the numbers ``testbed run`` prints and writes.
    """
    loaded = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return run_scenario(loaded, seed=seed, progress=progress)


def sweep(scenario: ScenarioSource, runs: int, out: str | os.PathLike[str],
          jobs: int | None = None, seed0: int = 0, resume: bool = False,
          keep_errors: bool = False) -> SweepSummary:
    """Runs of seeds ``seed0`` .. ``seed0 + runs - 1`` in ``jobs`` worker processes (default:
    one a core), each run's results written to the folder ``out`` as it finishes, then the
    sweep's ``summary.json``; with ``resume``, the runs already in ``out`` are kept, but those
    that ended in an error are run again (unless ``keep_errors``). A loaded
    scenario is run from its file (each worker reads it again). Returns the summary: per
    estimator its errors' means, ANEES and its 95% interval, and the paired comparisons of
    the in-loop estimator with each other one."""
    return sweeps.sweep(_scenario_path(scenario), runs, Path(out), jobs=jobs, seed0=seed0,
                        resume=resume, keep_errors=keep_errors)


def replay(bag: str | os.PathLike[str], scenario: ScenarioSource | None = None,
           seed: int | None = None, topics: BagTopics | None = None) -> ReplayResult:
    """A ROS 2 bag's encoder and lidar streams run through a scenario's estimators, with its
    world as the map (needs the ``ros`` extra).

    Parameters
    ----------
    bag
        The bag's folder, or its ``.mcap`` file.
    scenario
        As for :func:`run`; default: the scenario a testbed run's bag names.
    seed
        The estimators' start and streams; default: the bag's run's, else the scenario's.
    topics
        Which of the bag's topics hold what (:class:`~testbed.outputs.bag_replay.BagTopics`);
        default: a testbed bag's.

    Returns
    -------
    ReplayResult
        The estimates at each encoder reading, the truth, and the
        :class:`~testbed.evaluation.summary.ReplaySummary` (``result.summary``). A run's own
        bag replays to its estimates bit for bit.
    """
    from testbed.outputs.bag_replay import BagStream
    from testbed.sim.simulation import Simulation

    folder = Path(bag)
    loaded, seed = replayed_with(folder, scenario, seed)
    sim = Simulation(loaded, seed)  # the robot's drawing, as the run's software knows it
    geometry = sim.robot.nominal
    sim.close()
    stream = BagStream(folder, loaded, geometry, topics or BagTopics())
    return replay_stream(loaded, seed, stream.wheel_base, stream.noise, stream.arrivals(),
                         stream.truth_times, stream.truth, str(folder), stream.topics.truth,
                         geometry.wheel_radius)


def replayed_with(bag: Path, scenario: ScenarioSource | None = None,
                  seed: int | None = None) -> tuple[Scenario, int]:
    """The scenario and seed a replay of ``bag`` runs with (:func:`replay`), the bag checked
    for one that can be opened."""
    from testbed.outputs.bag import ros_available
    from testbed.outputs.bag_replay import check_bag_source, read_bag_facts

    if not ros_available():
        raise TestbedError("replay: reading ROS 2 bags needs the rosbags package: "
                           "pip install 'testbed[ros]'")
    check_bag_source(bag)
    if isinstance(scenario, Scenario) and seed is not None:  # nothing to ask the bag
        return scenario, seed
    facts = read_bag_facts(bag)
    if scenario is None:
        if facts.scenario is None:
            raise TestbedError(f"{bag}: names no scenario (it is not a testbed run's bag); "
                               "name one with --scenario")
        scenario = facts.scenario
    loaded = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return loaded, seed if seed is not None else (
        facts.seed if facts.seed is not None else loaded.seed)
