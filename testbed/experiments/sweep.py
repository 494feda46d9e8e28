"""Monte Carlo sweeps: one scenario over many seeds, in parallel, summarised.

``sweep(...)`` runs seeds ``seed0 .. seed0 + runs - 1`` of a scenario in worker processes. Each
run's results JSON (``run-seedN.json``) and its per-step NEES (``run-seedN.npz``) are written
to the output folder as soon as it finishes, atomically; a run that fails is recorded with its
error (``{"seed": N, "error": "..."}``, a worker that dies included) and the sweep carries on;
``resume`` skips the runs already there, of the same scenario and version (each run file keeps
the sweep's :func:`fingerprint`), and runs again those that ended in an error unless
``keep_errors``. ``summary.json`` then holds, per estimator, the mean and spread of its errors
and the ANEES consistency test (Bar-Shalom, Li & Kirubarajan 2001, section 5.4): at each time
step the NEES averaged over the N runs, over the steps all runs share, against the two-sided
95% chi-square interval ``chi2.ppf([0.025, 0.975], n N) / N`` for state dimension n; the
estimator counts as consistent when at least 90% of the steps lie inside. The in-loop estimator
is compared with every other on the same seeds (the share of seeds on which its position RMSE
is the lower, and the Wilcoxon signed-rank test of the paired differences).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import multiprocessing.process
import os
import signal
import traceback
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

import numpy as np

from testbed import __version__
from testbed.config.types import Scenario
from testbed.core.errors import Interrupted, TestbedError, printable
from testbed.core.files import MEGABYTE, read_text_bounded
from testbed.core.network import unreachable
from testbed.core.processes import end_with_parent
from testbed.core.stats import chi2_quantile
from testbed.evaluation.metrics import nees
from testbed.evaluation.summary import (
    AssociationSummary,
    Comparison,
    FailedRun,
    PerceptionSummary,
    ResultsFormatError,
    RunSummary,
    SweepEstimatorSummary,
    SweepSummary,
)
from testbed.loop.failures import plugin_failure
from testbed.loop.run import run_scenario
from testbed.outputs.export import atomic_path, write_json, write_trajectories
from testbed.scenario.loading import load_scenario, scenario_document

CONSISTENT_SHARE = 0.9  # share of steps inside the interval for a verdict of consistent
RUN_FILE_LIMIT = 64 * MEGABYTE  # a run's results are a few kilobytes
SweepProgress = Callable[[int, int], None]  # (runs done, runs in all)


def run_files(out: Path, seed: int) -> tuple[Path, Path]:
    return out / f"run-seed{seed}.json", out / f"run-seed{seed}.npz"


def bag_folder(bags: Path, seed: int) -> Path:
    """Where a sweep's ``--bag`` folder keeps the bag of the run with ``seed``."""
    return bags / f"seed{seed}"


@dataclass(frozen=True)
class RunRecord:
    """What one run of a sweep gives the driver to write: its results JSON (or its error) and
    its per-step NEES."""

    seed: int
    results: dict[str, Any]  # the results document, or {"seed": N, "error": "..."}
    arrays: dict[str, np.ndarray] | None  # times and each estimator's NEES; None if it failed


def run_one(scenario_path: str, seed: int, tum: str | None = None,
            vary_world: bool = False, bag: str | None = None) -> RunRecord:
    """Run one seed (a worker's task, in a local process or on a Ray node); with ``tum``, also
    write its trajectories and per-step CSV in ``tum/seedN/``; with ``bag``, the run as a ROS 2
    bag in the new folder ``bag/seedN``; with ``vary_world``, in a world generated from the
    seed. A failure is recorded, not raised: the sweep goes on."""
    scenario = None
    try:
        scenario = load_scenario(Path(scenario_path), world_seed=seed if vary_world else None)
        result = run_scenario(scenario, seed=seed)
        if tum is not None:
            folder = Path(tum) / f"seed{seed}"
            write_trajectories(result, folder, folder / "steps.csv")
        if bag is not None:
            from testbed.outputs.bag import write_bag  # rosbags is only loaded when asked

            write_bag(result, bag_folder(Path(bag), seed))
        arrays: dict[str, np.ndarray] = {"times": result.times}
        for name, estimate in result.estimates.items():
            P = result.covariances[name]
            arrays[f"{name}.nees"] = nees(result.truth, estimate, P, 2)
            arrays[f"{name}.nees3"] = nees(result.truth, estimate, P, 3)
        return RunRecord(seed, result.summary.to_json(), arrays)
    except Exception as err:  # recorded, and the sweep goes on
        failure = None if scenario is None or isinstance(err, TestbedError) else \
            plugin_failure(scenario, err)  # a plug-in's error: one line that names it
        detail = (str(failure) if failure is not None else printable(
            "".join(traceback.format_exception_only(type(err), err)).strip(), 2000))
        return RunRecord(seed, {"seed": seed, "error": detail}, None)


