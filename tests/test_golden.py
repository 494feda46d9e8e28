"""Every shipped scenario at seeds 0 and 1 gives exactly the numbers in ``tests/data/golden``
(timing aside). Regenerate them on purpose only: ``python -m tests.golden``."""

from __future__ import annotations

import json

import pytest

from .golden import cases, fresh_results, golden_path


def test_every_shipped_scenario_has_its_golden_files():
    assert len(cases()) >= 18
    missing = [golden_path(n, s).name for n, s in cases() if not golden_path(n, s).is_file()]
    assert not missing, f"run `python -m tests.golden` to write {missing}"


@pytest.mark.parametrize("name, seed", cases())
def test_results_are_identical_to_the_golden_files(name, seed):
    expected = json.loads(golden_path(name, seed).read_text(encoding="utf-8"))
    assert fresh_results(name, seed) == expected
