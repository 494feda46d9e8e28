"""``testbed compare``: a statistical regression gate between two sweeps of the same world,
route and seeds, a baseline (the main branch's, say) and a candidate (a change's).

Per estimator that both ran, on a metric where lower is better (the position RMSE by
default), the seeds pair the runs, and the candidate's change is measured on the paired
differences ``candidate - baseline``:

- the relative change of the mean, ``mean(candidate) / mean(baseline) - 1``, with a
  bootstrap confidence interval (the seeds resampled, ``BOOTSTRAP`` times, from a fixed seed;
  the two-sided ``1 - alpha`` percentile interval);
- the Wilcoxon signed-rank test of the differences, one-sided: is the candidate higher?

The candidate regresses on an estimator when its change is worse than ``margin`` with
significance: the interval's lower end above ``margin`` and the Wilcoxon p below ``alpha``.
A single seed's error is noise; the gate never judges one. The estimators, planner and
controller may differ between the two: that is what a candidate changes, with the code.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import wilcoxon

from testbed.core.errors import TestbedError
from testbed.evaluation.summary import ResultsFormatError, RunSummary

BOOTSTRAP = 10_000
LOWER_IS_BETTER = ("rmse_pos", "rmse_x", "rmse_y", "rmse_theta", "mae_x", "mae_y", "mae_theta",
                   "final_error_m", "rpe_trans_m", "rpe_rot_rad", "cpu_s")


@dataclass(frozen=True)
class Verdict:
    """One estimator's paired comparison."""

    estimator: str
    runs: int
    baseline_mean: float
    candidate_mean: float
    difference: float  # the mean of the paired differences, candidate - baseline
    change: float  # mean(candidate) / mean(baseline) - 1
    change_low: float  # its bootstrap interval
    change_high: float
    worse_on: float  # share of seeds on which the candidate is higher
    p_value: float  # Wilcoxon signed-rank, one-sided (the candidate higher)
    regressed: bool
    lost: int = 0  # seeds on which the candidate has no value of the metric and the baseline has


def read_runs(folder: Path) -> dict[int, dict[str, Any]]:
    """A sweep folder's finished runs by seed (the runs that failed left out)."""
    if not folder.is_dir():
        raise TestbedError(f"{folder}: no such sweep folder")
    runs: dict[int, dict[str, Any]] = {}
    for path in sorted(folder.glob("run-seed*.json")):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            raise TestbedError(f"{path}: is not a run's results (unreadable JSON)") from None
        if not isinstance(data, dict) or not isinstance(data.get("seed"), int):
            raise TestbedError(f"{path}: is not a run's results (no seed)")
        if "error" not in data:
            try:
                RunSummary.from_json(data)  # a sweep's fingerprint is no field: left alone
            except ResultsFormatError as err:
                raise TestbedError(f"{path}: is not a run's results ({err})") from None
            runs[data["seed"]] = data
    if not runs:
        raise TestbedError(f"{folder}: holds no finished run (run-seedN.json)")
    return runs


def check_comparable(baseline: dict[int, dict[str, Any]], candidate: dict[int, dict[str, Any]],
                     names: tuple[Path, Path]) -> None:
    """The same seeds, and for each seed the same world and route (the shortest path from
    the start to the goal, which only the world, the start, the waypoints and the goal and
    the robot set); otherwise one line saying what differs."""
    a, b = names
    if set(baseline) != set(candidate):
        only = sorted(set(baseline) ^ set(candidate))
        listed = ", ".join(map(str, only[:5])) + (f" and {len(only) - 5} more"
                                                  if len(only) > 5 else "")
        raise TestbedError(f"{b}: not the seeds of {a} (seeds {listed} are in one only): "
                           "sweep both with the same --runs and --seed0")
    for seed in sorted(baseline):
        x, y = baseline[seed], candidate[seed]
        if x.get("world") != y.get("world"):
            raise TestbedError(f"{b}: seed {seed} ran world {y.get('world')!r}, {a} world "
                               f"{x.get('world')!r}: compare sweeps of the same world")
        ox, oy = x.get("optimal_path_m"), y.get("optimal_path_m")
        if (ox is None) != (oy is None) or (ox is not None and oy is not None and not
                                             math.isclose(ox, oy, rel_tol=1e-9, abs_tol=1e-9)):
            raise TestbedError(f"{b}: seed {seed} drove another route than {a} (shortest "
                               f"path {oy} m against {ox} m): compare sweeps of the same start, "
                               "waypoints and goal")


