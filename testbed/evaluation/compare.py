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

The gate never passes on what it did not measure. A value of the metric is a finite number,
zero or more (null, NaN, infinite, negative or missing is no value). The candidate regresses
on an estimator too when it has no value on a seed the baseline has one on, when its run
failed on such a seed (its run file an error record), and when the change cannot be
measured in floating point (values so large that a mean or the interval overflows, or a
baseline of 0 on every seed under a candidate above it). A seed
on which the baseline's run failed, or the baseline has no value, is left out of the pairs.
An estimator only one sweep ran is listed as not compared; when the two have nothing to
compare (no estimator in common, or no value in the baseline), that is an error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from testbed.core.errors import TestbedError, printable, quoted
from testbed.core.files import MEGABYTE, UnreadableFile, read_text_bounded
from testbed.evaluation.summary import ResultsFormatError, RunSummary

BOOTSTRAP = 10_000
LOWER_IS_BETTER = ("rmse_pos", "rmse_x", "rmse_y", "rmse_theta", "mae_x", "mae_y", "mae_theta",
                   "final_error_m", "rpe_trans_m", "rpe_rot_rad", "cpu_s")
RUN_FILE_LIMIT = 64 * MEGABYTE  # a run's results are a few kilobytes
MAX_SEED = 2**63  # a sweep's seeds are below it (--seed0 + --runs at most 2^63)
NAME_LIMIT = 40  # characters of an estimator's name a message shows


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
    failed: tuple[int, ...] = ()  # seeds the candidate's run failed on; the baseline had a value
    measurable: bool = True  # False: a mean, the change or its interval overflows (a regression)


@dataclass(frozen=True)
class Outcome:
    """What a comparison found: a verdict per estimator both ran, and what it could not
    compare."""

    seeds: list[int]
    verdicts: list[Verdict]
    not_compared: dict[str, str] = field(default_factory=dict)  # estimator: why, in words
    # the seeds the candidate's run failed on and the baseline's finished, each its error
    failed: dict[int, str] = field(default_factory=dict)
    left_out: list[int] = field(default_factory=list)  # seeds the baseline's run failed on

    @property
    def regressed(self) -> bool:
        """Whether the candidate regressed: on an estimator, or by a run that failed."""
        return bool(self.failed) or any(v.regressed for v in self.verdicts)


def check_arguments(metric: str, alpha: float, margin: float) -> None:
    """A metric where lower is better, an alpha strictly between 0 and 1 and a margin from 0
    to 10; otherwise one line naming the option."""
    if metric not in LOWER_IS_BETTER:
        raise TestbedError(f"--metric: must be one of {', '.join(LOWER_IS_BETTER)} (lower is "
                           f"better), not {quoted(metric)}")
    if not (math.isfinite(alpha) and 0.0 < alpha < 1.0):
        raise TestbedError(f"--alpha: must lie between 0 and 1, not {alpha}")
    if not (math.isfinite(margin) and 0.0 <= margin <= 10.0):
        raise TestbedError(f"--margin: must be from 0 to 10 (a share: 0.05 is 5%), not {margin}")


def compare(baseline: Path, candidate: Path, metric: str = "rmse_pos", alpha: float = 0.05,
            margin: float = 0.05) -> Outcome:
    """The comparison of two sweep folders: read, checked comparable, and compared; a
    TestbedError, one line, if they are not comparable or have nothing to compare."""
    check_arguments(metric, alpha, margin)
    names = (baseline, candidate)
    base, cand = read_runs(baseline), read_runs(candidate)
    check_comparable(base, cand, names)
    outcome = compare_runs(base, cand, metric, alpha, margin)
    if not outcome.verdicts and not outcome.failed:
        raise TestbedError(_nothing_to_compare(outcome, names))
    return outcome


