"""What the command line does, as library calls: run a scenario and write its outputs,
validate worlds, record a world. Each command-line verb calls one function here."""

from __future__ import annotations

import contextlib
import functools
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from testbed.config import resources
from testbed.config.fields import INTEGER_LIMIT
from testbed.config.types import FollowerParams, Scenario, World
from testbed.core.errors import ConfigError, Interrupted, TestbedError
from testbed.core.files import file_kind
from testbed.evaluation.coverage import (
    Coverage,
    CoverageLimits,
    LidarMount,
    coverage_lines,
    coverage_problems,
    route_coverage,
)
from testbed.evaluation.summary import SweepSummary
from testbed.experiments.sweep import sweep
from testbed.loop.estimation import PluginStateError
from testbed.loop.failures import plugin_failure
from testbed.loop.navigation import Navigation
from testbed.loop.replay import ReplayResult
from testbed.loop.run import ClosedLoop, Progress, RunResult
from testbed.outputs.bag_replay import BagTopics
from testbed.outputs.export import TEMPORARY_NAME_EXTRA, write_json, write_trajectories
from testbed.scenario.loading import files_read, find_scenario, load_scenario, run_name_problem
from testbed.sim.robot import RobotGeometry
from testbed.sim.simulation import Simulation
from testbed.worlds.loading import MAX_NAME, load_world, world_files_read

T = TypeVar("T")


def _writing(path: Path | None, write: Callable[[], T]) -> T:
    """Run ``write`` and return what it returns, turning an OS error into a one-line
    TestbedError about the file."""
    try:
        return write()
    except OSError as err:
        raise TestbedError(f"{err.filename or path}: cannot write: "
                           f"{err.strerror or err}") from None


def check_writable(path: Path, folder: bool = False) -> None:
    """Before anything runs: that ``path`` (a file, or with ``folder`` a directory) could be
    written, so that a run is not lost at its end. A one-line TestbedError if not."""
    path = Path(path)
    too_long = _too_long_part(path, folder)
    if too_long is not None:
        raise TestbedError(f"{path}: cannot write: {too_long}")
    try:
        if not folder and path.is_dir():
            raise TestbedError(f"{path}: cannot write: it is a directory")
        if folder and path.exists() and not path.is_dir():
            raise TestbedError(f"{path}: cannot write: it is a file, not a directory")
        ancestor = path if folder and path.is_dir() else path.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise TestbedError(f"{path}: cannot write: {ancestor} is not a directory")
    except OSError as err:  # a name the system refuses to look up
        raise TestbedError(f"{path}: cannot write: {err.strerror or err}") from None
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise TestbedError(f"{path}: cannot write: {ancestor} is not writable")


def check_distinct(outputs: dict[str, Path | None],
                   inputs: Iterable[tuple[str, Path | None]] = ()) -> None:
    """:func:`check_outputs` for files only, given by flag."""
    check_outputs([(flag, path, False) for flag, path in outputs.items() if path is not None],
                  inputs)


Output = tuple[str, Path, bool]  # the flag that names it, its path, and whether a folder


def check_outputs(outputs: Iterable[Output],
                  inputs: Iterable[tuple[str, Path | None]] = ()) -> None:
    """Before anything runs, the one check of what a command will write: that each output
    could be written (:func:`check_writable`), is a regular file (a folder, for a folder) or
    absent, never a device, a named pipe or a socket, which an atomic write would replace by a
    file; that no two are one file; and that none is one of the ``inputs`` (what each is, and
    its path: every file the command reads). A one-line TestbedError if not."""
    taken = {os.path.realpath(path): what for what, path in inputs if path is not None}
    for flag, path, folder in outputs:
        check_writable(path, folder)
        kind = _kind(path)
        if kind is not None:
            raise TestbedError(f"{flag} {path}: is {kind}, not a "
                               f"{'folder' if folder else 'file'}; name a file to write")
        key = os.path.realpath(path)
        if key in taken:
            raise TestbedError(f"{flag} {path}: is {taken[key]}; each output needs a file of "
                               "its own")
        taken[key] = f"also {flag}'s {'folder' if folder else 'file'}"


