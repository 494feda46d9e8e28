"""What a scenario's results must show (``[expect]``), and the check of a run's or a sweep's
results against it.

Each key is a dotted path into the results JSON of a run
(:class:`~testbed.evaluation.summary.RunSummary`) or the summary of a sweep
(:class:`~testbed.evaluation.summary.SweepSummary`); ``*`` in place of an
estimator's name means every estimator. A value is what the field must equal (``true``, ``0``)
or a string comparing it with a number (``"< 0.01"``, ``">= 0.95"``)::

    [expect]
    goal_reached = true
    collisions = 0
    time_to_goal_s = "< 20"
    estimators.faukf.rmse_pos = "< 0.01"
    estimators."*".diverged = false
    goal_rate = ">= 0.95"                         # a sweep's
    estimators.ekf.anees_in_bounds = ">= 0.9"     # a sweep's

A field a run's results have is checked on every run (``testbed run``, and each run of a
sweep); a field of a sweep's summary on the sweep (``testbed sweep``). A field neither has,
an estimator that does not run, or a comparison that is not one, is an error when the
scenario is loaded.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, get_args, get_type_hints

from testbed.config.fields import Fields
from testbed.config.types import COMPARISONS, Expectation
from testbed.evaluation.summary import RunSummary, SweepSummary

EVERY = "*"
DOCUMENTS = (("run", RunSummary), ("sweep", SweepSummary))
_COMPARISON = re.compile(r"^\s*(==|!=|<=|>=|<|>)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
                         r"\s*$")


def read_expectations(f: Fields, estimators: list[str]) -> tuple[Expectation, ...]:
    """The ``[expect]`` table (``f``), checked against the results' fields and the
    scenario's ``estimators``."""
    found = []
    for path, value in _flatten(f.data):
        leaves = {kind: _leaf(cls, path.split("."), estimators) for kind, cls in DOCUMENTS}
        found_in = {kind: leaf for kind, leaf in leaves.items() if leaf is not None}
        scope = tuple(found_in)
        if not scope:
            raise f.error(path, _unknown(path, estimators))
        op, bound = _comparison(f, path, value, found_in[scope[0]])
        found.append(Expectation(path, op, bound, scope))
    return tuple(found)


def _flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    items = []
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            items += _flatten(value, path + ".")
        else:
            items.append((path, value))
    return items


def _leaf(cls: type, parts: list[str], estimators: list[str]) -> type | None:
    """The type of the field at ``parts`` in a ``cls`` document (None: it has none)."""
    hints = get_type_hints(cls)
    nested: dict[str, tuple[type, Any]] = getattr(cls, "nested", {})
    names = {f.name for f in dataclasses.fields(cls)}
    head, rest = parts[0], parts[1:]
    if head not in names:
        return None
    if head in nested:
        inner, table = nested[head]
        if table is True and rest:  # a table by name: an estimator's (or a diagnostic's)
            if head == "estimators" and rest[0] != EVERY and rest[0] not in estimators:
                return None
            return _leaf(inner, rest[1:], estimators) if len(rest) > 1 else None
        if table is False and rest:
            return _leaf(inner, rest, estimators)
        return None
    if head == "diagnostics" and len(rest) == 1:
        return float  # a sweep's mean of an estimator's diagnostic, by the diagnostic's name
    if rest:
        return None
    kinds = [k for k in (get_args(hints[head]) or (hints[head],)) if k is not type(None)]
    if kinds == [bool]:
        return bool
    return float if kinds and all(k in (int, float) for k in kinds) else None


def _unknown(path: str, estimators: list[str]) -> str:
    parts = path.split(".")
    if parts[0] == "estimators" and len(parts) > 1 and parts[1] not in (*estimators, EVERY):
        return (f"no estimator {parts[1]!r} runs in this scenario (it runs "
                f"{', '.join(estimators)}; '*' means each)")
    return ("is not a field of a run's results nor of a sweep's summary (docs/reference/"
            "results.md), or not one that holds a number or a truth value")


def _comparison(f: Fields, path: str, value: Any, leaf: type) -> tuple[str, bool | float]:
    if isinstance(value, bool):
        if leaf is not bool:
            raise f.error(path, f"holds a number: compare it, as in \"< 0.01\", not {value}")
        return "==", value
    if isinstance(value, int | float):
        if leaf is bool or not math.isfinite(float(value)):
            raise f.error(path, f"must be {'true or false' if leaf is bool else 'finite'}, "
                          f"not {value}")
        return "==", float(value)
    if isinstance(value, str):
        match = _COMPARISON.match(value)
        if match is None:
            raise f.error(path, f"must be a value or a comparison with a number (one of "
                          f"{' '.join(COMPARISONS)}, as in \"< 0.01\"), not {value[:40]!r}")
        if leaf is bool:
            raise f.error(path, "is true or false: give it as true or false, not a comparison")
        bound = float(match.group(2))
        if not math.isfinite(bound):
            raise f.error(path, f"must compare with a finite number, not {match.group(2)}")
        return match.group(1), bound
    raise f.error(path, f"must be a value or a comparison string, not a {type(value).__name__}")


@dataclass(frozen=True)
class Failure:
    """An expectation a result did not meet."""

    field: str  # the concrete path: "estimators.ukf.diverged"
    value: Any  # what the result holds (None: nothing)
    expectation: Expectation

    def line(self) -> str:
        e = self.expectation
        bound = str(e.bound).lower() if isinstance(e.bound, bool) else f"{e.bound:g}"
        shown = ("null" if self.value is None else str(self.value).lower()
                 if isinstance(self.value, bool) else f"{self.value:.6g}")
        return f"expected {self.field} {e.op} {bound}, got {shown}"


def check(expectations: tuple[Expectation, ...], document: dict[str, Any],
          scope: str) -> list[Failure]:
    """The expectations of ``scope`` (``"run"`` or ``"sweep"``) that ``document`` (the
    results JSON, or a sweep's summary) does not meet, one per concrete field."""
    failures = []
    for expectation in expectations:
        if scope not in expectation.scope:
            continue
        for path, value in _values(document, expectation.field.split(".")):
            if not _holds(value, expectation.op, expectation.bound):
                failures.append(Failure(path, value, expectation))
    return failures


def _values(document: Any, parts: list[str], prefix: str = "") -> list[tuple[str, Any]]:
    if not parts:
        return [(prefix.rstrip("."), document)]
    head, rest = parts[0], parts[1:]
    if not isinstance(document, dict):
        return [(prefix + ".".join(parts), None)]
    if head == EVERY:
        return [item for key in document for item in _values(document[key], rest,
                                                              f"{prefix}{key}.")]
    return _values(document.get(head), rest, f"{prefix}{head}.")


def _holds(value: Any, op: str, bound: bool | float) -> bool:
    if isinstance(bound, bool):
        return isinstance(value, bool) and (value == bound) == (op == "==")
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return False
    v = float(value)
    return {"==": v == bound, "!=": v != bound, "<": v < bound, "<=": v <= bound,
            ">": v > bound, ">=": v >= bound}[op]
