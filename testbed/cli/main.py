"""The ``testbed`` command: a thin layer over :mod:`testbed.cli.jobs`.

Exit codes: 0 done; 1 what ran failed (an expectation of the scenario's, a sweep none of
whose runs finished, a regression ``compare`` found, a route ``worlds check`` found seeing poles
too seldom or passing too near one), each failure a line; 2 an error the user
can fix, one line, ``testbed: error: ...``; 130 an interrupt (Ctrl-C) at any moment, one
line, ``testbed: interrupted``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from testbed import __version__
from testbed.config import resources
from testbed.core.errors import Interrupted, Signalled, TestbedError, printable
from testbed.core.network import host_and_port, rerun_viewer_url, unreachable

if TYPE_CHECKING:  # the simulation's modules load inside main(), so a Ctrl-C while they load
    from testbed.cli.jobs import RouteCheck  # is one line like any other
    from testbed.loop.run import Progress, Status

EXIT_FAILED = 1  # the command ran, and what it ran failed
EXIT_USAGE = 2


def _terminal_progress(label: str) -> Progress | None:
    """A one-line progress display on stderr, when stderr is a terminal: the phase, the
    distance along the route over its length, the simulated time."""
    if not sys.stderr.isatty():
        return None
    sys.stderr.write(f"{label}: setting up the world and the robot")
    sys.stderr.flush()
    shown_at, shown_phase = [0.0], [""]  # when the last line was shown, and in what phase

    def show(status: Status) -> None:
        now = time.monotonic()
        if now - shown_at[0] < 0.1 and status.phase == shown_phase[0]:
            return
        shown_at[0], shown_phase[0] = now, status.phase
        sys.stderr.write(f"\r\033[K{label}: {status_line(status)}")
        sys.stderr.flush()

    return show


def status_line(status: Status) -> str:
    """One line of where a run is, at most 80 characters past the label."""
    clock = f"{status.t:.1f} of {status.limit_s:.0f} s simulated"
    if status.phase == "planning":
        if status.t == 0.0:
            return "planning the route"
        return f"replanning at {status.along_m:.2f} m along the route, {clock}"
    if status.phase == "relocalising":
        return f"lost, relocalising at {status.along_m:.2f} m along the route, {clock}"
    share = status.along_m / status.route_m if status.route_m > 0 else 0.0
    return (f"{status.along_m:5.2f} / {status.route_m:.2f} m along the route ({share:4.0%}), "
            f"{clock}")


def _clear_progress() -> None:
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")
        sys.stderr.flush()


def _cmd_run(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import run_job
    from testbed.outputs.report import summary_table

    progress = None if args.quiet else _terminal_progress(args.scenario or "paper")
    try:
        result, json_path = run_job(args.scenario, args.seed, args.record, args.json, args.tum,
                                    progress, args.csv, _viewer(args), args.bag)
    finally:
        if progress is not None:
            _clear_progress()
    print(summary_table(result.summary, result.scenario.reference,
                        result.scenario.reference_source))
    _say_written(json_path, args)
    from testbed.evaluation.expect import check

    return _judged([f.line() for f in check(result.scenario.expect,
                                             result.summary.to_json(), "run")])


def _cmd_replay(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import replay_job
    from testbed.outputs.bag_replay import BagTopics
    from testbed.outputs.report import replay_table

    joints = BagTopics().wheel_joints
    if args.wheel_joints is not None:
        named = [j.strip() for j in args.wheel_joints.split(",")]
        if len(named) != 2 or not all(named):
            raise TestbedError(f"--wheel-joints: must be two joint names, LEFT,RIGHT, not "
                               f"{printable(args.wheel_joints, 200)!r}")
        joints = (named[0], named[1])
    topics = BagTopics(args.encoders, args.scan, args.observations, args.truth, joints,
                       args.detect)
    result, json_path = replay_job(args.bag, args.scenario, args.seed, args.json, args.record,
                                   args.tum, args.csv, topics)
    print(replay_table(result.summary))
    _say_written(json_path, args)
    return 0


def _say_written(json_path: Path, args: argparse.Namespace) -> None:
    """One line naming every file a run or a replay wrote."""
    written = [f"results {json_path}"]
    if args.tum:
        written.append(f"trajectories {args.tum}/")
    if args.csv:
        written.append(f"steps {args.csv}")
    if args.record:
        written.append(f"recording {args.record}")
    if getattr(args, "bag", None) and args.command == "run":
        written.append(f"ROS 2 bag {args.bag}/")
    print("wrote " + ", ".join(written))


def _judged(failures: list[str]) -> int:
    """Print each expectation that failed in one line; exit 1 if any did."""
    for line in failures:
        print(f"testbed: expectation failed: {line}", file=sys.stderr)
    return EXIT_FAILED if failures else 0


def _viewer(args: argparse.Namespace) -> str | None:
    """The gRPC URL of the viewer to stream to: ``--connect``'s, or a viewer ``--spawn``
    starts (at a desk only: it needs a display)."""
    if args.spawn:
        from testbed.outputs.recording import spawn_viewer

        return spawn_viewer()
    if args.connect is not None:
        if not args.connect.startswith("rerun") or host_and_port(args.connect) is None:
            raise TestbedError(f"--connect: {args.connect!r} is not a Rerun viewer's URL, such as "
                               f"{rerun_viewer_url()}")
        why = unreachable(args.connect)
        if why is not None:
            raise TestbedError(f"--connect: no Rerun viewer answers at {args.connect} ({why}); "
                               "start one with `rerun`, or use --spawn")
    return args.connect


def _cmd_sweep(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import sweep_job
    from testbed.outputs.report import sweep_table

    progress = _run_progress()
    try:
        summary = sweep_job(args.scenario, args.runs, args.out, args.jobs, args.seed0,
                            args.resume, progress, args.tum, args.executor, args.address,
                            tuple(args.vary or ()), args.keep_errors, args.bag)
    finally:
        if progress is not None:
            _clear_progress()
    print(sweep_table(summary))
    print(f"wrote {args.out}/summary.json, {args.out}/anees.csv and one run-seedN.json each"
          + (f", and one ROS 2 bag each in {args.bag}/seedN/" if args.bag else ""))
    if summary.runs == 0:
        print(f"testbed: no run of the sweep finished ({len(summary.failed)} failed; their "
              f"errors are in {args.out}/summary.json)", file=sys.stderr)
        return EXIT_FAILED
    from testbed.cli.jobs import sweep_failures

    return _judged(sweep_failures(args.scenario, args.out, summary))


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import compare_job
    from testbed.evaluation.compare import outcome_lines, regression_line

    outcome, markdown_path, json_path = compare_job(
        args.baseline, args.candidate, args.metric, args.alpha, args.margin, args.markdown,
        args.json)
    for line in outcome_lines(outcome, args.metric):
        print(line)
    print(f"wrote {markdown_path}, {json_path}")
    if outcome.regressed:
        print(f"testbed: {regression_line(outcome, args.metric, args.alpha, args.margin)}",
              file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import check_job
    from testbed.experiments.suite import suite_table

    progress = _run_progress()
    try:
        cases, junit = check_job(args.paths, args.seeds, args.jobs, args.junit, progress)
    finally:
        if progress is not None:
            _clear_progress()
    print(suite_table(cases))
    if junit is not None:
        print(f"wrote {junit}")
    return 0 if all(case.passed for case in cases) else EXIT_FAILED


def _run_progress(unit: str = "runs", before: str | None = None,
                  after: str | None = None) -> Callable[[int, int], None] | None:
    """A progress bar on stderr, when it is a terminal: ``before`` shown at once (what happens
    until the first count), ``after`` once every one is done (what happens then)."""
    if not sys.stderr.isatty():
        return None
    if before is not None:
        sys.stderr.write(before)
        sys.stderr.flush()

    def progress(done: int, total: int) -> None:
        width = 30
        filled = width * done // max(total, 1)
        line = f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {unit}"
        if after is not None and done == total:
            line += f"; {after}"
        sys.stderr.write(f"\r\033[K{line}")
        sys.stderr.flush()

    return progress


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import calibrate_job, calibrate_shipped_job
    from testbed.experiments.calibrate import DEFAULT_RUNS

    runs = DEFAULT_RUNS if args.runs is None else args.runs
    if args.shipped and args.scenario is not None:
        raise TestbedError("calibrate: --shipped regenerates every shipped calibration; name no "
                           "scenario with it")
    if not args.shipped and args.scenario is None:
        raise TestbedError("calibrate: name a scenario (with --out FILE.toml), or --shipped")
    progress = _run_progress("drives", "planning the calibration routes",
                             "fitting the noise and the kinematics")
    try:
        if args.shipped:
            if args.out is not None:
                raise TestbedError("calibrate: --shipped writes the shipped files; no --out")
            written = calibrate_shipped_job(runs, args.jobs, progress)
        else:
            if args.out is None:
                raise TestbedError("calibrate: --out FILE.toml is required")
            written = [calibrate_job(args.scenario, args.out, runs, args.jobs, progress)]
    finally:
        if progress is not None:
            _clear_progress()
    print("wrote " + ", ".join(str(path) for path in written))
    return 0


def _cmd_worlds_validate(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import validate_worlds

    failed = 0
    for name, outcome in validate_worlds(args.files):
        if isinstance(outcome, TestbedError):
            failed += 1
            print(f"testbed: error: {outcome}", file=sys.stderr)
        else:
            w = outcome
            print(f"ok {name}: {w.name}, {len(w.walls)} walls, {len(w.boxes)} boxes, "
                  f"{len(w.cylinders)} cylinders, {len(w.landmarks)} landmarks, "
                  f"{len(w.zones)} friction zones")
    return EXIT_USAGE if failed else 0


def _cmd_worlds_show(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import show_scenario, show_world

    if (args.file is None) == (args.scenario is None):
        raise TestbedError("worlds show: name a world FILE, or a scenario with --scenario "
                           "SCENARIO, not both")
    if args.scenario is None:
        if args.seed is not None:
            raise TestbedError("worlds show: --seed plans a scenario's route; it needs "
                               "--scenario")
        world = show_world(args.file, args.record)
        print(f"wrote recording {args.record} of world {world.name}")
        return 0
    checked = show_scenario(args.scenario, args.record, args.seed)
    coverage = checked.coverage
    print(f"wrote recording {args.record} of scenario {checked.scenario.name} (world "
          f"{checked.scenario.world.name}, seed {checked.seed}): {_route_kind(checked)} "
          f"{coverage.length_m:.2f} m, a pole in view in {coverage.share:.0%} of the 1 s "
          f"windows, {len(coverage.poles_seen)} of {len(coverage.landmark_ids)} poles seen")
    return 0


def _route_kind(checked: RouteCheck) -> str:
    return "the planned route" if checked.planned else "the fixed route"


def _cmd_worlds_check(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import check_route_job
    from testbed.evaluation.coverage import CoverageLimits, coverage_lines

    limits = CoverageLimits()
    checked = check_route_job(args.scenario, args.seed, CoverageLimits(
        limits.min_share if args.min_share is None else args.min_share,
        limits.max_gap_s if args.max_gap_s is None else args.max_gap_s))
    scenario = checked.scenario
    print(f"{scenario.name} (world {scenario.world.name}, seed {checked.seed}): "
          f"{_route_kind(checked)}"
          + (" (the controller names no speed_m_s or max_turn_rate_deg_s: the follower's "
             "defaults are taken)" if checked.speed_assumed else ""))
    for line in coverage_lines(checked.coverage, checked.limits):
        print(f"  {line}" if not line.startswith(("ok:", "poor:")) else line)
    for line in checked.problems:
        print(f"testbed: coverage: {line}", file=sys.stderr)
    return EXIT_FAILED if checked.problems else 0


def _cmd_worlds_import(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import import_map_job

    world = import_map_job(args.map, args.out, args.landmarks, args.spacing, args.unknown,
                           args.clearance, args.friction)
    (x0, y0), (x1, y1) = world.bounds_min, world.bounds_max
    print(f"wrote {args.out}: {x1 - x0:g} x {y1 - y0:g} m, {len(world.boxes)} boxes, "
          f"{len(world.landmarks)} landmarks")
    return 0


def _cmd_worlds_generate(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import generate_world_job

    size = tuple(args.size) if args.size else None
    world, scenario = generate_world_job(args.kind, args.seed, size, args.out, args.scenario)
    (x0, y0), (x1, y1) = world.bounds_min, world.bounds_max
    print(f"wrote {args.out}: a {args.kind} world, {x1 - x0:g} x {y1 - y0:g} m, "
          f"{len(world.boxes)} boxes, {len(world.landmarks)} landmarks"
          + (f"; and {scenario}" if scenario else ""))
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from testbed.cli.jobs import view_recording

    view_recording(args.file)
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from testbed.config.registry import CONTROLLERS, ESTIMATORS, PLANNERS, SENSORS

    for kind in ("scenario", "world", "calibration"):
        print(f"{kind}s: {', '.join(resources.shipped_names(kind))}")
    for registry in (ESTIMATORS, PLANNERS, CONTROLLERS, SENSORS):
        print(f"{registry.kind}s: {', '.join(registry.names())}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose errors are one line like the testbed's own (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"testbed: error: {message} (see `{self.prog} --help`)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="testbed", description="Mobile-robot localization and navigation testbed.")
    parser.add_argument("--version", action="version", version=f"testbed {__version__}")
    verbs = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = verbs.add_parser("run", help="run a scenario headless and print its results")
    run.add_argument("scenario", nargs="?", help="shipped scenario name or path (default: paper)")
    run.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    run.add_argument("--record", type=Path, metavar="FILE.rrd", help="write a Rerun recording")
    run.add_argument("--json", type=Path, metavar="FILE",
                     help="results JSON (default: results/NAME-seedN.json)")
    run.add_argument("--tum", type=Path, metavar="DIR",
                     help="write truth.tum and one NAME.tum per estimator")
    run.add_argument("--csv", type=Path, metavar="FILE",
                     help="write one row per control tick: truth, estimates, errors")
    run.add_argument("--bag", type=Path, metavar="DIR",
                     help="write the run as a ROS 2 bag (rosbag2, MCAP) in the new folder DIR "
                          "(pip install 'testbed[ros]')")
    viewer = run.add_mutually_exclusive_group()
    viewer.add_argument("--connect", nargs="?", const=rerun_viewer_url(), metavar="URL",
                        help="stream the recording to a running Rerun viewer (default: "
                             f"{rerun_viewer_url()})")
    viewer.add_argument("--spawn", action="store_true",
                        help="start a Rerun viewer and stream the recording to it (at a desk)")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    run.set_defaults(handler=_cmd_run)

    replayer = verbs.add_parser(
        "replay", help="run the estimators on a ROS 2 bag's encoder and lidar streams")
    replayer.add_argument("bag", type=Path, metavar="BAG",
                          help="the bag's folder (or its .mcap file)")
    replayer.add_argument("--scenario", metavar="S",
                          help="shipped scenario name or path: its estimators and world (the "
                               "map); default: the one a testbed run's bag names")
    replayer.add_argument("--seed", type=int,
                          help="the estimators' start and streams (default: the bag's run's, "
                               "else the scenario's)")
    replayer.add_argument("--json", type=Path, metavar="FILE",
                          help="results JSON (default: results/NAME-replay-seedN.json)")
    replayer.add_argument("--record", type=Path, metavar="FILE.rrd",
                          help="write a Rerun recording")
    replayer.add_argument("--tum", type=Path, metavar="DIR",
                          help="write truth.tum and one NAME.tum per estimator")
    replayer.add_argument("--csv", type=Path, metavar="FILE",
                          help="write one row per encoder reading: truth, estimates, errors")
    replayer.add_argument("--encoders", default="/joint_states", metavar="TOPIC",
                          help="the wheel encoders: sensor_msgs/JointState or nav_msgs/Odometry "
                               "(default /joint_states)")
    replayer.add_argument("--wheel-joints", metavar="LEFT,RIGHT",
                          help="the wheel joints in a JointState (default: the testbed robot's, "
                               "left_wheel_joint,right_wheel_joint)")
    replayer.add_argument("--scan", default="/scan", metavar="TOPIC",
                          help="the lidar: sensor_msgs/LaserScan (default /scan)")
    replayer.add_argument("--observations", default="/observations", metavar="TOPIC",
                          help="the pole observations a testbed bag carries, used where the bag "
                               "has them (default /observations)")
    replayer.add_argument("--detect", action="store_true",
                          help="find the poles in the scans with the scan detector, even where "
                               "the bag has observations")
    replayer.add_argument("--truth", default="/truth", metavar="TOPIC",
                          help="the ground truth: PoseStamped, PoseWithCovarianceStamped or "
                               "Odometry (default /truth)")
    replayer.set_defaults(handler=_cmd_replay)

    sweep = verbs.add_parser("sweep", help="run many seeds of a scenario and summarise them")
    sweep.add_argument("scenario", nargs="?", help="shipped scenario name or path (default: paper)")
    sweep.add_argument("--runs", type=int, required=True, metavar="N")
    sweep.add_argument("--jobs", type=int, metavar="J", help="worker processes (default: cores)")
    sweep.add_argument("--seed0", type=int, default=0, metavar="S", help="first seed (default 0)")
    sweep.add_argument("--out", type=Path, required=True, metavar="DIR")
    sweep.add_argument("--resume", action="store_true",
                       help="skip the runs already in DIR; those that ended in an error (a "
                            "crash, a worker killed) run again")
    sweep.add_argument("--keep-errors", action="store_true",
                       help="with --resume: keep the runs that ended in an error, not run them "
                            "again")
    sweep.add_argument("--tum", type=Path, metavar="DIR",
                       help="each run's TUM trajectories and steps.csv in DIR/seedN/")
    sweep.add_argument("--bag", type=Path, metavar="DIR",
                       help="each run as a ROS 2 bag (rosbag2, MCAP) in the new folder "
                            "DIR/seedN/ (pip install 'testbed[ros]')")
    sweep.add_argument("--executor", choices=("local", "ray"), default="local",
                       help="local worker processes (default), or a Ray task per run "
                            "(pip install '.[ray]')")
    sweep.add_argument("--address", metavar="ADDR",
                       help="with --executor ray: the cluster's address (default: a Ray "
                            "started here)")
    sweep.add_argument("--vary", action="append", choices=("world",),
                       help="draw this anew per seed too: world, a generated world per seed "
                            "(the scenario's world must be generated)")
    sweep.set_defaults(handler=_cmd_sweep)

    checker = verbs.add_parser("check", help="run scenarios at some seeds and judge each by "
                                             "its [expect] (for CI: JUnit XML)")
    checker.add_argument("paths", nargs="+", metavar="PATH",
                         help="scenario files, folders of them, or shipped names")
    checker.add_argument("--seeds", type=int, default=1, metavar="N",
                         help="seeds 0 .. N-1 of each (default 1)")
    checker.add_argument("--jobs", type=int, metavar="J", help="runs at once (default: cores)")
    checker.add_argument("--junit", type=Path, metavar="FILE.xml", help="write a JUnit report")
    checker.set_defaults(handler=_cmd_check)

    comparer = verbs.add_parser("compare", help="a regression gate: is a candidate sweep worse "
                                                "than a baseline sweep of the same seeds?")
    comparer.add_argument("baseline", type=Path, metavar="BASELINE_DIR")
    comparer.add_argument("candidate", type=Path, metavar="CANDIDATE_DIR")
    comparer.add_argument("--metric", default="rmse_pos",
                          help="an estimator's results field, lower better (default rmse_pos)")
    comparer.add_argument("--alpha", type=float, default=0.05,
                          help="significance level (default 0.05)")
    comparer.add_argument("--margin", type=float, default=0.05,
                          help="worse by more than this share fails (default 0.05: 5%%)")
    comparer.add_argument("--markdown", type=Path, metavar="FILE.md",
                          help="default: CANDIDATE_DIR/compare.md")
    comparer.add_argument("--json", type=Path, metavar="FILE.json",
                          help="default: CANDIDATE_DIR/compare.json")
    comparer.set_defaults(handler=_cmd_compare)

    calibrate = verbs.add_parser(
        "calibrate", help="measure a scenario's robot and lidar against ground truth and write "
                          "the estimators' calibration (R, kinematics, Q)")
    calibrate.add_argument("scenario", nargs="?", help="shipped scenario name or path")
    calibrate.add_argument("--out", type=Path, metavar="FILE.toml", help="calibration to write")
    calibrate.add_argument("--runs", type=int, metavar="N",
                           help="robots drawn (default 16), seeds of the calibration's own")
    calibrate.add_argument("--jobs", type=int, metavar="J", help="worker processes "
                                                                 "(default: cores)")
    calibrate.add_argument("--shipped", action="store_true",
                           help="regenerate every shipped calibration file")
    calibrate.set_defaults(handler=_cmd_calibrate)

    worlds = verbs.add_parser("worlds", help="check, look at, import and generate world files")
    world_verbs = worlds.add_subparsers(dest="worlds_command", required=True, metavar="COMMAND")
    validate = world_verbs.add_parser("validate", help="check world files")
    validate.add_argument("files", nargs="+", metavar="FILE", help="world file or shipped name")
    validate.set_defaults(handler=_cmd_worlds_validate)
    show = world_verbs.add_parser("show", help="write a recording of a world, or of a "
                                                "scenario's route and the poles seen along it")
    show.add_argument("file", nargs="?", metavar="FILE", help="world file or shipped name")
    show.add_argument("--scenario", metavar="SCENARIO",
                      help="instead of a world: a scenario file or shipped name, drawn with its "
                           "start, goal, planned route and which poles are seen from where")
    show.add_argument("--seed", type=int, metavar="N",
                      help="with --scenario: the run's seed the route is planned with "
                           "(default: the scenario's)")
    show.add_argument("--record", type=Path, required=True, metavar="FILE.rrd")
    show.set_defaults(handler=_cmd_worlds_show)
    route_check = world_verbs.add_parser(
        "check", help="plan a scenario's route and predict how often the lidar sees a pole "
                      "along it (exit 1 if too seldom, or if the robot may brush a pole)")
    route_check.add_argument("scenario", metavar="SCENARIO",
                             help="scenario file or shipped name")
    route_check.add_argument("--seed", type=int, metavar="N",
                             help="the run's seed the route is planned with (default: the "
                                  "scenario's)")
    route_check.add_argument("--min-share", type=float, metavar="S",
                             help="least share of 1 s windows with a pole in view (default "
                                  "0.6, as the shipped scenarios' test asks of runs)")
    route_check.add_argument("--max-gap-s", type=float, metavar="T",
                             help="longest stretch [s] without a pole in view (default 4.5, "
                                  "as the shipped scenarios' test asks)")
    route_check.set_defaults(handler=_cmd_worlds_check)
    importer = world_verbs.add_parser("import", help="make a world from a ROS map_server map "
                                                     "(YAML and PGM or PNG)")
    importer.add_argument("map", type=Path, metavar="MAP.yaml")
    importer.add_argument("--out", type=Path, required=True, metavar="WORLD.toml")
    importer.add_argument("--landmarks", choices=("skeleton", "grid", "none"),
                          default="skeleton", help="where the poles go (default: along the "
                                                   "free space's medial axis)")
    importer.add_argument("--spacing", type=float, default=0.5, metavar="M",
                          help="least distance between poles [m] (default 0.5: the lidar "
                               "reaches 0.5 m)")
    importer.add_argument("--clearance", type=float, default=0.35, metavar="M",
                          help="least distance from a pole to anything blocked [m] "
                               "(default 0.35)")
    importer.add_argument("--unknown", choices=("occupied", "free"), default="occupied",
                          help="what unknown cells are (default: occupied)")
    importer.add_argument("--friction", type=float, default=0.8, metavar="MU",
                          help="the floor's friction coefficient (default 0.8)")
    importer.set_defaults(handler=_cmd_worlds_import)
    generator = world_verbs.add_parser("generate", help="make an indoor world from a seed, "
                                                        "connected by construction")
    generator.add_argument("--kind", choices=("rooms", "maze", "warehouse"), required=True)
    generator.add_argument("--seed", type=int, default=0)
    generator.add_argument("--size", type=float, nargs=2, metavar=("W", "H"),
                           help="the floor [m] (default: rooms 8 x 6, maze 6 x 6, warehouse "
                                "10 x 6)")
    generator.add_argument("--out", type=Path, required=True, metavar="WORLD.toml")
    generator.add_argument("--scenario", type=Path, metavar="SCEN.toml",
                           help="also write a scenario from one room to another")
    generator.set_defaults(handler=_cmd_worlds_generate)

    view = verbs.add_parser("view", help="open a recording in the Rerun viewer (at a desk)")
    view.add_argument("file", type=Path, metavar="FILE.rrd")
    view.set_defaults(handler=_cmd_view)

    listing = verbs.add_parser("list", help="list the shipped scenarios, worlds and "
                                            "calibrations, and the estimators, planners, "
                                            "controllers and sensors by name")
    listing.set_defaults(handler=_cmd_list)
    return parser


INTERRUPTS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _interrupted_once() -> Iterator[list[int]]:
    """Ctrl-C (SIGINT) or SIGTERM interrupts the command, once: what it writes is then
    finished, and a second signal while it is, is ignored (a second Ctrl-C 20 ms after the
    first lost the recording, or ended in a traceback). Yields the list the signal's number is
    put in; the handlers before are restored after."""
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():  # signals go to the main one
        yield received
        return

    def interrupt(signum: int, frame: object) -> None:
        received.append(signum)
        for each in INTERRUPTS:
            signal.signal(each, signal.SIG_IGN)
        raise Signalled

    before = {each: signal.signal(each, interrupt) for each in INTERRUPTS}
    try:
        yield received
    finally:
        for each, handler in before.items():
            signal.signal(each, handler)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    with _interrupted_once() as received:
        try:
            return int(args.handler(args))
        except TestbedError as err:
            print(f"testbed: error: {err}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt as interrupt:
            kept = f"; {interrupt.kept}" if isinstance(interrupt, Interrupted) else ""
            by = " by SIGTERM" if received == [signal.SIGTERM] else ""
            print(f"testbed: interrupted{by}{kept}", file=sys.stderr)
            return 128 + (received[0] if received else signal.SIGINT)
        except BrokenPipeError:  # the reader went away (| head): nothing more to say to it
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return EXIT_FAILED


def entry() -> NoReturn:
    """The ``testbed`` command: :func:`main`, and then an exit that no thread keeps waiting. A
    plug-in that started a thread and left it running (not a daemon) would keep the process
    alive after its results are written; such threads are named on stderr and the process
    ends with the command's exit code all the same."""
    code = main()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    left = [t.name for t in threading.enumerate()
            if t is not threading.main_thread() and t.is_alive() and not t.daemon]
    if not left:
        sys.exit(code)
    with contextlib.suppress(OSError, ValueError):
        print(f"testbed: warning: threads a plug-in started were still running when the "
              f"command ended ({', '.join(left[:5])}); they were stopped", file=sys.stderr)
        sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