def _kind(path: Path) -> str | None:
    """What ``path`` is if it is there and neither a regular file nor a folder (a device, a
    named pipe, a socket), else None."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    return file_kind(mode)


NAME_MAX = 255  # bytes in a file name, on Linux, macOS and Windows file systems alike


def _too_long_part(path: Path, folder: bool) -> str | None:
    """What is wrong if a part of ``path`` is a name too long for the file system, or a file's
    name leaves no room for the temporary name it is first written under; else None."""
    for part in path.parts[:-1] if not folder else path.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            return f"a folder's name is longer than {NAME_MAX} bytes"
    room = NAME_MAX - TEMPORARY_NAME_EXTRA  # it is written under a temporary name first
    if not folder and len(os.fsencode(path.name)) > room:
        return f"the file's name is longer than the {room} bytes it may have here"
    return None


def default_json_path(scenario_name: str, seed: int) -> Path:
    return Path("results") / f"{scenario_name}-seed{seed}.json"


def _result_outputs(loaded: Scenario, json_path: Path, record: Path | None,
                    csv_path: Path | None, tum_dir: Path | None) -> list[Output]:
    """What a run or a replay of ``loaded`` will write: the results JSON, the recording, the
    per-step CSV, the TUM folder and each of its files."""
    outputs: list[Output] = [("--json", json_path, False)]
    outputs += [(flag, path, False) for flag, path in (("--record", record), ("--csv", csv_path))
                if path is not None]
    if tum_dir is not None:
        outputs.append(("--tum", tum_dir, True))
        outputs += [("--tum", tum_dir / f"{name}.tum", False)
                    for name in ("truth", *(spec.name for spec in loaded.estimators.run))]
    return outputs


@contextlib.contextmanager
def _plugins_named(loaded: Scenario) -> Iterator[None]:
    """A plug-in's failure inside as one line naming the plug-in and the scenario's field:
    a state the run cannot go on from, or an exception of its own."""
    try:
        yield
    except PluginStateError as err:
        raise ConfigError(loaded.path, f"estimators.{err.estimator}", f"the plug-in "
                          f"{err.estimator}: {err.problem}") from None
    except Exception as err:
        failure = None if isinstance(err, TestbedError) else plugin_failure(loaded, err)
        if failure is None:
            raise
        raise failure from None


def run_job(scenario: str | None, seed: int | None = None, record: Path | None = None,
            json_path: Path | None = None, tum_dir: Path | None = None,
            progress: Progress | None = None, csv_path: Path | None = None,
            viewer: str | None = None, bag: Path | None = None) -> tuple[RunResult, Path]:
    """Load a scenario (shipped name or path; None: the default), run it, and write the
    results JSON (default ``results/NAME-seedN.json``), the TUM trajectories, the per-step
    CSV and the ROS 2 bag (a new folder, :mod:`testbed.outputs.bag`). The recording (to the
    file ``record``, to the viewer at the gRPC URL ``viewer``, or both) streams while the run
    runs; a run that fails or is interrupted leaves it valid up to that point. Returns the
    result and where the JSON went."""
    _check_seed(seed)
    loaded = load_scenario(find_scenario(scenario))
    json_path = json_path or default_json_path(loaded.name,
                                               loaded.seed if seed is None else seed)
    outputs = _result_outputs(loaded, json_path, record, csv_path, tum_dir)
    if bag is not None:
        from testbed.outputs.bag import check_bag_target

        check_bag_target(bag)
        outputs.append(("--bag", bag, True))
    check_outputs(outputs, files_read(loaded))
    with _plugins_named(loaded), ClosedLoop(loaded, seed, progress=progress) as loop:
        recorder = None
        if record is not None or viewer is not None:
            from testbed.outputs.recording import RunRecorder  # rerun is only loaded when asked

            recorder = _writing(record, lambda: RunRecorder(loop, record, viewer))
        try:
            loop.run(None if recorder is None else recorder.tick)
            result = loop.result()
        except BaseException as err:
            if recorder is not None:
                _writing(record or json_path, functools.partial(recorder.stop, err))
                if isinstance(err, KeyboardInterrupt) and record is not None:
                    raise Interrupted(f"the recording up to then is in {record}") from None
            raise
        unrecorded = None  # the recording's own failure: the results are written first
        if recorder is not None:
            try:
                _writing(record or json_path, lambda: recorder.finish(result))
            except TestbedError as err:
                unrecorded = err
    _writing(json_path, lambda: write_json(json_path, result.summary.to_json()))
    _writing(tum_dir or csv_path or json_path,
             lambda: write_trajectories(result, tum_dir, csv_path))
    if bag is not None:
        from testbed.outputs.bag import write_bag  # rosbags is only loaded when asked

        _writing(bag, lambda: write_bag(result, bag))
    if unrecorded is not None:
        raise TestbedError(f"{unrecorded}; the results are in {json_path}")
    return result, json_path


def default_replay_json_path(scenario_name: str, seed: int) -> Path:
    return Path("results") / f"{scenario_name}-replay-seed{seed}.json"


def replay_job(bag: Path, scenario: str | None = None, seed: int | None = None,
               json_path: Path | None = None, record: Path | None = None,
               tum_dir: Path | None = None, csv_path: Path | None = None,
               topics: BagTopics | None = None) -> tuple[ReplayResult, Path]:
    """Replay a ROS 2 bag (its folder, or its .mcap file) through a scenario's estimators
    (shipped name or path; None: the one the bag names) with ``seed`` (None: the bag's, else
    the scenario's), the bag's topics as ``topics`` names them, and write the results JSON
    (default ``results/NAME-replay-seedN.json``), the TUM trajectories, the per-step CSV and
    the recording. Nothing is written unless the whole bag replays. Returns the result and
    where the JSON went."""
    from testbed.api import replay, replayed_with

    _check_seed(seed)
    loaded, seed = replayed_with(bag, scenario, seed)
    json_path = json_path or default_replay_json_path(loaded.name, seed)
    outputs = _result_outputs(loaded, json_path, record, csv_path, tum_dir)
    bag_files = [bag] if bag.is_file() else sorted(bag.iterdir())
    check_outputs(outputs, [*files_read(loaded), *(("the bag's file", f) for f in bag_files)])
    with _plugins_named(loaded):
        result = replay(bag, loaded, seed, topics)
    _writing(json_path, lambda: write_json(json_path, result.summary.to_json()))
    _writing(tum_dir or csv_path or json_path,
             lambda: write_trajectories(result, tum_dir, csv_path))
    if record is not None:
        from testbed.outputs.recording import write_replay_recording  # rerun only when asked

        _writing(record, lambda: write_replay_recording(record, result))
    return result, json_path


MAX_SWEEP_RUNS = 1_000_000
SWEEP_FILES = r"summary\.json|anees\.csv|run-seed\d+\.(json|npz)"  # what a sweep writes in --out
SWEEP_TUM = r"seed\d+/[^/]+\.(tum|csv)"  # and in --tum


def sweep_job(scenario: str | None, runs: int, out: Path, jobs: int | None = None,
              seed0: int = 0, resume: bool = False,
              progress: Callable[[int, int], None] | None = None,
              tum_dir: Path | None = None, executor: str = "local",
              address: str | None = None, vary: tuple[str, ...] = (),
              keep_errors: bool = False, bag_dir: Path | None = None) -> SweepSummary:
    """Run a Monte Carlo sweep of a scenario (shipped name or path) into ``out``, in local
    worker processes or as Ray tasks (``executor = "ray"``, on the cluster at ``address``);
    ``vary = ("world",)`` draws a generated world per seed; ``bag_dir`` gets each run as a
    ROS 2 bag, ``bag_dir/seedN``. With ``resume``, the runs that
    ended in an error run again unless ``keep_errors``."""
    if not 1 <= runs <= MAX_SWEEP_RUNS:
        raise TestbedError(f"--runs: must be from 1 to {MAX_SWEEP_RUNS}, not {runs}")
    if jobs is not None and jobs < 1:
        raise TestbedError(f"--jobs: must be at least 1, not {jobs}")
    if not 0 <= seed0 <= INTEGER_LIMIT - runs:
        raise TestbedError(f"--seed0: must be a non-negative integer, and --seed0 + --runs at "
                           f"most 2^63, not {seed0}")
    if executor == "ray" and jobs is not None:
        raise TestbedError("--jobs: is for --executor local; Ray runs a task on each CPU of "
                           "its cluster")
    path = find_scenario(scenario)
    outputs: list[Output] = [("--out", out, True)]
    if tum_dir is not None:
        outputs.append(("--tum", tum_dir, True))
    if bag_dir is not None:
        outputs.append(("--bag", bag_dir, True))
    inputs = files_read(load_scenario(path))
    check_outputs(outputs, inputs)
    for flag, folder, written in (("--out", out, SWEEP_FILES), ("--tum", tum_dir, SWEEP_TUM)):
        if folder is None:
            continue
        for what, file in inputs:  # a file it reads, where it will write one of its own
            inside = os.path.relpath(os.path.realpath(file), os.path.realpath(folder))
            if re.fullmatch(written, Path(inside).as_posix()):
                raise TestbedError(f"{flag} {folder}: the sweep writes {inside} there, which "
                                   f"is {what}; each output needs a file of its own")
    try:
        return sweep(path, runs, out, jobs, seed0, resume, progress, tum_dir, executor,
                     address, vary, keep_errors, bag_dir)
    except OSError as err:  # named: a run's file there that is a named pipe, say
        raise TestbedError(f"{err.filename or out}: cannot write: {err.strerror or err}") from None


def sweep_failures(scenario: str | None, out: Path, summary: SweepSummary) -> list[str]:
    """The scenario's expectations a sweep did not meet, a line each: those on a run's
    results checked on each of its runs (``seed N: ...``), those on a sweep's summary on the
    summary."""
    import json

    from testbed.evaluation.expect import check
    from testbed.experiments.sweep import run_files

    expect = load_scenario(find_scenario(scenario)).expect
    lines = []
    for seed in summary.seeds:
        results = json.loads(run_files(out, seed)[0].read_text(encoding="utf-8"))
        if "error" not in results:
            lines += [f"seed {seed}: {f.line()}" for f in check(expect, results, "run")]
    lines += [f"sweep: {f.line()}" for f in check(expect, summary.to_json(), "sweep")]
    return lines


MAX_CHECK_SEEDS = 1000


def check_job(paths: list[str], seeds: int, jobs: int | None = None,
              junit: Path | None = None,
              progress: Callable[[int, int], None] | None = None) -> tuple[list[Any], Path | None]:
    """``testbed check``: run the scenarios under ``paths`` at ``seeds`` seeds, judge each
    by its expectations, and write the JUnit report (``junit``)."""
    import time

    from testbed.experiments.suite import Case, load_entries, run_suite, write_junit

    if not 1 <= seeds <= MAX_CHECK_SEEDS:
        raise TestbedError(f"--seeds: must be from 1 to {MAX_CHECK_SEEDS}, not {seeds}")
    if jobs is not None and jobs < 1:
        raise TestbedError(f"--jobs: must be at least 1, not {jobs}")
    began = time.perf_counter()
    if junit is not None:
        check_writable(junit)
    entries = load_entries(paths)
    if junit is not None:
        check_distinct({"--junit": junit},
                       [(what, path) for entry in entries
                        for what, path in (("a scenario file", entry.path), *entry.files)])
    cases: list[Case] = []
    try:
        run_suite(entries, seeds, jobs, progress, cases)
    except KeyboardInterrupt:
        if junit is None:
            raise
        _writing(junit, lambda: write_junit(junit, cases, time.perf_counter() - began))
        raise Interrupted(f"the JUnit report of the {sum(c.ran for c in cases)} cases run is "
                          f"in {junit}") from None
    if junit is not None:
        _writing(junit, lambda: write_junit(junit, cases, time.perf_counter() - began))
    return cases, junit


def compare_job(baseline: Path, candidate: Path, metric: str = "rmse_pos",
                alpha: float = 0.05, margin: float = 0.05, markdown_path: Path | None = None,
                json_path: Path | None = None) -> tuple[Any, Path, Path]:
    """``testbed compare``: the regression gate between two sweep folders; writes its Markdown
    and JSON (default: ``compare.md`` and ``compare.json`` in the candidate's folder) and
    returns its :class:`testbed.evaluation.compare.Outcome` with their paths."""
    from testbed.evaluation.compare import check_arguments, compare, document, markdown

    check_arguments(metric, alpha, margin)
    markdown_path = markdown_path or candidate / "compare.md"
    json_path = json_path or candidate / "compare.json"
    check_distinct({"--markdown": markdown_path, "--json": json_path},
                   [(f"a run's results in {folder}", path) for folder in (baseline, candidate)
                    if folder.is_dir() for path in folder.glob("run-seed*")])
    outcome = compare(baseline, candidate, metric, alpha, margin)
    text = markdown(outcome, metric, alpha, margin, (baseline, candidate))
    results = document(outcome, metric, alpha, margin, (baseline, candidate))
    from testbed.outputs.export import atomic_text

    def write() -> None:
        with atomic_text(markdown_path) as handle:
            handle.write(text)
        write_json(json_path, results)

    _writing(markdown_path, write)
    return outcome, markdown_path, json_path


MAX_CALIBRATION_RUNS = 1000


def _check_calibration_counts(runs: int, jobs: int | None) -> None:
    if not 1 <= runs <= MAX_CALIBRATION_RUNS:
        raise TestbedError(f"--runs: must be from 1 to {MAX_CALIBRATION_RUNS}, not {runs}")
    if jobs is not None and jobs < 1:
        raise TestbedError(f"--jobs: must be at least 1, not {jobs}")


def calibrate_job(scenario: str | None, out: Path, runs: int, jobs: int | None = None,
                  progress: Callable[[int, int], None] | None = None) -> Path:
    """Calibrate a scenario's robot and lidar (``testbed calibrate``) into the file ``out``."""
    from testbed.experiments.calibrate import calibrate, write_calibration

    _check_calibration_counts(runs, jobs)
    if out.is_dir():
        raise TestbedError(f"--out: {out} is a folder; name the calibration file to write")
    path = find_scenario(scenario)
    # the calibration the scenario names is what this makes: the one file it may replace
    check_distinct({"--out": out}, files_read(load_scenario(path, calibrated=False)))
    found = calibrate(path, runs, jobs, progress)
    _writing(out, lambda: write_calibration(found, out))
    return out


def calibrate_shipped_job(runs: int, jobs: int | None = None,
                          progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Regenerate every shipped calibration file from the shipped scenario of its name."""
    from testbed.experiments.calibrate import calibrate, shipped_calibrations, write_calibration

    _check_calibration_counts(runs, jobs)
    written: list[Path] = []
    try:
        for source, target in shipped_calibrations():
            found = calibrate(source, runs, jobs, progress)
            _writing(target, functools.partial(write_calibration, found, target))
            written.append(target)
    except KeyboardInterrupt:
        if not written:
            raise
        raise Interrupted(f"{', '.join(map(str, written))} written before it") from None
    return written


def validate_worlds(files: Iterable[str]) -> list[tuple[str, World | TestbedError]]:
    """Load each world file (path or shipped name); returns each one's world or its error."""
    checked: list[tuple[str, World | TestbedError]] = []
    for name in files:
        try:
            checked.append((name, load_world(resources.resolve("world", name, Path.cwd()))))
        except TestbedError as err:
            checked.append((name, err))
    return checked


def import_map_job(map_yaml: Path, out: Path, landmarks: str = "skeleton",
                   spacing: float = 0.5, unknown: str = "occupied", clearance: float = 0.35,
                   friction: float = 0.8) -> World:
    """Make the world file ``out`` from a ROS map_server map (``testbed worlds import``):
    checked by loading it before it replaces anything at ``out``."""
    import contextlib

    from testbed import __version__
    from testbed.outputs.export import atomic_path
    from testbed.worlds.from_map import (
        LANDMARK_RULES,
        UNKNOWN_AS,
        GridError,
        grid_world,
        map_reference,
        world_text,
    )
    from testbed.worlds.occupancy import read_map

    for flag, value, zero_allowed, high in (("--spacing", spacing, False, 100.0),
                                            ("--clearance", clearance, True, 100.0),
                                            ("--friction", friction, False, 10.0)):
        low_ok = value >= 0.0 if zero_allowed else value > 0.0
        if not (math.isfinite(value) and low_ok and value <= high):
            raise TestbedError(f"{flag}: must be {'at least 0' if zero_allowed else 'positive'}"
                               f" and at most {high:g}, not {value}")
    if landmarks not in LANDMARK_RULES or unknown not in UNKNOWN_AS:
        raise TestbedError("--landmarks or --unknown: not one of the choices")
    check_writable(out)
    occupancy = read_map(map_yaml)
    check_distinct({"--out": out}, [("the map", map_yaml), ("the map's image", occupancy.image)])
    try:
        grid = grid_world(occupancy.cells, occupancy.resolution, occupancy.origin, landmarks,
                          spacing, clearance, unknown)
    except GridError as err:
        raise ConfigError(map_yaml, err.key, str(err)) from None
    source = map_reference(map_yaml, out)
    rows, cols = occupancy.cells.shape
    comment = (f"Imported from {map_yaml.name} ({cols} x {rows} cells of "
               f"{occupancy.resolution:g} m, mode {occupancy.mode}) by `testbed worlds import` "
               f"(testbed {__version__}):\n--landmarks {landmarks} --spacing {spacing:g} "
               f"--clearance {clearance:g} --unknown {unknown} --friction {friction:g}")
    text = world_text(grid, _world_name(out), f"imported from the map {map_yaml.name}", comment,
                      friction, source)

    def write() -> World:
        with atomic_path(out) as tmp:
            tmp.write_text(text, encoding="utf-8")
            try:
                world = load_world(tmp)  # a world it makes is a world the testbed loads
            except ConfigError as err:  # a check of the loader's that grid_world does not make
                raise ConfigError(map_yaml, "", f"makes a world that does not load "
                                  f"({err.field}: {err.problem})") from None
        return world

    # the folders atomic_path makes for ``out`` (where each will be), removed if it fails
    made = {Path(os.path.realpath(folder)) for folder in (out.parent, *out.parent.parents)
            if folder.name != ".." and not os.path.lexists(os.path.realpath(folder))}
    try:
        return _writing(out, write)
    except BaseException:
        for folder in sorted(made, key=lambda folder: len(folder.parts), reverse=True):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only an empty one
        raise


def _world_name(out: Path) -> str:
    """The name a world written to ``out`` takes: its file's, as a world's name may be (at
    most :data:`testbed.worlds.loading.MAX_NAME` printable characters)."""
    name = "".join(c if c.isprintable() else "_" for c in out.stem)[:MAX_NAME]
    return name or "world"


def generate_world_job(kind: str, seed: int, size: tuple[float, float] | None, out: Path,
                       scenario_out: Path | None = None) -> tuple[World, Path | None]:
    """Write a generated world (``testbed worlds generate``), and with ``scenario_out`` a
    scenario across it; each loaded and checked before it replaces anything."""
    from testbed.outputs.export import atomic_path
    from testbed.scenario.generated import generated_scenario_text
    from testbed.worlds.from_map import GridError
    from testbed.worlds.generate import (
        KINDS,
        MAX_SIZE,
        MIN_SIZE,
        generate,
        world_document,
    )

    if kind not in KINDS:
        raise TestbedError(f"--kind: must be one of {', '.join(KINDS)}, not {kind!r}")
    _check_seed(seed)
    if size is not None:
        for value in size:
            if not (math.isfinite(value) and MIN_SIZE <= value <= MAX_SIZE):
                raise TestbedError(f"--size: each side must be from {MIN_SIZE:g} to "
                                   f"{MAX_SIZE:g} m, not {value:g}")
    check_distinct({"--out": out, "--scenario": scenario_out})
    problem = None if scenario_out is None else run_name_problem(scenario_out.stem)
    if problem is not None:  # the scenario is named after its file: before anything is written
        raise TestbedError(f"--scenario {scenario_out}: its file's name names the scenario: "
                           f"{problem}")
    generated = generate(kind, seed, size)
    try:
        text = world_document(generated, _world_name(out))
    except GridError as err:
        raise TestbedError(f"--size: {err}") from None

    def write() -> tuple[World, Path | None]:
        with atomic_path(out) as tmp:
            tmp.write_text(text, encoding="utf-8")
            world = load_world(tmp)
            if scenario_out is not None:
                reference = os.path.relpath(out.resolve(), scenario_out.resolve().parent)
                scenario_text = generated_scenario_text(generated, world, scenario_out.stem,
                                                        Path(reference).as_posix())
                with atomic_path(scenario_out) as scenario_tmp:
                    scenario_tmp.write_text(scenario_text, encoding="utf-8")
        if scenario_out is not None:
            load_scenario(scenario_out)  # both in place: the scenario names the world's path
        return world, scenario_out

    return _writing(out, write)


def show_world(file: str, record: Path) -> World:
    """Write a recording of one world's geometry (path or shipped name)."""
    world = load_world(resources.resolve("world", file, Path.cwd()))
    check_distinct({"--record": record}, world_files_read(world))
    from testbed.outputs.recording import write_world_recording

    _writing(record, lambda: write_world_recording(record, world))
    return world


@dataclass(frozen=True)
class RouteCheck:
    """A scenario's first route and its landmark coverage (``testbed worlds check``)."""

    scenario: Scenario
    seed: int  # the run's seed the route was planned with
    planned: bool  # False: the scenario's fixed waypoints
    coverage: Coverage
    limits: CoverageLimits
    speed_assumed: bool = False  # the controller names no speed_m_s or max_turn_rate_deg_s:
    # the follower's defaults are taken

    @property
    def problems(self) -> list[str]:
        """What is wrong with the route, a line each (:func:`coverage_problems`)."""
        return coverage_problems(self.coverage, self.limits)


def check_route_job(scenario: str, seed: int | None = None,
                    limits: CoverageLimits | None = None) -> RouteCheck:
    """``testbed worlds check``: plan a scenario's route (shipped name or path) as its run's
    first plan is made, with the run's ``seed`` (default: the scenario's), or take its fixed
    waypoints, and predict the landmark coverage along it
    (:func:`testbed.evaluation.coverage.route_coverage`), to be judged by ``limits``
    (default: the shipped scenarios' test's)."""
    limits = limits or CoverageLimits()
    if not (math.isfinite(limits.min_share) and 0.0 <= limits.min_share <= 1.0):
        raise TestbedError(f"--min-share: must be from 0 to 1 (a share: 0.75 is 75%), not "
                           f"{limits.min_share}")
    if not (math.isfinite(limits.max_gap_s) and limits.max_gap_s > 0.0):
        raise TestbedError(f"--max-gap-s: must be a positive number of seconds, not "
                           f"{limits.max_gap_s}")
    _check_seed(seed)
    return route_check(load_scenario(find_scenario(scenario)), seed, limits)


def route_check(scenario: Scenario, seed: int | None = None,
                limits: CoverageLimits | None = None) -> RouteCheck:
    """The landmark coverage of the route a run of a loaded ``scenario`` with ``seed``
    (default: the scenario's) first drives (:func:`first_route`), at the cruise speed and the
    largest turn rate of its controller (``speed_m_s``, ``max_turn_rate_deg_s``; a controller
    without them: the follower's defaults)."""
    seed = scenario.seed if seed is None else seed
    route, nominal = first_route(scenario, seed)
    params, defaults = scenario.controller.spec.params, FollowerParams()
    speed = _positive(getattr(params, "speed_m_s", None))
    turn_deg_s = _positive(getattr(params, "max_turn_rate_deg_s", None))
    mount = LidarMount(nominal.lidar_offset[0], nominal.lidar_offset[1],
                       nominal.wheel_radius + nominal.lidar_offset[2])  # base frame: axle height
    coverage = route_coverage(
        route, scenario.world, scenario.lidar, mount, nominal.radius,
        defaults.speed_m_s if speed is None else speed, scenario.start[2],
        math.radians(defaults.max_turn_rate_deg_s if turn_deg_s is None else turn_deg_s))
    return RouteCheck(scenario, seed, not scenario.waypoints, coverage,
                      limits or CoverageLimits(), speed is None or turn_deg_s is None)


def _positive(value: Any) -> float | None:
    """``value`` if it is a positive finite number, else None."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and \
            math.isfinite(value) and value > 0:
        return float(value)
    return None


def _check_seed(seed: int | None) -> None:
    """A --seed, if given, is an integer from 0 to 2^63 - 1: one line if not."""
    if seed is not None and not 0 <= seed < INTEGER_LIMIT:
        raise TestbedError(f"--seed: must be a non-negative integer below 2^63, not {seed}")


def first_route(scenario: Scenario, seed: int) -> tuple[NDArray[np.float64], RobotGeometry]:
    """The route (k, 2) [m] a run of ``scenario`` with ``seed`` first drives, start first and
    goal last: its first plan, made by the run's own navigation stage
    (:class:`~testbed.loop.navigation.Navigation`: the same checks of the start and the goal,
    planner, settings and seed), or its fixed waypoints; and the robot's nominal geometry, as
    PyBullet measures it from its URDF (the run's navigation knows the robot so)."""
    with Simulation(scenario, seed) as sim:
        nominal = sim.robot.nominal
    try:
        navigation = Navigation(scenario, nominal.radius, nominal.wheel_base,
                                1.0 / scenario.rates.control_hz, seed)
    except Exception as err:
        failure = None if isinstance(err, TestbedError) else plugin_failure(scenario, err)
        if failure is None:
            raise
        raise failure from None
    if navigation.plans:
        return np.array(navigation.plans[0].plan.path, dtype=float), nominal
    return np.array([scenario.start[:2], *scenario.route], dtype=float), nominal


def show_scenario(scenario: str, record: Path, seed: int | None = None) -> RouteCheck:
    """``testbed worlds show --scenario``: write a recording of a scenario's world, its start,
    goal and first route, and which poles are seen from where along it (:func:`route_check`,
    judged by the default limits)."""
    _check_seed(seed)
    loaded = load_scenario(find_scenario(scenario))
    check_distinct({"--record": record}, files_read(loaded))
    checked = route_check(loaded, seed)
    from testbed.outputs.recording import write_scenario_recording

    report = coverage_lines(checked.coverage, checked.limits) + checked.problems
    _writing(record, lambda: write_scenario_recording(record, loaded, checked.coverage,
                                                      checked.seed, report))
    return checked


def view_recording(path: Path) -> None:
    """Open a recording in the Rerun viewer that ships with rerun-sdk, for a person at a desk;
    returns when the viewer is closed. Never for CI: it needs a display."""
    import shutil
    import subprocess
    import sys

    if not path.is_file():
        raise TestbedError(f"{path}: no such recording")
    viewer = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    if not Path(viewer).exists():
        raise TestbedError("the Rerun viewer (the 'rerun' command of rerun-sdk) is not installed")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise TestbedError(f"{path}: the viewer needs a display, and there is none here "
                           f"(neither DISPLAY nor WAYLAND_DISPLAY is set): open the file on a "
                           f"desktop, or stream a run to a viewer there with --connect")
    done = subprocess.run([viewer, str(path)], check=False, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, errors="replace")
    if done.returncode != 0:  # the viewer's own log lines stay out of the way, but the last
        said = (done.stderr.strip().splitlines() or ["no message"])[-1][:200]
        raise TestbedError(f"{path}: the viewer stopped with exit code {done.returncode} "
                           f"({said})")
