"""The front door: ``import testbed`` is cheap, and its handful of names run a scenario, a
sweep, and read scenarios and worlds by shipped name or path."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import testbed
from testbed.config import resources

from .conftest import shipped_run
from .golden import without_timing


def test_importing_testbed_imports_none_of_its_modules_nor_numpy():
    code = ("import sys, testbed; print(sorted(m for m in sys.modules "
            "if m.startswith('testbed.') or m in ('numpy', 'pybullet', 'rerun', 'ompl')))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "[]"


def test_every_exported_name_resolves_and_nothing_else_does():
    assert set(testbed.__all__) == {"__version__", *testbed._EXPORTS}
    for name in testbed.__all__:
        assert getattr(testbed, name) is not None
        assert name in dir(testbed)
    with pytest.raises(AttributeError, match="no attribute 'rnu'"):
        _ = testbed.rnu


def test_the_readme_s_three_lines_run_the_default_scenario():
    result = testbed.run("paper", seed=1)
    assert isinstance(result, testbed.RunResult)
    assert isinstance(result.summary, testbed.RunSummary)
    rmse = result.summary.estimators["faukf"].rmse_pos
    assert 0 < rmse < 0.02  # [m]
    # the same run as the command line's library call makes
    assert without_timing(result.summary.to_json()) == without_timing(
        shipped_run("paper", 1).summary.to_json())


def test_a_scenario_is_a_shipped_name_a_path_a_string_path_or_loaded(tmp_path, monkeypatch):
    by_name = testbed.load_scenario("paper")
    path = resources.data_dir("scenario") / "paper.toml"
    assert by_name.path == path
    assert testbed.load_scenario(path).path == path
    monkeypatch.chdir(path.parent)
    assert testbed.load_scenario("paper.toml").path.resolve() == path.resolve()
    assert testbed.load_scenario(str(path)).name == "paper"
    with pytest.raises(testbed.TestbedError, match="no shipped scenario named 'papr'"):
        testbed.load_scenario("papr")
    with pytest.raises(testbed.ConfigError, match="no such scenario file"):
        testbed.load_scenario("nothere.toml")
    world = testbed.load_world("office")
    assert isinstance(world, testbed.World) and world.name == "office"
    assert testbed.load_world(Path(world.path)).name == "office"


def test_a_sweep_from_the_front_door_writes_its_folder(tmp_path):
    summary = testbed.sweep("paper_route3", runs=1, out=tmp_path / "runs", jobs=1)
    assert isinstance(summary, testbed.SweepSummary)
    assert summary.runs == 1 and summary.failed == []
    written = json.loads((tmp_path / "runs" / "summary.json").read_text(encoding="utf-8"))
    assert written["runs"] == 1
    loaded = testbed.load_scenario("paper_route3")
    assert testbed.sweep(loaded, runs=1, out=tmp_path / "runs", resume=True).runs == 1
