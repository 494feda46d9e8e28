"""Every shipped scenario at seeds 0 and 1 gives the numbers in ``tests/data/golden`` (timing
aside), within tolerances that a last-bit difference of another machine cannot break and a
change of behaviour does (``tests/golden.py`` says which and why); and on one machine the same
scenario and seed give identical results, in this process and in a sweep's worker.
Regenerate the files on purpose only: ``python -m tests.golden``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from testbed.estimators.ekf import EKF
from testbed.experiments.sweep import sweep
from testbed.loop.run import run_scenario
from testbed.scenario.loading import find_scenario, load_scenario

from .conftest import shipped_run
from .golden import CHAOTIC, RTOL, cases, differences, golden_path, tiered, without_timing


def _golden(name: str, seed: int) -> dict:
    return json.loads(golden_path(name, seed).read_text(encoding="utf-8"))


def _results(result) -> dict:
    return without_timing(result.summary.to_json())


def test_every_shipped_scenario_has_its_golden_files():
    assert len(cases()) >= 20
    missing = [golden_path(n, s).name for n, s in cases() if not golden_path(n, s).is_file()]
    assert not missing, f"run `python -m tests.golden` to write {missing}"


@pytest.mark.parametrize("name, seed", tiered(cases()))
def test_results_match_the_golden_files(name, seed):
    found = differences(_results(shipped_run(name, seed)), _golden(name, seed),
                        chaotic=name in CHAOTIC)
    assert not found, "\n".join(found[:20])


def _nudged(document, factor: float):
    """Every number of a results document that is not an integer, times ``factor``."""
    if isinstance(document, dict):
        return {key: _nudged(value, factor) for key, value in document.items()}
    if isinstance(document, list):
        return [_nudged(value, factor) for value in document]
    if isinstance(document, float):
        return document * factor
    return document


def test_the_comparison_lets_another_machine_s_last_bits_pass():
    # 1e-9 relative on every number: ten times what OPENBLAS_CORETYPE=Nehalem moved any by
    for name, seed in cases():
        golden = _golden(name, seed)
        assert differences(_nudged(golden, 1 + 1e-9), golden) == []
    faults = _golden("faults", 0)
    assert differences(_nudged(faults, 1.01), faults, chaotic=True) == []
    assert differences(_nudged(faults, 1.01), faults) != []


def test_the_comparison_catches_a_changed_count_flag_or_name():
    golden = _golden("paper", 0)
    for path, value in (("collisions", 1), ("goal_reached", False), ("scenario", "other")):
        changed = {**golden, path: value}
        assert [line.split(":")[0] for line in differences(changed, golden)] == [f".{path}"]
        assert differences(changed, golden, chaotic=True) != []
    shorter = {**golden, "estimators": dict(list(golden["estimators"].items())[:-1])}
    assert differences(shorter, golden)


def test_a_one_line_change_to_a_filter_fails_the_comparison(monkeypatch):
    # the EKF told a lidar 0.1% noisier than it is: one factor in its update
    update = EKF.update

    def noisier(self, measurement):
        update(self, type(measurement)(measurement.model, measurement.z, measurement.args,
                                       measurement.R * 1.001, measurement.ids, measurement.t))

    monkeypatch.setattr(EKF, "update", noisier)
    changed = _results(run_scenario(load_scenario(find_scenario("paper")), seed=0))
    found = differences(changed, _golden("paper", 0))
    assert found
    # the EKF is not the one in the loop: only its own numbers move, and by far more than RTOL
    assert all(line.startswith(".estimators.ekf.") for line in found), found
    ekf = _golden("paper", 0)["estimators"]["ekf"]
    moved = [abs(changed["estimators"]["ekf"][key] / ekf[key] - 1)
             for key in ("rmse_pos", "nees_mean")]
    assert min(moved) > 10 * RTOL  # measured: 4.7e-5 and 6.8e-4


@pytest.mark.parametrize("name", [pytest.param("paper", marks=pytest.mark.slow), *CHAOTIC])
def test_the_same_scenario_and_seed_give_identical_results_on_one_machine(name):
    again = run_scenario(load_scenario(find_scenario(name)), seed=0)
    first = shipped_run(name, 0)
    assert _results(again) == _results(first)  # bit for bit: ==, not within a tolerance
    np.testing.assert_array_equal(again.estimates["faukf"], first.estimates["faukf"])


@pytest.mark.slow
def test_a_sweep_s_worker_process_gives_the_identical_run(tmp_path):
    name = CHAOTIC[0]
    sweep(find_scenario(name), runs=1, out=tmp_path, jobs=1)
    from_worker = json.loads((tmp_path / "run-seed0.json").read_text(encoding="utf-8"))
    from_worker.pop("fingerprint")
    expected = _results(shipped_run(name, 0))
    assert without_timing(from_worker) == expected
