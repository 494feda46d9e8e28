"""Golden results: the results JSON of every shipped scenario at seeds 0 and 1, timing aside.

``tests/test_golden.py`` runs each one again and requires the identical numbers, so a change
that moves a result by accident fails the tests. A change that moves results on purpose
regenerates the files, from the repository root, with

    python -m tests.golden

and says in its commit why the numbers moved.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from testbed import resources
from testbed.run import run_scenario
from testbed.scenario import find_scenario, load_scenario

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"
SEEDS = (0, 1)
TIMING_FIELDS = ("wall_s", "planning_s")  # wall-clock and process times differ run to run
ESTIMATOR_TIMING_FIELDS = ("cpu_s",)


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


def fresh_results(name: str, seed: int) -> dict[str, Any]:
    """The results document of one shipped scenario and seed, as ``testbed run`` writes it,
    timing aside."""
    result = run_scenario(load_scenario(find_scenario(name)), seed=seed)
    return without_timing(result.summary.to_json())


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