def fingerprint(scenario_path: Path, scenario: Scenario, vary: tuple[str, ...] = ()) -> str:
    """What made a sweep's runs, as a SHA-256: the scenario as its files say it (``extends``
    resolved), its world's and its calibration's files (``scenario``: the file loaded), and
    the testbed's version. Each run file keeps it, so that ``--resume`` never mixes runs of
    different scenarios or code."""
    digest = hashlib.sha256()
    digest.update(json.dumps(scenario_document(scenario_path), sort_keys=True,
                             default=str).encode("utf-8"))
    for path in (scenario.world.path, scenario.estimators.calibration):
        if path is not None:
            digest.update(Path(path).read_bytes())
    digest.update(__version__.encode("utf-8"))
    digest.update(",".join(vary).encode("utf-8"))  # what varies with the seed
    return digest.hexdigest()


def write_run(out: Path, record: RunRecord) -> None:
    """Write one run's files (by the driver, as its task completes): the NEES first, then the
    results JSON, each atomically, so a results file on disk always has its NEES beside it."""
    json_path, npz_path = run_files(out, record.seed)
    if record.arrays is not None:
        with atomic_path(npz_path) as tmp, tmp.open("wb") as handle:
            # numpy's stub would take an array named allow_pickle for that keyword
            np.savez(handle, **record.arrays)  # type: ignore[arg-type]
    write_json(json_path, record.results)