def read_runs(folder: Path) -> dict[int, dict[str, Any]]:
    """A sweep folder's runs by seed: each a run's results, or the error record of a run that
    failed (``{"seed": N, "error": "..."}``). A file that is neither is a one-line error
    naming it, as is a folder with none."""
    if not folder.is_dir():
        raise TestbedError(f"{folder}: no such sweep folder")
    runs: dict[int, dict[str, Any]] = {}
    for path in sorted(folder.glob("run-seed*.json")):
        data = _read_json(path)
        if not isinstance(data, dict) or not _is_seed(data.get("seed")):
            raise TestbedError(f"{path}: is not a run's results (no seed from 0 to 2^63)")
        seed: int = data["seed"]
        if path.name != f"run-seed{seed}.json":
            raise TestbedError(f"{path}: holds the run of seed {seed}, not the seed its name "
                               "says: each seed's run is in run-seedN.json")
        if "error" not in data:
            try:
                RunSummary.from_json(data)  # a sweep's fingerprint is no field: left alone
            except ResultsFormatError as err:
                raise TestbedError(f"{path}: is not a run's results "
                                   f"({printable(str(err), 200)})") from None
        runs[seed] = data
    if not runs:
        raise TestbedError(f"{folder}: holds no run's results (run-seedN.json)")
    return runs


def _read_json(path: Path) -> Any:
    try:
        return json.loads(read_text_bounded(path, RUN_FILE_LIMIT))
    except UnreadableFile as err:
        raise TestbedError(f"{path}: {err.problem}") from None
    except OSError as err:
        raise TestbedError(f"{path}: cannot read it ({err.strerror or err})") from None
    except RecursionError:
        raise TestbedError(f"{path}: is not a run's results (JSON nested too deep)") from None
    except (UnicodeDecodeError, ValueError):
        raise TestbedError(f"{path}: is not a run's results (unreadable JSON)") from None


