"""Golden results: the results JSON of every shipped scenario at seeds 0 and 1, timing aside.

``tests/test_golden.py`` runs each one again and compares it with the file, so a change that
moves a result by accident fails the tests. A change that moves results on purpose
regenerates the files, from the repository root, with

    python -m tests.golden

and says in its commit why the numbers moved.

The comparison holds on any machine, not only the one that wrote the files. numpy picks its
kernels by CPU feature, so another machine's sums and products can differ in the last bit;
``OPENBLAS_CORETYPE=Nehalem`` imitates one. Measured with it against these files, a run
moves by at most 8e-10 relative (office, seed 1), and most by 1e-11 to 2e-10. So:

- a number matches within :data:`RTOL` relative, or :data:`ATOL` absolute for one near zero:
  three orders of magnitude above what another machine moves it by, and well below what a
  change of behaviour does (the EKF told of a lidar 0.1% noisier moves its position RMSE by
  4.7e-5 and its NEES by 6.8e-4, and ``tests/test_golden.py`` shows that failing);
- everything else (booleans, counts, names, the lengths of lists) matches exactly.

A chaotic scenario amplifies a last-bit difference until it is no longer small: in ``faults``
the kidnap and the relocalisation after it turn it into 1e-4 to 1e-2 relative in the run's
aggregates, and up to 0.5 in what is left at its end (the final errors, the distance to the
goal, an adaptive filter's last tuning factor). Those scenarios (:data:`CHAOTIC`) are compared
on what is stable: every discrete outcome exactly, every aggregate within
:data:`CHAOTIC_RTOL`, and their end-state fields (:data:`END_STATE`) not at all. Bit-for-bit
reproducibility is a same-machine promise, and ``tests/test_golden.py`` holds it there: the
same scenario and seed twice, and through a sweep's worker process, give identical results.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from testbed.config import resources
from testbed.loop.run import run_scenario
from testbed.scenario.loading import find_scenario, load_scenario

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"
SEEDS = (0, 1)
TIMING_FIELDS = ("wall_s", "planning_s")  # wall-clock and process times differ run to run
ESTIMATOR_TIMING_FIELDS = ("cpu_s",)

RTOL = 1e-6  # relative tolerance on a number
ATOL = 1e-9  # absolute, for numbers near zero [m, rad, or none]
CHAOTIC = ("faults",)  # scenarios compared on what is stable (the module docstring)
CHAOTIC_RTOL = 0.05  # their aggregates: the worst measured moved by 7.8e-3 (faukf alpha.mean)
END_STATE = re.compile(r"(^|\.)(final_error_m|goal_distance_m|final)$")  # a chaotic run's end


def without_timing(results: dict[str, Any]) -> dict[str, Any]:
    """A results document with its timing fields removed (a deep copy)."""
    clean = json.loads(json.dumps(results))
    for key in TIMING_FIELDS:
        clean.pop(key, None)
    for row in clean.get("estimators", {}).values():
        for key in ESTIMATOR_TIMING_FIELDS:
            row.pop(key, None)
    return clean


def golden_path(name: str, seed: int) -> Path:
    return GOLDEN / f"{name}-seed{seed}.json"


def cases() -> list[tuple[str, int]]:
    return [(name, seed) for name in resources.shipped_names("scenario") for seed in SEEDS]


def tiered(pairs: list[tuple[str, int]]) -> list[Any]:
    """``(name, seed)`` pairs as pytest parameters, seed 1 of each in the slow tier: the fast
    tier (``pytest -m "not slow"``) holds every shipped scenario at seed 0."""
    import pytest

    return [pytest.param(name, seed, marks=[pytest.mark.slow] if seed else [])
            for name, seed in pairs]


def fresh_results(name: str, seed: int) -> dict[str, Any]:
    """The results document of one shipped scenario and seed, as ``testbed run`` writes it,
    timing aside."""
    result = run_scenario(load_scenario(find_scenario(name)), seed=seed)
    return without_timing(result.summary.to_json())


def differences(actual: Any, expected: Any, chaotic: bool = False, where: str = "") -> list[str]:
    """Where ``actual`` differs from ``expected`` beyond the tolerances (the module
    docstring), one line each; empty if it does not. ``chaotic``: compare on what is stable."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            return [f"{where or '.'}: {actual!r:.60} is not a table"]
        found = [f"{where}.{key}: missing" for key in expected if key not in actual]
        found += [f"{where}.{key}: not in the golden file" for key in actual
                  if key not in expected]
        for key in expected.keys() & actual.keys():
            found += differences(actual[key], expected[key], chaotic, f"{where}.{key}")
        return found
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            return [f"{where}: {actual!r:.60} against {expected!r:.60}"]
        return [line for i, (a, e) in enumerate(zip(actual, expected, strict=True))
                for line in differences(a, e, chaotic, f"{where}[{i}]")]
    if isinstance(expected, float) and _number(actual):
        if chaotic and END_STATE.search(where):
            return []
        rtol = CHAOTIC_RTOL if chaotic else RTOL
        if math.isclose(actual, expected, rel_tol=rtol, abs_tol=ATOL):
            return []
        relative = abs(actual - expected) / max(abs(expected), ATOL)
        return [f"{where}: {actual!r} against {expected!r} ({relative:.1e} relative, "
                f"beyond {rtol:g})"]
    if type(actual) is not type(expected) or actual != expected:
        return [f"{where}: {actual!r:.60} against {expected!r:.60}"]
    return []


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def main() -> int:
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for stale in GOLDEN.glob("*.json"):
        stale.unlink()
    for name, seed in cases():
        path = golden_path(name, seed)
        path.write_text(json.dumps(fresh_results(name, seed), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