def _done(out: Path, seed: int, made_by: str, keep_errors: bool = False) -> bool:
    """Whether a resumed sweep has this seed's run already: its file there, readable, of this
    scenario and version (a file of another is a one-line error: nothing is mixed), with its
    NEES beside it, every estimator's. An empty or unreadable file (a FIFO, too large, nested
    too deep), or one that is not a run's results, is run again; so is a run that ended in an
    error (a worker killed, say), unless ``keep_errors``."""
    json_path, npz_path = run_files(out, seed)
    if not json_path.is_file():
        return False
    try:
        data = json.loads(read_text_bounded(json_path, RUN_FILE_LIMIT))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    if not isinstance(data, dict):
        return False
    if data.get("fingerprint") != made_by:
        raise TestbedError(f"{json_path}: --resume: this run was made by another scenario or "
                           f"testbed version (its fingerprint differs); resume into the folder "
                           f"it came from, or use a fresh --out")
    if "error" in data:
        return keep_errors
    try:
        results = RunSummary.from_json(data)  # its fingerprint is no field: left alone
        if not npz_path.is_file():  # a FIFO would block np.load
            return False
        with np.load(npz_path) as arrays:
            for key in arrays.files:
                arrays[key]
            needed = {"times", *(f"{name}.{field}" for name in results.estimators
                                 for field in ("nees", "nees3"))}
            if not needed <= set(arrays.files):
                return False
    except (ResultsFormatError, OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False  # half a run, or not one: it runs again
    return True


Task = tuple[str, int, str | None, bool, str | None]  # run_one's arguments


def _worker(connection: Connection, task: Task) -> None:
    """One run in a worker process of its own, which ends with the driver however the driver
    ends (:func:`testbed.core.processes.end_with_parent`), and sends its record back."""
    end_with_parent()
    connection.send(run_one(*task))
    connection.close()
    os._exit(0)  # now: a thread a plug-in left running does not keep the worker, nor its driver


def _death(process: multiprocessing.process.BaseProcess) -> str:
    code = process.exitcode
    if code is not None and code < 0:
        try:
            return f"its worker process was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"its worker process was killed by signal {-code}"
    return f"its worker process ended with exit code {code} before it reported"


def _run_local(tasks: list[Task], jobs: int | None,
               done: Callable[[Task, RunRecord], None]) -> None:
    """Each run in a worker process of its own, ``jobs`` at a time; ``done`` gets each task
    with its record as it finishes. A worker that dies (killed, out of memory) is that run's
    failure, and the sweep goes on with a fresh one; an interrupt ends every worker at once,
    the runs finished so far kept."""
    # fork: workers start fast, and none has touched OMPL's RNG (each plan forks again)
    context = multiprocessing.get_context("fork")
    pending = list(tasks)
    running: dict[Connection, tuple[multiprocessing.process.BaseProcess, Task]] = {}
    process: multiprocessing.process.BaseProcess
    try:
        while pending or running:
            while pending and len(running) < (jobs or multiprocessing.cpu_count()):
                task = pending.pop(0)
                receive, send = context.Pipe(duplex=False)
                process = context.Process(target=_worker, args=(send, task))  # its plans fork
                process.start()
                send.close()
                running[receive] = (process, task)
            ready = wait([*running, *(process.sentinel for process, _ in running.values())])
            for connection in list(running):
                process, task = running[connection]
                if connection not in ready and process.sentinel not in ready:
                    continue
                seed = task[1]
                try:
                    record = connection.recv()
                except (EOFError, OSError):  # it died before it could report
                    process.join()
                    record = RunRecord(seed, {"seed": seed, "error": _death(process)}, None)
                connection.close()
                process.join()
                del running[connection]
                done(task, record)
    finally:
        for process, _ in running.values():
            process.kill()
        for process, _ in running.values():
            process.join()


def _run_on_ray(tasks: list[Task], address: str | None,
                done: Callable[[Task, RunRecord], None]) -> None:
    """Each run a Ray task of one CPU, on the cluster at ``address`` (None: a Ray already
    initialised in this process, else a local one). The scenario's files must be at the same
    paths on every node (a shared file system or the same checkout)."""
    try:
        import ray
    except ImportError:
        raise TestbedError("--executor ray needs Ray: pip install '.[ray]'") from None
    started = not ray.is_initialized()
    if started and address is not None:
        _check_reachable(address)
    if started:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise TestbedError(f"--address: cannot reach a Ray cluster at {address}: "
                               f"{err}") from None
    try:
        # Any: Ray's typed overloads count run_one's parameters without their defaults
        remote: Any = ray.remote(num_cpus=1)(run_one)
        pending = {remote.remote(*task): task for task in tasks}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            seed = task[1]
            try:
                record = ray.get(ready[0])
            except ray.exceptions.RayError as err:  # the worker died (killed, out of memory)
                record = RunRecord(seed, {"seed": seed, "error": f"{type(err).__name__}: "
                                          f"{str(err).splitlines()[0]}"}, None)
            done(task, record)
    finally:
        if started:
            ray.shutdown()


def _check_reachable(address: str) -> None:
    """A one-line error for a ``host:port`` (or ``ray://host:port``) nothing answers at, before
    Ray would keep retrying it for minutes; other forms (``auto``) are Ray's to resolve."""
    why = unreachable(address)
    if why is not None:
        raise TestbedError(f"--address: nothing answers at {address} ({why}); "
                           "start the cluster with `ray start --head` there")


EXECUTORS = ("local", "ray")
VARIES = ("world",)


def _fixes_the_route(scenario_path: Path) -> bool:
    """Whether the scenario (``extends`` resolved) gives its own start or goal."""
    document = scenario_document(scenario_path)
    return "start" in document or "goal" in document


def sweep(scenario_path: Path, runs: int, out: Path, jobs: int | None = None, seed0: int = 0,
          resume: bool = False, progress: SweepProgress | None = None,
          tum_dir: Path | None = None, executor: str = "local",
          address: str | None = None, vary: tuple[str, ...] = (),
          keep_errors: bool = False, bag_dir: Path | None = None) -> SweepSummary:
    """Run the sweep and write ``summary.json``; returns the summary. With ``bag_dir``, each
    run is also written as a ROS 2 bag, ``bag_dir/seedN`` (:mod:`testbed.outputs.bag`).
    ``executor`` is ``"local"`` (``jobs`` worker processes) or ``"ray"`` (a task per run on
    the Ray cluster at ``address``); the runs' results are the same either way. ``vary`` names
    what each seed draws anew besides the noise and the robot: ``("world",)``, a generated
    world per seed.
    ``resume`` keeps the runs already in ``out`` and runs again those that ended in an error,
    unless ``keep_errors``."""
    if executor not in EXECUTORS:
        raise TestbedError(f"--executor: must be one of {', '.join(EXECUTORS)}, not {executor!r}")
    if executor == "ray" and tum_dir is not None:
        raise TestbedError("--tum: writes on the workers' disks; use it with --executor local")
    if executor == "ray" and bag_dir is not None:
        raise TestbedError("--bag: writes on the workers' disks; use it with --executor local")
    if executor == "local" and address is not None:
        raise TestbedError("--address: is for --executor ray")
    if keep_errors and not resume:
        raise TestbedError("--keep-errors: is for --resume (it keeps the runs that ended in an "
                           "error)")
    for thing in vary:
        if thing not in VARIES:
            raise TestbedError(f"--vary: must be one of {', '.join(VARIES)}, not {thing!r}")
    vary_world = "world" in vary
    # a bad scenario fails here, once, before any worker starts
    loaded = load_scenario(scenario_path, world_seed=seed0 if vary_world else None)
    if vary_world and _fixes_the_route(scenario_path):
        raise TestbedError(f"{scenario_path}: start: --vary world draws a new world per seed, "
                           "so start and goal must be left to its generator (leave both out)")
    made_by = fingerprint(scenario_path, loaded, vary)
    seeds = list(range(seed0, seed0 + runs))
    todo = [s for s in seeds if not (resume and _done(out, s, made_by, keep_errors))]
    finished = len(seeds) - len(todo)
    if bag_dir is not None:
        _check_bags(bag_dir, todo)
    out.mkdir(parents=True, exist_ok=True)
    if progress is not None:
        progress(finished, len(seeds))

    def done(task: Task, record: RunRecord) -> None:
        nonlocal finished
        write_run(out, RunRecord(record.seed, {**record.results, "fingerprint": made_by},
                                 record.arrays))
        finished += 1
        if progress is not None:
            progress(finished, len(seeds))

    if todo:
        tum = None if tum_dir is None else str(tum_dir)
        bags = None if bag_dir is None else str(bag_dir)
        tasks: list[Task] = [(str(scenario_path), seed, tum, vary_world, bags) for seed in todo]
        try:
            if executor == "ray":
                _run_on_ray(tasks, address, done)
            else:
                _run_local(tasks, jobs, done)
        except KeyboardInterrupt:
            if not finished:
                raise
            raise Interrupted(f"{finished} of {len(seeds)} runs are in {out} (--resume runs "
                              "the rest)") from None
    summary = summarize(out, seeds)
    write_json(out / "summary.json", summary.to_json())
    return summary


def _check_bags(bag_dir: Path, seeds: list[int]) -> None:
    """Refuse, before any run, a bag a run would write that is there already (on
    ``--resume`` too: a bag is never written over), or a missing ``rosbags``."""
    from testbed.outputs.bag import check_bag_target, ros_available

    if not ros_available():
        check_bag_target(bag_dir)  # says what to install
    bag_dir.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        check_bag_target(bag_folder(bag_dir, seed))


def anees_test(per_run: list[np.ndarray], dims: int) -> dict[str, Any]:
    """ANEES over the steps all runs share, its 95% interval for N runs, and the verdict."""
    steps = min(len(a) for a in per_run)
    runs = len(per_run)
    averaged = np.mean([a[:steps] for a in per_run], axis=0)
    low, high = chi2_quantile([0.025, 0.975], dims * runs) / runs
    inside = float(np.mean((averaged >= low) & (averaged <= high)))
    return {"anees": float(np.mean(averaged)), "low": float(low), "high": float(high),
            "in_bounds": inside, "consistent": inside >= CONSISTENT_SHARE,
            "series": averaged}


def _mean_std(values: list[float]) -> tuple[float, float]:
    array = np.array(values, dtype=float)
    return float(array.mean()), float(array.std(ddof=1)) if len(array) > 1 else 0.0


def compare(ours: str, other: str, results: list[RunSummary]) -> Comparison:
    """Paired comparison of two estimators' position RMSE over the runs."""
    from scipy.stats import wilcoxon  # here: only a comparison needs scipy.stats

    a = np.array([r.estimators[ours].rmse_pos for r in results])
    b = np.array([r.estimators[other].rmse_pos for r in results])
    p_value = float(wilcoxon(a, b).pvalue) if np.any(a != b) and len(a) > 1 else 1.0
    return Comparison(ours, other, float(np.mean(a < b)), p_value)


def summarize(out: Path, seeds: list[int]) -> SweepSummary:
    """The sweep's summary from the run files in ``out``."""
    results: list[RunSummary] = []
    failed: list[FailedRun] = []
    nees_runs: list[dict[str, np.ndarray]] = []
    for seed in seeds:
        json_path, npz_path = run_files(out, seed)
        data = json.loads(read_text_bounded(json_path, RUN_FILE_LIMIT))
        data.pop("fingerprint", None)
        if "error" in data:
            failed.append(FailedRun(seed, data["error"]))
            continue
        results.append(RunSummary.from_json(data))
        with np.load(npz_path) as arrays:
            nees_runs.append({k: arrays[k] for k in arrays.files})
    if not results:
        return SweepSummary(runs=0, failed=failed, seeds=seeds)
    names = list(results[0].estimators)
    estimators: dict[str, SweepEstimatorSummary] = {}
    series: dict[str, np.ndarray] = {}
    for name in names:
        rows = [r.estimators[name] for r in results]
        stats: dict[str, Any] = {}
        for key in ("rmse_pos", "mae_x", "mae_y", "mae_theta", "cpu_s"):
            stats[f"{key}_mean"], stats[f"{key}_std"] = _mean_std([getattr(e, key)
                                                                   for e in rows])
        for field, prefix, dims in (("nees", "anees", 2), ("nees3", "anees3", 3)):
            test = anees_test([n[f"{name}.{field}"] for n in nees_runs], dims)
            series[f"{name}.{prefix}"] = test.pop("series")
            stats[prefix] = test["anees"]
            for key in ("low", "high", "in_bounds", "consistent"):
                stats[f"{prefix}_{key}"] = test[key]
        for key, out_key in (("rpe_trans_m", "rpe_trans_m_mean"),
                             ("rpe_rot_rad", "rpe_rot_rad_mean"), ("nis_mean", "nis_mean"),
                             ("nis_in_bounds", "nis_in_bounds")):
            stats[out_key] = _mean_of_known([getattr(e, key) for e in rows])
        keys = dict.fromkeys(key for e in rows for key in e.diagnostics)
        stats["diagnostics"] = {key: float(np.mean([e.diagnostics[key].mean for e in rows
                                                    if key in e.diagnostics]))
                                for key in keys}
        stats["association"] = _pairings_together([e.association for e in rows])
        estimators[name] = SweepEstimatorSummary(**stats)
    ours = results[0].estimator_in_loop
    comparisons = {f"{ours}_vs_{other}": compare(ours, other, results)
                   for other in names if other != ours}
    arrived = [r.time_to_goal_s for r in results if r.time_to_goal_s is not None]
    _write_anees_csv(out / "anees.csv", nees_runs[0]["times"], series)
    return SweepSummary(
        runs=len(results), failed=failed, seeds=seeds, scenario=results[0].scenario,
        estimators=estimators, comparisons=comparisons,
        goal_rate=float(np.mean([r.goal_reached for r in results])),
        collisions=int(sum(r.collisions for r in results)),
        people_collisions=int(sum(r.people_collisions for r in results)),
        time_to_goal_mean_s=float(np.mean(arrived)) if arrived else None,
        optimal_path_m=_mean_of_known([r.optimal_path_m for r in results]),
        spl_mean=_mean_of_known([r.spl for r in results]),
        path_jerk_mean=float(np.mean([r.path_jerk for r in results])),
        path_curvature_mean=float(np.mean([r.path_curvature for r in results])),
        min_clearance_m=float(min(r.min_clearance_m for r in results)),
        perception=_perception_together([r.perception for r in results]))


def _perception_together(runs: list[PerceptionSummary | None]) -> PerceptionSummary | None:
    """The runs' perception counts added up (None if a run has none: results of an older
    testbed)."""
    if not runs or any(run is None for run in runs):
        return None
    known = [run for run in runs if run is not None]
    return PerceptionSummary(known[0].detector,
                             *(sum(getattr(run, key) for run in known)
                               for key in ("detections", "true_detections", "missed",
                                           "false_detections")))


def _pairings_together(runs: list[AssociationSummary | None]) -> AssociationSummary | None:
    """One estimator's association counts over the runs added up (None if a run has none)."""
    if not runs or any(run is None for run in runs):
        return None
    known = [run for run in runs if run is not None]
    counts = {key: sum(getattr(run, key) for run in known)
              for key in ("correct", "wrong", "missed", "false_accepted", "capped")}
    return AssociationSummary(known[0].method, **counts)


def _mean_of_known(values: list[float | None]) -> float | None:
    """The mean of the values that are not None; None if none is."""
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def _write_anees_csv(path: Path, times: np.ndarray, series: dict[str, np.ndarray]) -> None:
    steps = min(len(v) for v in series.values())
    names = sorted(series)
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8") as handle:
        handle.write(",".join(["t", *names]) + "\n")
        for k in range(steps):
            handle.write(",".join([f"{times[k]:.3f}", *(f"{series[n][k]:.6g}" for n in names)])
                         + "\n")