def _is_seed(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < MAX_SEED


def _failed(run: dict[str, Any]) -> bool:
    return "error" in run


def check_comparable(baseline: dict[int, dict[str, Any]], candidate: dict[int, dict[str, Any]],
                     names: tuple[Path, Path]) -> None:
    """The same seeds, a run of the baseline that finished, and for each seed both finished
    the same world and route (the shortest path from the start to the goal, which only the
    world, the start, the waypoints and the goal and the robot set); otherwise one line
    saying what differs."""
    a, b = names
    if set(baseline) != set(candidate):
        only = sorted(set(baseline) ^ set(candidate))
        raise TestbedError(f"{b}: not the seeds of {a} (seeds {_listed(only)} are in one "
                           "only): sweep both with the same --runs and --seed0")
    if all(_failed(run) for run in baseline.values()):
        raise TestbedError(f"{a}: no run of the baseline finished (each run-seedN.json is an "
                           "error): nothing to compare against")
    for seed in sorted(baseline):
        x, y = baseline[seed], candidate[seed]
        if _failed(x) or _failed(y):
            continue
        if x.get("world") != y.get("world"):
            raise TestbedError(f"{b}: seed {seed} ran world {quoted(y.get('world'))}, {a} world "
                               f"{quoted(x.get('world'))}: compare sweeps of the same world")
        ox, oy = _number(x.get("optimal_path_m")), _number(y.get("optimal_path_m"))
        if (ox is None) != (oy is None) or (ox is not None and oy is not None and not
                                             math.isclose(ox, oy, rel_tol=1e-9, abs_tol=1e-9)):
            raise TestbedError(f"{b}: seed {seed} drove another route than {a} (shortest "
                               f"path {oy} m against {ox} m): compare sweeps of the same start, "
                               "waypoints and goal")


def _number(value: Any) -> float | None:
    """A results document's number as a float (an integer too large for one: infinite)."""
    if value is None:
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def compare_runs(baseline: dict[int, dict[str, Any]], candidate: dict[int, dict[str, Any]],
                 metric: str = "rmse_pos", alpha: float = 0.05,
                 margin: float = 0.05) -> Outcome:
    """The verdict per estimator both ran, and what was not compared (module docstring). The
    runs are :func:`read_runs`'s, of the same seeds, the baseline's not all failed."""
    seeds = sorted(baseline)
    finished = [s for s in seeds if not _failed(baseline[s])]
    paired = [s for s in finished if not _failed(candidate[s])]
    crashed = [s for s in finished if _failed(candidate[s])]
    ours = _estimators(baseline[s] for s in finished)
    ran = [s for s in seeds if not _failed(candidate[s])]
    theirs = _estimators(candidate[s] for s in ran)
    not_compared: dict[str, str] = {}
    if ran:  # a candidate all of whose runs failed has no estimator to miss
        not_compared |= {n: "in the baseline only" for n in ours if n not in theirs}
    not_compared |= {n: "in the candidate only" for n in theirs if n not in ours}
    verdicts = []
    for name in (n for n in ours if n not in not_compared):
        verdict = _verdict(name, baseline, candidate, paired, crashed, metric, alpha, margin)
        if isinstance(verdict, str):
            not_compared[name] = verdict
        else:
            verdicts.append(verdict)
    return Outcome(seeds, verdicts, not_compared,
                   failed={s: _error(candidate[s]) for s in crashed},
                   left_out=[s for s in seeds if _failed(baseline[s])])


def _verdict(name: str, baseline: dict[int, dict[str, Any]],
             candidate: dict[int, dict[str, Any]], paired: list[int], crashed: list[int],
             metric: str, alpha: float, margin: float) -> Verdict | str:
    """One estimator's verdict over the seeds both finished, ``crashed`` those only the
    baseline did; or, if the baseline has no value to measure against and nothing is lost,
    why not."""
    x = np.array([_metric(baseline[s], name, metric) for s in paired])
    y = np.array([_metric(candidate[s], name, metric) for s in paired])
    failed = tuple(s for s in crashed if math.isfinite(_metric(baseline[s], name, metric)))
    keep = np.isfinite(x) & np.isfinite(y)
    lost = int(np.sum(np.isfinite(x) & ~np.isfinite(y)))  # a regression in itself
    with np.errstate(all="ignore"):  # absurd values overflow: judged below, not warned about
        if not keep.any():  # no pair: nothing to measure a change against
            if not lost and not failed:
                return f"no {metric} in the baseline on a seed both finished"
            known = [*x[np.isfinite(x)], *(_metric(baseline[s], name, metric) for s in failed)]
            nan = math.nan
            return Verdict(name, 0, float(np.mean(known)), candidate_mean=nan, difference=nan,
                           change=nan, change_low=nan, change_high=nan, worse_on=nan,
                           p_value=nan, regressed=True, lost=lost, failed=failed,
                           measurable=False)
        x, y = x[keep], y[keep]
        if not x.any():  # the baseline 0 on every seed: no change, or one beyond measure
            change = low = high = math.inf if y.any() else 0.0
        else:
            change = float(np.mean(y) / np.mean(x) - 1.0)
            sample = np.random.default_rng(0).integers(0, len(x), size=(BOOTSTRAP, len(x)))
            resampled = np.mean(y[sample], axis=1) / np.maximum(np.mean(x[sample], axis=1),
                                                                1e-300) - 1.0
            low, high = (float(q) for q in np.quantile(resampled, [alpha / 2, 1 - alpha / 2]))
        differences = y - x
        tied = bool(np.all(differences == 0))  # Wilcoxon has nothing to rank
        if tied:
            p = 1.0
        else:
            from scipy.stats import wilcoxon  # here: only a comparison needs scipy.stats

            p = float(wilcoxon(y, x, alternative="greater").pvalue)
        means = (float(np.mean(x)), float(np.mean(y)), float(np.mean(differences)))
        worse_on = float(np.mean(differences > 0))
    measurable = all(math.isfinite(v) for v in (*means, change, low, high, p))
    significant = measurable and low > margin and p < alpha
    return Verdict(name, len(x), *means, change, low, high, worse_on, p,
                   not measurable or significant or lost > 0 or bool(failed), lost, failed,
                   measurable)


def _estimators(runs: Iterable[dict[str, Any]]) -> list[str]:
    """The estimators of the runs' results, in the order they first appear."""
    return list(dict.fromkeys(name for run in runs for name in run["estimators"]))


def _metric(run: dict[str, Any], estimator: str, metric: str) -> float:
    """An estimator's value of the metric in a run's results: a finite number, zero or more;
    NaN for none (missing, null, not finite, negative, or an integer too large)."""
    row = run["estimators"].get(estimator)
    value = row.get(metric) if isinstance(row, dict) else None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    number = _number(value)
    return number if number is not None and math.isfinite(number) and number >= 0 else math.nan


def _error(run: dict[str, Any]) -> str:
    """A failed run's error, for one line."""
    error = run.get("error")
    return printable(error, 200) if isinstance(error, str) else quoted(error)


def _nothing_to_compare(outcome: Outcome, names: tuple[Path, Path]) -> str:
    a, b = names
    ours = [n for n, why in outcome.not_compared.items() if why == "in the baseline only"]
    theirs = [n for n, why in outcome.not_compared.items() if why == "in the candidate only"]
    if len(ours) + len(theirs) == len(outcome.not_compared):
        return (f"{b}: shares no estimator with {a} (the candidate ran "
                f"{_names(theirs) or 'none'}, the baseline {_names(ours) or 'none'}): nothing "
                "to compare")
    why = "; ".join(f"{_name(n)}: {reason}" for n, reason in
                    list(outcome.not_compared.items())[:3])
    more = len(outcome.not_compared) - 3
    return (f"{b}: nothing to compare with {a} ({why}"
            + (f"; and {more} more" if more > 0 else "") + ")")


def _name(estimator: str) -> str:
    return printable(estimator, NAME_LIMIT)


def _names(estimators: list[str]) -> str:
    shown = ", ".join(_name(n) for n in estimators[:4])
    return shown + (f" and {len(estimators) - 4} more" if len(estimators) > 4 else "")


def _listed(seeds: list[int]) -> str:
    """Seeds in words: ``0``, ``0 and 3``, ``0, 1, 2, 3, 4 and 5 more``."""
    if len(seeds) > 5:
        return ", ".join(map(str, seeds[:5])) + f" and {len(seeds) - 5} more"
    if len(seeds) > 1:
        return ", ".join(map(str, seeds[:-1])) + f" and {seeds[-1]}"
    return ", ".join(map(str, seeds))


def _seeds(seeds: list[int] | tuple[int, ...]) -> str:
    return f"seed{'s' if len(seeds) > 1 else ''} {_listed(list(seeds))}"


def markdown(outcome: Outcome, metric: str, alpha: float, margin: float,
             names: tuple[Path, Path]) -> str:
    """The comparison as Markdown, for a CI to post as a comment."""
    verdicts = outcome.verdicts
    regressed = ", ".join(_cell(v.estimator) for v in verdicts if v.regressed)
    if outcome.failed:
        regressed += f"{'; ' if regressed else ''}its run failed on {_seeds(list(outcome.failed))}"
    head = (f"**testbed compare**: `{names[1]}` against `{names[0]}`, {metric}, "
            f"{verdicts[0].runs if verdicts else 0} paired seeds, margin {margin:.0%}, "
            f"alpha {alpha:g}: "
            + (f"**regressed** ({regressed})" if outcome.regressed else "no regression"))
    rows = ["| estimator | baseline | candidate | paired difference | change | interval | "
            "worse on | Wilcoxon p | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for v in verdicts:
        interval = (f"[{v.change_low:+.1%}, {v.change_high:+.1%}]"
                    if math.isfinite(v.change_low) and math.isfinite(v.change_high) else "-")
        rows.append(f"| {_cell(v.estimator)} | {_shown(v.baseline_mean, '.4g')} | "
                    f"{_shown(v.candidate_mean, '.4g')} | {_shown(v.difference, '+.3g')} | "
                    f"{_shown(v.change, '+.1%')} | {interval} | "
                    f"{_shown(v.worse_on, '.0%')} | {_shown(v.p_value, '.3g')} | "
                    f"{'regressed' if v.regressed else 'ok'}{_why(v, metric)} |")
    notes = [f"- {_cell(line)}" for line in _notes(outcome, metric)]
    return "\n".join([head, "", *rows, *(["", *notes] if notes else [])]) + "\n"


def _cell(text: str) -> str:
    """Text for a Markdown table's cell: one line, its pipes escaped."""
    return printable(text, 400).replace("|", "\\|")


def _shown(value: float, spec: str) -> str:
    return format(value, spec) if math.isfinite(value) else "-"


def verdict_line(v: Verdict, metric: str) -> str:
    """One line: what changed by how much, and whether that is a regression."""
    name = _name(v.estimator)
    if v.runs == 0:
        said = f"{name}: {metric} {v.baseline_mean:.4g} -> none (no seed to pair)"
    elif not v.measurable:
        said = (f"{name}: {metric} {v.baseline_mean:.4g} -> {v.candidate_mean:.4g} on {v.runs} "
                "seeds (a change too large to measure)")
    else:
        said = (f"{name}: {metric} {v.baseline_mean:.4g} -> {v.candidate_mean:.4g} "
                f"({v.difference:+.3g} a seed, {v.change:+.1%}, interval [{v.change_low:+.1%}, "
                f"{v.change_high:+.1%}], higher on {v.worse_on:.0%} of {v.runs} seeds, Wilcoxon "
                f"p = {v.p_value:.3g})")
    return said + _why(v, metric) + (": REGRESSED" if v.regressed else "")


def _why(v: Verdict, metric: str) -> str:
    lost = f", no {metric} on {v.lost} of the candidate's seeds" if v.lost else ""
    return lost + (f", its run failed on {_seeds(v.failed)}" if v.failed else "")


def _notes(outcome: Outcome, metric: str) -> list[str]:
    """What was not compared, a line each: the estimators, the failed runs, the seeds left
    out."""
    lines = [f"{_name(n)}: not compared ({why})" for n, why in outcome.not_compared.items()]
    if outcome.failed:
        first = min(outcome.failed)
        lines.append(f"the candidate's run failed on {_seeds(list(outcome.failed))} (seed "
                     f"{first}: {outcome.failed[first]})")
    if outcome.left_out:
        lines.append(f"{_seeds(outcome.left_out)}: left out (the baseline's run failed)")
    return lines


def outcome_lines(outcome: Outcome, metric: str) -> list[str]:
    """The comparison for a terminal: a line per verdict, then a line per thing not
    compared."""
    return [verdict_line(v, metric) for v in outcome.verdicts] + _notes(outcome, metric)


def regression_line(outcome: Outcome, metric: str, alpha: float, margin: float) -> str:
    """Why the candidate regressed, in one line (for a regressed outcome)."""
    regressed = [_name(v.estimator) for v in outcome.verdicts if v.regressed]
    said = (f"the candidate regressed: {', '.join(regressed)} ({metric} worse by more than "
            f"{margin:.0%}, p < {alpha:g}, or missing on a seed)" if regressed
            else "the candidate regressed")
    if outcome.failed:
        said += f"{';' if regressed else ':'} its run failed on {_seeds(list(outcome.failed))}"
    return said


def document(outcome: Outcome, metric: str, alpha: float, margin: float,
             names: tuple[Path, Path]) -> dict[str, Any]:
    """The comparison as the JSON document ``compare.json`` holds."""
    return {"baseline": str(names[0]), "candidate": str(names[1]), "metric": metric,
            "alpha": alpha, "margin": margin, "seeds": outcome.seeds,
            "regressed": outcome.regressed,
            "estimators": {v.estimator: asdict(v) for v in outcome.verdicts},
            "not_compared": outcome.not_compared,
            "failed": {str(seed): error for seed, error in outcome.failed.items()},
            "left_out": outcome.left_out}
