"""Plain-text tables of run and sweep results, for the terminal."""

from __future__ import annotations

import textwrap
from collections.abc import Iterable

from testbed.evaluation.summary import (
    EstimatorSummary,
    ReplaySummary,
    RunSummary,
    SweepSummary,
)

TABLE_COLUMNS = (("mae_x", "mae x"), ("mae_y", "mae y"), ("mae_theta", "mae th"),
                 ("rmse_pos", "rmse pos"), ("cpu_s", "cpu s"))
EXTRA_COLUMNS = (("final_error_m", "final"), ("nees_mean", "nees"), ("nees3_mean", "nees3"))


UNCALIBRATED = "none"  # a run's calibration when its scenario names none
UNCALIBRATED_NOTE = ("uncalibrated: the filters use the stated noise (the scenario names no "
                     "estimators.calibration)")

def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.rjust(w) if i else cell.ljust(w)
                       for i, (cell, w) in enumerate(zip(row, widths, strict=True)))
             for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


TERMINAL_WIDTH = 100


def _wrapped(lines: list[str]) -> list[str]:
    """Lines longer than TERMINAL_WIDTH folded, their continuations indented."""
    folded: list[str] = []
    for line in lines:
        folded += (textwrap.wrap(line, TERMINAL_WIDTH, subsequent_indent="  ",
                                 break_on_hyphens=False) or [""])
    return folded


def _diagnostic_lines(diagnostics: dict[str, dict[str, str]]) -> list[str]:
    """One line per estimator that reports diagnostics: ``name: key value, ...``."""
    return [f"{name}: " + ", ".join(f"{key} {value}" for key, value in values.items())
            for name, values in diagnostics.items() if values]


def robot_line(summary: RunSummary) -> str:
    """How this run's robot differs from its drawing, in one line."""
    n, a = summary.robot.nominal, summary.robot.actual

    def pct(actual: float, nominal: float) -> str:
        return f"{100 * (actual / nominal - 1):+.2f}%"

    return (f"robot (against nominal): wheel radii {pct(a.wheel_radius_l_m, n.wheel_radius_l_m)}"
            f" / {pct(a.wheel_radius_r_m, n.wheel_radius_r_m)}, wheel base "
            f"{pct(a.wheel_base_m, n.wheel_base_m)}, tyre friction "
            f"{pct(a.tyre_friction_l, n.tyre_friction_l)} / "
            f"{pct(a.tyre_friction_r, n.tyre_friction_r)}, mass {pct(a.mass_kg, n.mass_kg)}, "
            f"motor gains {pct(a.motor_gain_l, n.motor_gain_l)} / "
            f"{pct(a.motor_gain_r, n.motor_gain_r)}, tyre stiffness "
            f"{pct(a.tyre_stiffness_l, n.tyre_stiffness_l)} / "
            f"{pct(a.tyre_stiffness_r, n.tyre_stiffness_r)}")


def watchdog_lines(summary: RunSummary | ReplaySummary) -> list[str]:
    """Which estimators the watchdog judged diverged (and when), each relocalisation of the
    in-loop one, and each fault with every estimator's recovery time; one line each."""
    diverged = [f"{name} at {e.diverged_at_s:.1f} s" for name, e in summary.estimators.items()
                if e.diverged and e.diverged_at_s is not None]
    lines = [f"diverged (watchdog): {', '.join(diverged) if diverged else 'none'}"]
    for r in summary.relocalisations:
        lines.append(f"{summary.estimator_in_loop} lost at {r.lost_at_s:.1f} s, set again "
                     f"from the landmarks at {r.fixed_at_s:.1f} s (moved {r.jump_m:.3f} m)")
    for fault in summary.faults:
        label = fault.kind + (f" ({fault.wheel})" if fault.wheel else "")
        when = (f"at {fault.from_s:g} s" if fault.to_s == fault.from_s
                else f"{fault.from_s:g}-{fault.to_s:g} s")
        recovered = ", ".join(f"{name} {'never' if value is None else f'{value:.1f}'}"
                              for name, value in fault.recovery_s.items())
        lines.append(f"fault {label} {when}: recovered [s] {recovered}")
    return lines


