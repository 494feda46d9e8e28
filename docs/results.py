"""The docs' results tables, made from the sweep folders kept in ``docs/results/``, so that no
number in them is copied by hand.

From the repository root::

    python docs/results.py            # write every table into its page, between its markers
    python docs/results.py --check    # exit 1, naming each page, if a table is not what it writes
    python docs/results.py --sweep [NAME ...] [--jobs J]   # run the sweeps again (minutes)

A table stands in its page between ``<!-- results: KEY -->`` and ``<!-- /results -->``; KEY
names one of :data:`TABLES`. Each sweep folder ``docs/results/NAME`` holds what ``testbed sweep
SCENARIO --runs N --out docs/results/NAME`` writes, less the per-step NEES (``run-seedN.npz``)
and ``anees.csv``: its ``summary.json`` and one ``run-seedN.json`` a run, which is all the
tables read. ``--sweep`` runs the sweeps of :data:`SWEEPS` (all, or those named) into their
folders, one after another, and then writes the tables; with ``paper`` it also redraws
``docs/anees_paper.png`` from the sweep's ``anees.csv`` (needs ``pip install '.[docs]'``).
``tests/test_docs_results.py`` runs the check.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
RESULTS = DOCS / "results"
sys.path.insert(0, str(DOCS))  # the sibling scripts, run as `python docs/results.py`

import calibration_table  # noqa: E402
import sweep_tables as st  # noqa: E402

# sweep folder -> (the scenario it sweeps: a shipped name or a path from the root, its runs)
SWEEPS: dict[str, tuple[str, int]] = {
    "paper": ("paper", 20),
    "noise_burst": ("noise_burst", 20),
    "slippery": ("slippery", 20),
    "paper_uncalibrated": ("docs/uncalibrated/paper.toml", 20),
    "noise_burst_uncalibrated": ("docs/uncalibrated/noise_burst.toml", 20),
    "slippery_uncalibrated": ("docs/uncalibrated/slippery.toml", 20),
    **{f"{s}_{v}": (f"docs/results/variants/{s}_{v}.toml", 20)
       for s in ("paper", "noise_burst", "slippery") for v in ("per_axis", "weighted_average")},
    "faults": ("faults", 5),
    "sparse": ("sparse", 20),
    "clutter": ("clutter", 20),
    "crowd": ("crowd", 20),
    "rooms": ("rooms", 20),
    "paper_amcl_nav2": ("docs/results/variants/paper_amcl_nav2.toml", 20),
    "rooms_kidnap": ("docs/results/variants/rooms_kidnap.toml", 20),
    "rooms_global": ("docs/results/variants/rooms_global.toml", 20),
}
PERCEPTION = ("sparse", "clutter", "crowd")  # the sweeps with the scan detector
LOST_BEFORE_M = 0.05  # [m] an estimator this far off before a fault was already lost
FILTERS = ("ekf", "ukf", "faukf", "aukf")
# the sweeps AMCL runs in, beside the Kalman filters (in rooms, in the loop, without them)
AMCL_SWEEPS = ("paper", "noise_burst", "slippery", "faults", "sparse", "clutter", "crowd",
               "rooms")
VARIANTS = (("", "paper's (trace DOM, centroid)"), ("_per_axis", '`dom = "per_axis"`'),
            ("_weighted_average", '`defuzzify = "weighted_average"` (eq. 37)'))
PAGES = (ROOT / "README.md", DOCS / "results" / "index.md", DOCS / "model" / "calibration.md",
         DOCS / "guides" / "faults.md", DOCS / "model" / "perception.md")
MARKER = re.compile(r"(<!-- results: (?P<key>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results -->)",
                    re.DOTALL)


def _folder(name: str) -> Path:
    return RESULTS / name


def readme_table() -> list[str]:
    """The README's one table: ``paper``'s position error and consistency per estimator."""
    summary = st.summary_of(_folder("paper"))
    first = next(iter(summary["estimators"].values()))
    lines = ["| estimator | position RMSE [mm] | ANEES position "
             f"[{first['anees_low']:.2f}, {first['anees_high']:.2f}] | steps inside "
             f"| ANEES pose [{first['anees3_low']:.2f}, {first['anees3_high']:.2f}] "
             "| steps inside |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, e in summary["estimators"].items():
        lines.append(f"| {name} | {1e3 * e['rmse_pos_mean']:.1f} +/- "
                     f"{1e3 * e['rmse_pos_std']:.1f} | {e['anees']:.2f} "
                     f"| {st.pct(e['anees_in_bounds'])} | {e['anees3']:.2f} "
                     f"| {st.pct(e['anees3_in_bounds'])} |")
    return lines


def sweep_block(name: str) -> Callable[[], list[str]]:
    """A sweep's estimator table, its outcome, and the pairs in a folded block."""

    def make() -> list[str]:
        folder = _folder(name)
        return [*st.estimator_table(folder), "", st.outcome(folder), "",
                f'<details markdown="1"><summary>Which beats which on {name}</summary>', "",
                *st.pair_table(folder), "", "</details>"]

    return make