def compare_runs(baseline: dict[int, dict[str, Any]], candidate: dict[int, dict[str, Any]],
                 metric: str = "rmse_pos", alpha: float = 0.05,
                 margin: float = 0.05) -> list[Verdict]:
    """The verdict per estimator both ran (module docstring)."""
    seeds = sorted(baseline)
    first = baseline[seeds[0]]["estimators"]
    names = [n for n in first if all(n in candidate[s]["estimators"] for s in seeds)]
    verdicts = []
    for name in names:
        x = np.array([_metric(baseline[s], name, metric) for s in seeds])
        y = np.array([_metric(candidate[s], name, metric) for s in seeds])
        keep = np.isfinite(x) & np.isfinite(y)
        lost = int(np.sum(np.isfinite(x) & ~np.isfinite(y)))  # a regression in itself
        baseline_mean = float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else math.nan
        x, y = x[keep], y[keep]
        if len(x) == 0 or float(np.mean(x)) <= 0.0:  # nothing to measure a change against
            if lost:
                nan = math.nan
                verdicts.append(Verdict(name, len(x), baseline_mean, candidate_mean=nan,
                                        difference=nan, change=nan, change_low=nan,
                                        change_high=nan, worse_on=nan, p_value=nan,
                                        regressed=True, lost=lost))
            continue
        change = float(np.mean(y) / np.mean(x) - 1.0)
        sample = np.random.default_rng(0).integers(0, len(x), size=(BOOTSTRAP, len(x)))
        resampled = np.mean(y[sample], axis=1) / np.maximum(np.mean(x[sample], axis=1),
                                                            1e-300) - 1.0
        low, high = np.quantile(resampled, [alpha / 2, 1 - alpha / 2])
        differences = y - x
        tied = bool(np.all(differences == 0))  # Wilcoxon has nothing to rank
        p = 1.0 if tied else float(wilcoxon(y, x, alternative="greater").pvalue)
        verdicts.append(Verdict(name, len(x), float(np.mean(x)), float(np.mean(y)),
                                float(np.mean(differences)), change,
                                float(low), float(high), float(np.mean(differences > 0)), p,
                                bool(low > margin and p < alpha) or lost > 0, lost))
    return verdicts


def _metric(run: dict[str, Any], estimator: str, metric: str) -> float:
    value = run["estimators"][estimator].get(metric)
    return float(value) if isinstance(value, int | float) else math.nan


def markdown(verdicts: list[Verdict], metric: str, alpha: float, margin: float,
             names: tuple[Path, Path]) -> str:
    """The comparison as Markdown, for a CI to post as a comment."""
    regressed = [v.estimator for v in verdicts if v.regressed]
    head = (f"**testbed compare**: `{names[1]}` against `{names[0]}`, {metric}, "
            f"{verdicts[0].runs if verdicts else 0} paired seeds, margin {margin:.0%}, "
            f"alpha {alpha:g}: "
            + (f"**regressed** ({', '.join(regressed)})" if regressed else "no regression"))
    rows = ["| estimator | baseline | candidate | paired difference | change | interval | "
            "worse on | Wilcoxon p | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for v in verdicts:
        rows.append(f"| {v.estimator} | {v.baseline_mean:.4g} | {v.candidate_mean:.4g} | "
                    f"{v.difference:+.3g} | {v.change:+.1%} | "
                    f"[{v.change_low:+.1%}, {v.change_high:+.1%}] | "
                    f"{v.worse_on:.0%} | {v.p_value:.3g} | "
                    f"{'regressed' if v.regressed else 'ok'}{_lost(v, metric)} |")
    return "\n".join([head, "", *rows]) + "\n"


def verdict_line(v: Verdict, metric: str) -> str:
    """One line: what changed by how much, and whether that is a regression."""
    return (f"{v.estimator}: {metric} {v.baseline_mean:.4g} -> {v.candidate_mean:.4g} "
            f"({v.difference:+.3g} a seed, {v.change:+.1%}, interval [{v.change_low:+.1%}, "
            f"{v.change_high:+.1%}], higher on {v.worse_on:.0%} of {v.runs} seeds, Wilcoxon "
            f"p = {v.p_value:.3g}){_lost(v, metric)}"
            + (": REGRESSED" if v.regressed else ""))


def _lost(v: Verdict, metric: str) -> str:
    return f", no {metric} on {v.lost} of the candidate's seeds" if v.lost else ""
