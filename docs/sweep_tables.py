"""The tables of one sweep, made from its folder: the estimators' errors and consistency, which
estimator beats which on the position RMSE seed by seed (the share of seeds and the Wilcoxon
signed-rank p of the paired differences), and the runs' outcome.

    python docs/sweep_tables.py DIR    # print them

``docs/results.py`` writes them into the docs pages (``docs/results/index.md``, "Results").
"""

from __future__ import annotations

import json
import sys
from itertools import combinations
from pathlib import Path
from typing import Any

from scipy.stats import wilcoxon


def pct(share: float) -> str:
    return f"{100 * share:.0f}%"


def summary_of(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


def runs_of(folder: Path) -> list[dict[str, Any]]:
    """The runs of a sweep that finished, in the order of its seeds."""
    summary = summary_of(folder)
    runs = [json.loads((folder / f"run-seed{seed}.json").read_text(encoding="utf-8"))
            for seed in summary["seeds"]]
    return [r for r in runs if "estimators" in r]


def estimator_table(folder: Path) -> list[str]:
    """Per estimator: its mean errors, CPU time and ANEES with the share of steps inside."""
    lines = ["| estimator | mae x [m] | mae y [m] | mae theta [rad] | rmse pos [m] (+/- sd) | "
             "cpu [s] | ANEES pos [95% interval] | inside | ANEES pose [95% interval] | inside |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, e in summary_of(folder)["estimators"].items():
        lines.append(
            f"| {name} | {e['mae_x_mean']:.4f} | {e['mae_y_mean']:.4f} "
            f"| {e['mae_theta_mean']:.4f} | {e['rmse_pos_mean']:.4f} +/- "
            f"{e['rmse_pos_std']:.4f} | {e['cpu_s_mean']:.3f} "
            f"| {e['anees']:.2f} [{e['anees_low']:.2f}, {e['anees_high']:.2f}] "
            f"| {pct(e['anees_in_bounds'])} "
            f"| {e['anees3']:.2f} [{e['anees3_low']:.2f}, {e['anees3_high']:.2f}] "
            f"| {pct(e['anees3_in_bounds'])} |")
    return lines


def wilcoxon_p(diffs: list[float]) -> float:
    """The Wilcoxon signed-rank p of paired differences (1 if they are all zero)."""
    return float(wilcoxon(diffs).pvalue) if any(diffs) else 1.0


def pair_table(folder: Path) -> list[str]:
    """Every pair of estimators: on what share of seeds the first has the lower position
    RMSE, and the Wilcoxon signed-rank p of the paired differences."""
    runs = runs_of(folder)
    names = list(summary_of(folder)["estimators"])
    rmse = {n: [r["estimators"][n]["rmse_pos"] for r in runs] for n in names}
    lines = ["| pair (a against b) | a lower on | Wilcoxon p |", "| --- | --- | --- |"]
    for a, b in combinations(names, 2):
        diffs = [x - y for x, y in zip(rmse[a], rmse[b], strict=True)]
        wins = sum(d < 0 for d in diffs) / len(diffs)
        p = wilcoxon_p(diffs)
        lines.append(f"| {a} against {b} | {pct(wins)} of {len(diffs)} seeds | {p:.2g} |")
    return lines


def outcome(folder: Path) -> str:
    """The runs' outcome in a line: the goal rate, the collisions, and what the gate turned
    away of the landmark observations, per estimator."""
    runs = runs_of(folder)
    reached = sum(r["goal_reached"] for r in runs) / len(runs)
    collisions = sum(r["collisions"] for r in runs)
    observations = sum(r["lidar"]["observations"] for r in runs)
    gated = {n: sum(r["estimators"][n]["rejected"] for r in runs) for n in runs[0]["estimators"]}
    gated = {n: k for n, k in gated.items() if k}
    line = (f"Goal reached in {pct(reached)} of the {len(runs)} runs, "
            f"{collisions} collision{'' if collisions == 1 else 's'}; ")
    if not gated:
        line += f"the gate turned away none of the {observations:,} landmark observations. "
    else:
        line += (f"of the {observations:,} landmark observations the gate turned away "
                 + ", ".join(f"{k} ({n})" for n, k in gated.items()) + ". ")
    diverged = {n: sum(r["estimators"][n]["diverged"] for r in runs)
                for n in runs[0]["estimators"]}
    diverged = {n: k for n, k in diverged.items() if k}
    line += ("The watchdog judged " + ", ".join(f"{n} diverged in {k}" for n, k in
                                                diverged.items()) + f" of the {len(runs)} runs"
             if diverged else "The watchdog judged no estimator diverged")
    lost = sum(len(r["relocalisations"]) for r in runs)
    in_loop = runs[0]["estimator_in_loop"]
    return line + (f"; the {in_loop} in the loop was lost and set again {lost} times."
                   if lost else f"; the {in_loop} in the loop was never lost.")


def main(folder: Path) -> None:
    print("\n".join([*estimator_table(folder), "", *pair_table(folder), "", outcome(folder)]))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
