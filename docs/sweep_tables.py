"""Print the README's tables of one sweep (README, "Results"): the estimators' errors and
consistency, and which estimator beats which on the position RMSE, seed by seed (win rate and
the Wilcoxon signed-rank p of the paired differences).

    python docs/sweep_tables.py DIR
"""

from __future__ import annotations

import json
import sys
from itertools import combinations
from pathlib import Path

from scipy.stats import wilcoxon


def _pct(share: float) -> str:
    return f"{100 * share:.0f}%"


def main(folder: Path) -> None:
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    print("| estimator | mae x [m] | mae y [m] | mae theta [rad] | rmse pos [m] (+/- sd) | "
          "cpu [s] | ANEES pos [95% interval] | inside | ANEES pose [95% interval] | inside |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, e in summary["estimators"].items():
        print(f"| {name} | {e['mae_x_mean']:.4f} | {e['mae_y_mean']:.4f} "
              f"| {e['mae_theta_mean']:.4f} | {e['rmse_pos_mean']:.4f} +/- "
              f"{e['rmse_pos_std']:.4f} | {e['cpu_s_mean']:.3f} "
              f"| {e['anees']:.2f} [{e['anees_low']:.2f}, {e['anees_high']:.2f}] "
              f"| {_pct(e['anees_in_bounds'])} "
              f"| {e['anees3']:.2f} [{e['anees3_low']:.2f}, {e['anees3_high']:.2f}] "
              f"| {_pct(e['anees3_in_bounds'])} |")
    runs = [json.loads((folder / f"run-seed{seed}.json").read_text(encoding="utf-8"))
            for seed in summary["seeds"]]
    runs = [r for r in runs if "estimators" in r]
    names = list(summary["estimators"])
    rmse = {n: [r["estimators"][n]["rmse_pos"] for r in runs] for n in names}
    print()
    print("| pair (a against b) | a lower on | Wilcoxon p |")
    print("| --- | --- | --- |")
    for a, b in combinations(names, 2):
        diffs = [x - y for x, y in zip(rmse[a], rmse[b], strict=True)]
        wins = sum(d < 0 for d in diffs) / len(diffs)
        p = wilcoxon(diffs).pvalue if any(diffs) else 1.0
        print(f"| {a} against {b} | {_pct(wins)} of {len(diffs)} seeds | {p:.2g} |")
    reached = sum(r["goal_reached"] for r in runs) / len(runs)
    collisions = sum(r["collisions"] for r in runs)
    print(f"\ngoal reached in {_pct(reached)} of runs, {collisions} collisions")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