def summary_table(summary: RunSummary, reference: dict[str, dict[str, float]] | None = None,
                  reference_source: str = "") -> str:
    """The run's headline numbers, then one row per estimator in the layout of the paper's
    Table 1 (mean absolute error per axis, position RMSE, CPU time), with NEES and the gate's
    count, the published numbers beside ours where the scenario carries them, and each
    estimator's diagnostics (mean over the run, and the last value)."""
    lidar = summary.lidar
    head = [
        f"scenario {summary.scenario} (world {summary.world}, seed {summary.seed}): "
        f"{summary.sim_s:.2f} s simulated in {summary.wall_s:.2f} s, "
        f"{summary.distance_m:.2f} m driven",
        f"goal reached: {'yes' if summary.goal_reached else 'no'} "
        f"({summary.goal_distance_m:.3f} m from the goal), collisions: {summary.collisions}, "
        f"in the loop: {summary.estimator_in_loop}"
        + ("" if summary.calibration == UNCALIBRATED else
           f" (calibration: {summary.calibration})"),
        *([UNCALIBRATED_NOTE] if summary.calibration == UNCALIBRATED else []),
        f"lidar: {lidar.scans} scans, {lidar.observations} landmark observations, "
        f"longest stretch without one {lidar.longest_blind_s:.1f} s",
        robot_line(summary),
        navigation_line(summary.distance_m, summary.optimal_path_m, summary.spl,
                        summary.time_to_goal_s, summary.min_clearance_m, summary.path_jerk,
                        summary.path_curvature),
        "",
    ]
    return "\n".join(_wrapped(head) + estimator_lines(summary, reference, reference_source))


def estimator_lines(summary: RunSummary | ReplaySummary,
                    reference: dict[str, dict[str, float]] | None = None,
                    reference_source: str = "") -> list[str]:
    """The estimators' table (:func:`summary_table`), their consistency, the published
    numbers beside them, and the notes: the watchdog's, and each one's diagnostics."""
    estimators: dict[str, EstimatorSummary] = summary.estimators
    reference = {name: row for name, row in (reference or {}).items() if name in estimators}
    titles = ["estimator", *(t for _, t in TABLE_COLUMNS), *(t for _, t in EXTRA_COLUMNS),
              "used", "gated"]
    rows: list[tuple[str, ...]] = [tuple(titles)]
    for name, e in estimators.items():
        rows.append((name, *(f"{getattr(e, k):.4f}" for k, _ in TABLE_COLUMNS),
                     *(f"{getattr(e, k):.4f}" if k == "final_error_m" else f"{getattr(e, k):.2f}"
                       for k, _ in EXTRA_COLUMNS), str(e.updates), str(e.rejected)))
    consistency = ["", *_consistency_table(
        (name, e.rpe_trans_m, e.rpe_rot_rad, e.nis_mean, e.nis_in_bounds)
        for name, e in estimators.items())]
    published: list[str] = []
    if reference:  # the paper's numbers in a table of their own, beside ours in layout
        source = reference_source or "published"
        table: list[tuple[str, ...]] = [(source, *(t for _, t in TABLE_COLUMNS))]
        for name, row in reference.items():
            table.append((name, *(f"{row[k]:g}" if k in row else "-" for k, _ in TABLE_COLUMNS)))
        published = ["", *_table(table)]
    notes = ["", "errors in m and rad; cpu s: process time in the estimator; final: position "
             "error at the end [m];",
             "nees/nees3: mean NEES of the position (expected 2) and the pose (expected 3); "
             "used/gated: landmark observations used and rejected by the gate;",
             "rpe 1 m: RMSE of the relative pose error over 1 m of travel (as evo_rpe --delta 1 "
             "--delta_unit m); nis/dof: the innovations' mean NIS per degree of freedom "
             "(expected 1), and the share inside their chi-square 95% interval"]
    notes += ["", *watchdog_lines(summary)]
    diagnostics = _diagnostic_lines({
        name: {key: f"{d.mean:.4g} (last {d.final:.4g})" for key, d in e.diagnostics.items()}
        for name, e in estimators.items()})
    if diagnostics:
        notes += ["", "diagnostics, mean over the updates (last value):", *diagnostics]
    return _table(rows) + consistency + published + _wrapped(notes)


def replay_table(summary: ReplaySummary) -> str:
    """A replay's headline numbers, then the estimators' table as a run's."""
    lidar = summary.lidar
    head = [
        f"replay of {summary.source} through scenario {summary.scenario} (world "
        f"{summary.world}, seed {summary.seed}): {summary.sim_s:.2f} s recorded, replayed in "
        f"{summary.wall_s:.2f} s, {summary.distance_m:.2f} m driven (truth: {summary.truth})",
        f"watched and relocalised as in the loop: {summary.estimator_in_loop}"
        + ("" if summary.calibration == UNCALIBRATED else
           f" (calibration: {summary.calibration})"),
        f"lidar: {lidar.scans} scans, {lidar.observations} landmark observations, "
        f"longest stretch without one {lidar.longest_blind_s:.1f} s",
        "",
    ]
    return "\n".join(_wrapped(head) + estimator_lines(summary))


