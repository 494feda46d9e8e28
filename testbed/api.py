"""The library calls behind ``import testbed``: a run and a sweep of a scenario given by
shipped name, path or as loaded. The command line's ``testbed run`` and ``testbed sweep`` do
the same and write their files besides (:mod:`testbed.cli.jobs`)."""

from __future__ import annotations

import os
from pathlib import Path

from testbed.config.types import Scenario
from testbed.evaluation.summary import SweepSummary
from testbed.experiments import sweep as sweeps
from testbed.loop.run import Progress, run_scenario
from testbed.loop.trace import RunResult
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