def calibration_effect() -> list[str]:
    """Each filter uncalibrated and calibrated, scenario by scenario."""
    lines = ["| scenario | filter | rmse pos [mm] uncalibrated / calibrated "
             "| ANEES pos (inside) uncalibrated / calibrated "
             "| ANEES pose (inside) uncalibrated / calibrated |",
             "| --- | --- | --- | --- | --- |"]
    for scenario in ("paper", "noise_burst", "slippery"):
        before = st.summary_of(_folder(f"{scenario}_uncalibrated"))["estimators"]
        after = st.summary_of(_folder(scenario))["estimators"]
        for name in FILTERS:
            b, a = before[name], after[name]
            lines.append(
                f"| `{scenario}` | {name} | {1e3 * b['rmse_pos_mean']:.1f} / "
                f"{1e3 * a['rmse_pos_mean']:.1f} "
                f"| {b['anees']:.2f} ({st.pct(b['anees_in_bounds'])}) / {a['anees']:.2f} "
                f"({st.pct(a['anees_in_bounds'])}) "
                f"| {b['anees3']:.2f} ({st.pct(b['anees3_in_bounds'])}) / {a['anees3']:.2f} "
                f"({st.pct(a['anees3_in_bounds'])}) |")
    return lines


def variants_table() -> list[str]:
    """The FAUKF's variants, each against the UKF of its own sweep."""
    lines = ["| scenario | FAUKF variant | rmse pos [mm] (UKF's) | ANEES pos (inside) "
             "| ANEES pose (inside) | lower than the UKF on | Wilcoxon p |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for scenario in ("paper", "noise_burst", "slippery"):
        for suffix, label in VARIANTS:
            summary = st.summary_of(_folder(scenario + suffix))
            f, u = summary["estimators"]["faukf"], summary["estimators"]["ukf"]
            versus = summary["comparisons"]["faukf_vs_ukf"]
            lines.append(
                f"| `{scenario}` | {label} | {1e3 * f['rmse_pos_mean']:.2f} "
                f"({1e3 * u['rmse_pos_mean']:.2f}) "
                f"| {f['anees']:.2f} ({st.pct(f['anees_in_bounds'])}) "
                f"| {f['anees3']:.2f} ({st.pct(f['anees3_in_bounds'])}) "
                f"| {st.pct(versus['win_rate'])} of {summary['runs']} seeds "
                f"| {versus['p_value']:.2g} |")
    return lines


def _fault_label(fault: dict) -> str:
    kind = fault["kind"]
    detail = {"spurious_landmarks": lambda: f"{fault['rate_hz']:g} Hz",
              "lidar_bias": lambda: f"{100 * fault['range_m']:g} cm, {fault['bearing_deg']:g} deg",
              "wheel_stall": lambda: fault["wheel"], "encoder_freeze": lambda: fault["wheel"],
              "kidnap": lambda: (f"{fault['offset'][0]:g} m, {fault['offset'][1]:g} m, "
                                 f"{fault['offset'][2]:g} deg")}.get(kind)
    return f"{kind} ({detail()})" if detail else kind


def faults_table() -> list[str]:
    """Each fault of the ``faults`` scenario: when, and how long each filter took to recover,
    at seed 0 and over the sweep's seeds. A filter already LOST_BEFORE_M off before a fault
    reads "lost before" (its recovery time would measure a return to where it was)."""
    from testbed.config import resources

    with (resources.data_dir("scenario") / "faults.toml").open("rb") as handle:
        scheduled = tomllib.load(handle)["faults"]
    runs = st.runs_of(_folder("faults"))
    first = runs[0]

    def seconds(fault: dict, name: str) -> str:
        if fault["error_before_m"][name] > LOST_BEFORE_M:
            return "lost before"
        value = fault["recovery_s"][name]
        return "never" if value is None else f"{value:.1f}"

    def recovered(k: int, name: str) -> int:
        return sum(r["faults"][k]["recovery_s"][name] is not None
                   and r["faults"][k]["error_before_m"][name] <= LOST_BEFORE_M for r in runs)

    others = [n for n in FILTERS if n != first["estimator_in_loop"]]
    lines = [f"| fault | when [s] | FAUKF recovery [s] | {', '.join(n.upper() for n in others)} "
             f"recovery [s] | AMCL recovery [s] | FAUKF recovered, seeds 0-{len(runs) - 1} "
             "| AMCL recovered |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for k, (fault, given) in enumerate(zip(first["faults"], scheduled, strict=True)):
        when = (f"{fault['from_s']:g}" if fault["from_s"] == fault["to_s"]
                else f"{fault['from_s']:g}-{fault['to_s']:g}")
        lines.append(f"| {_fault_label(given)} | {when} | {seconds(fault, 'faukf')} "
                     f"| {', '.join(seconds(fault, n) for n in others)} "
                     f"| {seconds(fault, 'amcl')} | {recovered(k, 'faukf')} of {len(runs)} "
                     f"| {recovered(k, 'amcl')} of {len(runs)} |")
    return lines


def faults_seed0() -> list[str]:
    """Seed 0 of ``faults``: each time the estimator in the loop was lost and set again, and
    where each estimator ended."""
    run = st.runs_of(_folder("faults"))[0]
    lines = ["| judged lost at [s] | set again at [s] | the fix moved the estimate by [mm] |",
             "| --- | --- | --- |"]
    for fix in run["relocalisations"]:
        lines.append(f"| {fix['lost_at_s']:.1f} | {fix['fixed_at_s']:.1f} "
                     f"| {1e3 * fix['jump_m']:.0f} |")
    lines += ["", "| estimator | judged diverged at [s] | position error at the end [m] |",
              "| --- | --- | --- |"]
    for name, e in run["estimators"].items():
        when = "never" if e["diverged_at_s"] is None else f"{e['diverged_at_s']:.1f}"
        lines.append(f"| {name} | {when} | {e['final_error_m']:.3f} |")
    arrived = run["time_to_goal_s"]
    lines += ["", f"The robot reached the goal after {arrived:.1f} s."
              if arrived is not None else "The robot did not reach the goal."]
    return lines


def perception_table() -> list[str]:
    """The scan detector and each filter's pairing on the sweeps that use them, over all
    their runs: what was detected against the truth, and how each filter paired it."""
    lines = ["| scenario | detections | of poles | false | poles missed | filter "
             "| paired right | wrongly | left out | false ones paired | rmse pos [mm] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in PERCEPTION:
        summary = st.summary_of(_folder(name))
        p = summary["perception"]
        for k, filter_name in enumerate(FILTERS):
            e = summary["estimators"][filter_name]
            a = e["association"]
            head = (f"| `{name}` | {p['detections']:,} | {p['true_detections']:,} "
                    f"| {p['false_detections']:,} | {p['missed']:,} " if k == 0
                    else "| | | | | ")
            lines.append(f"{head}| {filter_name} | {a['correct']:,} | {a['wrong']:,} "
                         f"| {a['missed']:,} | {a['false_accepted']:,} "
                         f"| {1e3 * e['rmse_pos_mean']:.1f} +/- {1e3 * e['rmse_pos_std']:.1f} |")
    return lines


def amcl_table() -> list[str]:
    """AMCL against the EKF and the FAUKF on each sweep: accuracy, consistency, cost, and the
    share of seeds on which it is the more accurate."""
    lines = ["| sweep | AMCL rmse pos [mm] | EKF | FAUKF | AMCL ANEES pos (inside) | EKF's "
             "| AMCL cpu [s] a run | EKF's | AMCL lower than the EKF on | Wilcoxon p |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in AMCL_SWEEPS:
        folder = _folder(name)
        estimators = st.summary_of(folder)["estimators"]
        a, e, f = estimators["amcl"], estimators["ekf"], estimators["faukf"]
        runs = st.runs_of(folder)
        diffs = [r["estimators"]["amcl"]["rmse_pos"] - r["estimators"]["ekf"]["rmse_pos"]
                 for r in runs]
        wins = sum(d < 0 for d in diffs) / len(diffs)
        lines.append(
            f"| `{name}` | {1e3 * a['rmse_pos_mean']:.1f} +/- {1e3 * a['rmse_pos_std']:.1f} "
            f"| {1e3 * e['rmse_pos_mean']:.1f} | {1e3 * f['rmse_pos_mean']:.1f} "
            f"| {a['anees']:.3g} ({st.pct(a['anees_in_bounds'])}) "
            f"| {e['anees']:.3g} ({st.pct(e['anees_in_bounds'])}) "
            f"| {a['cpu_s_mean']:.3f} | {e['cpu_s_mean']:.3f} "
            f"| {st.pct(wins)} of {len(diffs)} seeds | {st.wilcoxon_p(diffs):.2g} |")
    return lines


def amcl_defaults_table() -> list[str]:
    """AMCL on ``paper`` with our defaults, with Nav2's laser model, and with Nav2's every
    default: accuracy, consistency, and the seeds on which it lost the robot."""
    folder = _folder("paper_amcl_nav2")
    estimators = st.summary_of(folder)["estimators"]
    runs = st.runs_of(folder)
    lines = ["| AMCL | rmse pos [mm] | median [mm] | ANEES pos (inside) | seeds beyond 0.1 m "
             "| cpu [s] a run |", "| --- | --- | --- | --- | --- | --- |"]
    for name, label in (("amcl", "ours"), ("amcl_cube", "ours, with Nav2's cubed sum"),
                        ("amcl_alpha", "ours, with Nav2's alphas"),
                        ("amcl_nav2", "Nav2's every default")):
        e = estimators[name]
        rmse = sorted(r["estimators"][name]["rmse_pos"] for r in runs)
        lost = sum(value > 0.1 for value in rmse)
        lines.append(f"| {label} (`{name}`) | {1e3 * e['rmse_pos_mean']:.1f} "
                     f"| {1e3 * rmse[len(rmse) // 2]:.1f} "
                     f"| {e['anees']:.3g} ({st.pct(e['anees_in_bounds'])}) "
                     f"| {lost} of {len(runs)} | {e['cpu_s_mean']:.3f} |")
    return lines


def kidnap_table() -> list[str]:
    """The two answers to a kidnapped robot: in ``faults``, the FAUKF in the loop set again by
    the relocaliser from the poles, AMCL beside it on its random particles; in
    ``rooms_kidnap``, AMCL in the loop on its random particles, with no poles to help. A run
    in which the estimator was already LOST_BEFORE_M off before the kidnap is counted apart
    (the recovery time measures a return to where it was)."""
    lines = ["| sweep | estimator | found again by | already lost before | recovered "
             "| recovery [s], median (slowest) | goal reached | collisions |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for folder_name, names in (("faults", ("faukf", "amcl")), ("rooms_kidnap", ("amcl",))):
        runs = st.runs_of(_folder(folder_name))
        kidnap = [next(f for f in r["faults"] if f["kind"] == "kidnap") for r in runs]
        goal = sum(r["goal_reached"] for r in runs)
        collisions = sum(r["collisions"] for r in runs)
        in_loop = runs[0]["estimator_in_loop"]
        for name in names:
            lost = [k["error_before_m"][name] > LOST_BEFORE_M for k in kidnap]
            times = sorted(k["recovery_s"][name] for k, was in zip(kidnap, lost, strict=True)
                           if not was and k["recovery_s"][name] is not None)
            how = ("the relocaliser, from the poles" if name == in_loop and name != "amcl"
                   else "its random particles")
            where = "in the loop" if name == in_loop else "beside it"
            spread = f"{times[len(times) // 2]:.1f} ({times[-1]:.1f})" if times else "-"
            lines.append(f"| `{folder_name}` | {name} ({where}) | {how} | {sum(lost)} "
                         f"| {len(times)} of {len(runs) - sum(lost)} | {spread} "
                         f"| {goal} of {len(runs)} | {collisions} |")
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {
    "readme": readme_table,
    "paper": sweep_block("paper"),
    "noise_burst": sweep_block("noise_burst"),
    "slippery": sweep_block("slippery"),
    "calibration-effect": calibration_effect,
    "faukf-variants": variants_table,
    "calibrations": calibration_table.table,
    "faults": faults_table,
    "faults-seed0": faults_seed0,
    "perception": perception_table,
    **{name: sweep_block(name) for name in PERCEPTION},
    "rooms": sweep_block("rooms"),
    "amcl": amcl_table,
    "amcl-defaults": amcl_defaults_table,
    "kidnap": kidnap_table,
    "rooms_global": sweep_block("rooms_global"),
}


def rewrite(text: str, page: Path) -> str:
    """The page with every marked table made anew."""

    def replace(match: re.Match[str]) -> str:
        key = match.group("key")
        if key not in TABLES:
            raise SystemExit(f"{page.relative_to(ROOT)}: no results table {key!r} "
                             f"(known: {', '.join(TABLES)})")
        return match.group(1) + "\n".join(TABLES[key]()) + "\n" + match.group(4)

    return MARKER.sub(replace, text)


def write(check: bool) -> int:
    stale = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        made = rewrite(text, page)
        if made == text:
            continue
        if check:
            stale.append(str(page.relative_to(ROOT)))
        else:
            page.write_text(made, encoding="utf-8")
            print(f"wrote {page.relative_to(ROOT)}")
    if stale:
        print("stale results tables (run `python docs/results.py`): " + ", ".join(stale),
              file=sys.stderr)
        return 1
    return 0


def sweep(names: list[str], jobs: int | None) -> None:
    """Run the sweeps again into their folders, keeping only what the tables read."""
    for name in names:
        scenario, runs = SWEEPS[name]
        folder = _folder(name)
        shutil.rmtree(folder, ignore_errors=True)
        command = [sys.executable, "-m", "testbed", "sweep", scenario, "--runs", str(runs),
                   "--out", str(folder)]
        if jobs is not None:
            command += ["--jobs", str(jobs)]
        print("$ testbed " + " ".join(command[3:]).replace(f"{ROOT}/", ""), flush=True)
        subprocess.run(command, cwd=ROOT, check=True)
        if name == "paper":
            import plot_anees  # matplotlib: pip install '.[docs]'

            plot_anees.main(folder, DOCS / "anees_paper.png")
        for path in [*folder.glob("run-seed*.npz"), folder / "anees.csv"]:
            path.unlink(missing_ok=True)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python docs/results.py", description=__doc__.split(
        "\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a page's tables are not what the folders give")
    parser.add_argument("--sweep", nargs="*", metavar="NAME", choices=list(SWEEPS),
                        help=f"run these sweeps again first (default all: {', '.join(SWEEPS)})")
    parser.add_argument("--jobs", type=int, metavar="J", help="worker processes per sweep")
    args = parser.parse_args(argv)
    if args.sweep is not None:
        sweep(args.sweep or list(SWEEPS), args.jobs)
    return write(args.check)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