def _consistency_table(rows: Iterable[tuple[str, float | None, float | None, float | None,
                                             float | None]]) -> list[str]:
    """Per estimator: the relative pose error over 1 m, and the NIS ("-": not reported)."""
    return _table([("estimator", "rpe 1 m [m]", "rpe 1 m [rad]", "nis/dof", "nis in 95%"),
                   *((name, _maybe(trans, ".4f"), _maybe(rot, ".4f"), _maybe(nis, ".2f"),
                      _maybe(inside, ".0%")) for name, trans, rot, nis, inside in rows)])


def _maybe(value: float | None, form: str) -> str:
    return "-" if value is None else format(value, form)


def navigation_line(driven: float | None, optimal: float | None, spl: float | None,
                    time_to_goal: float | None, clearance: float | None, jerk: float | None,
                    curvature: float | None) -> str:
    """How the robot drove, in one line: the path against the shortest possible, SPL, time
    to the goal, least clearance, smoothness (``driven`` None: a sweep's means)."""
    path = (f"driven {driven:.2f} m against the shortest possible" if driven is not None
            else "means over the runs: shortest possible path")
    parts = [f"{path} {_maybe(optimal, '.2f')} m (SPL {_maybe(spl, '.3f')})",
             f"time to goal {_maybe(time_to_goal, '.1f')} s",
             f"least clearance {_maybe(clearance, '.3f')} m",
             f"jerk {_maybe(jerk, '.4g')} m^2/s^5", f"curvature {_maybe(curvature, '.3f')} /m"]
    return "navigation: " + ", ".join(parts)


def sweep_table(summary: SweepSummary) -> str:
    """A sweep's summary: errors with their spread, the ANEES test, the paired comparisons,
    and each estimator's diagnostics averaged over the runs."""
    failed = f", {len(summary.failed)} failed" if summary.failed else ""
    head = [f"scenario {summary.scenario or '?'}: {summary.runs} runs{failed}"]
    if not summary.runs or summary.goal_rate is None:
        return "\n".join([*head, "no run finished"])
    head.append(f"goal reached in {100 * summary.goal_rate:.0f}% of runs, "
                f"{summary.collisions} collisions")
    head += _wrapped([navigation_line(None, summary.optimal_path_m, summary.spl_mean,
                                      summary.time_to_goal_mean_s, summary.min_clearance_m,
                                      summary.path_jerk_mean, summary.path_curvature_mean)])
    head.append("")
    rows: list[tuple[str, ...]] = [("estimator", "rmse pos", "+/-", "mae x", "mae y", "mae th",
                                    "cpu s", "ANEES", "95% interval", "inside", "consistent")]
    for name, e in summary.estimators.items():
        rows.append((name, f"{e.rmse_pos_mean:.4f}", f"{e.rmse_pos_std:.4f}",
                     f"{e.mae_x_mean:.4f}", f"{e.mae_y_mean:.4f}", f"{e.mae_theta_mean:.4f}",
                     f"{e.cpu_s_mean:.3f}", f"{e.anees:.2f}",
                     f"[{e.anees_low:.2f}, {e.anees_high:.2f}]",
                     f"{100 * e.anees_in_bounds:.0f}%",
                     "yes" if e.anees_consistent else "no"))
    lines = head + _table(rows) + [""] + _consistency_table(
        (name, e.rpe_trans_m_mean, e.rpe_rot_rad_mean, e.nis_mean, e.nis_in_bounds)
        for name, e in summary.estimators.items()) + [""]
    for c in summary.comparisons.values():
        lines.append(f"{c.ours} beats {c.other} on {100 * c.win_rate:.0f}% of seeds "
                     f"(Wilcoxon signed-rank p = {c.p_value:.3g})")
    lines.append("ANEES of the position (2 degrees of freedom); the full pose's is in "
                 "summary.json (anees3)")
    diagnostics = _diagnostic_lines({
        name: {key: f"{value:.4g}" for key, value in e.diagnostics.items()}
        for name, e in summary.estimators.items()})
    if diagnostics:
        lines += ["diagnostics, mean over the runs:", *diagnostics]
    return "\n".join(lines)
