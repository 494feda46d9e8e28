"""Headless runs a CI can judge: a scenario's ``[expect]``, ``testbed check`` with its JUnit
report, and ``testbed compare``, the statistical regression gate between two sweeps."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from testbed.cli.main import main
from testbed.scenario.loading import load_scenario

from .conftest import DATA

SHORT = DATA / "short.toml"


def _scenario(folder: Path, name: str, expect: str, extends: Path = SHORT) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(f'extends = "{extends}"\nname = "{name}"\n\n[expect]\n{expect}')
    return path


def test_expectations_are_read_with_their_scope(tmp_path):
    path = _scenario(tmp_path, "e", 'goal_reached = true\ncollisions = 0\n'
                     'estimators.faukf.rmse_pos = "< 0.01"\nestimators."*".diverged = false\n'
                     'goal_rate = ">= 0.95"\nestimators.ekf.anees_in_bounds = ">= 0.9"\n'
                     'estimators.faukf.diagnostics.r_trace.mean = "< 1"\n')
    expect = {e.field: e for e in load_scenario(path).expect}
    assert expect["goal_reached"].scope == ("run",) and expect["goal_reached"].bound is True
    assert expect["collisions"].scope == ("run", "sweep")  # a run's count, a sweep's total
    assert expect["estimators.faukf.rmse_pos"].op == "<"
    assert expect["estimators.*.diverged"].bound is False
    assert expect["goal_rate"].scope == ("sweep",)
    assert expect["estimators.ekf.anees_in_bounds"].scope == ("sweep",)
    assert expect["estimators.faukf.diagnostics.r_trace.mean"].scope == ("run",)
    # a scenario's expectations are its own: one that extends it starts with none
    child = tmp_path / "child.toml"
    child.write_text(f'extends = "{path}"\nname = "child"\n')
    assert load_scenario(child).expect == ()


@pytest.mark.parametrize("line, field, problem", [
    ('goal_reachd = true', "expect.goal_reachd", "is not a field of a run's results nor of a"),
    ('estimators.kalman.rmse_pos = "< 1"', "expect.estimators.kalman.rmse_pos",
     "no estimator 'kalman' runs in this scenario"),
    ('collisions = "about 0"', "expect.collisions", "must be a value or a comparison"),
    ('collisions = true', "expect.collisions", "holds a number: compare it"),
    ('goal_reached = "< 1"', "expect.goal_reached", "is true or false"),
    ('estimators.faukf = 1', "expect.estimators.faukf", "is not a field"),
    ('scenario = "paper"', "expect.scenario", "not one that holds a number or a truth value"),
    ('collisions = "< inf"', "expect.collisions", "must be a value or a comparison"),
])
def test_a_bad_expectation_is_one_line(tmp_path, capsys, line, field, problem):
    path = _scenario(tmp_path, "bad", line + "\n")
    assert main(["run", str(path), "--quiet", "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"testbed: error: {path}: {field}: "), err
    assert problem in err[0], err[0]
    assert not (tmp_path / "r.json").exists()


def test_a_run_exits_1_naming_each_expectation_it_failed(tmp_path, capsys):
    path = _scenario(tmp_path, "strict", 'goal_reached = true\n'
                     'estimators.faukf.rmse_pos = "< 0.000001"\n'
                     'estimators."*".final_error_m = "< 0.000001"\n')
    assert main(["run", str(path), "--quiet", "--json", str(tmp_path / "r.json")]) == 1
    failed = [line for line in capsys.readouterr().err.splitlines()
              if line.startswith("testbed: expectation failed: ")]
    results = json.loads((tmp_path / "r.json").read_text())  # written all the same
    value = results["estimators"]["faukf"]["rmse_pos"]
    assert failed[0] == (f"testbed: expectation failed: expected estimators.faukf.rmse_pos < "
                         f"1e-06, got {value:.6g}")
    assert len(failed) == 1 + 6  # and each estimator's final error
    kind = _scenario(tmp_path, "kind", "goal_reached = true\ncollisions = 0\n")
    assert main(["run", str(kind), "--quiet", "--json", str(tmp_path / "k.json")]) == 0


def test_a_sweep_judges_each_run_and_its_summary(tmp_path, capsys):
    path = _scenario(tmp_path, "s", 'goal_reached = true\ngoal_rate = ">= 0.95"\n'
                     'estimators.ekf.rmse_pos_mean = "< 0.000001"\n')
    out = tmp_path / "runs"
    assert main(["sweep", str(path), "--runs", "2", "--jobs", "2", "--out", str(out)]) == 1
    failed = [line for line in capsys.readouterr().err.splitlines()
              if line.startswith("testbed: expectation failed: ")]
    assert len(failed) == 1 and failed[0].startswith(
        "testbed: expectation failed: sweep: expected estimators.ekf.rmse_pos_mean < 1e-06")


def test_check_runs_a_folder_and_writes_a_junit_report(tmp_path, capsys):
    folder = tmp_path / "suite"
    folder.mkdir()
    _scenario(folder, "fine", "goal_reached = true\ncollisions = 0\n")
    _scenario(folder, "harsh", 'estimators.ekf.rmse_pos = "< 0.000001"\n')
    report = tmp_path / "out" / "check.xml"
    assert main(["check", str(folder), "--seeds", "2", "--jobs", "2", "--junit",
                 str(report)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["scenario", "passed", "first", "failure"]
    assert lines[2].split() == ["fine", "2/2"]
    assert lines[3].split()[:5] == ["harsh", "0/2", "seed", "0:", "expected"]
    assert "2 of 4 cases passed" in lines
    suite = ET.parse(report).getroot()
    assert suite.get("tests") == "4" and suite.get("failures") == "2"
    cases = suite.findall("./testsuite/testcase")
    assert [(c.get("classname"), c.get("name")) for c in cases] == [
        ("fine", "seed 0"), ("fine", "seed 1"), ("harsh", "seed 0"), ("harsh", "seed 1")]
    failure = cases[2].find("failure")
    assert failure is not None and failure.get("message").startswith(
        "expected estimators.ekf.rmse_pos < 1e-06, got ")
    assert main(["check", str(folder / "fine.toml"), "--seeds", "1"]) == 0


@pytest.mark.parametrize("argv, problem", [
    (["--seeds", "0"], "--seeds: must be from 1 to 1000, not 0"),
    (["--jobs", "0"], "--jobs: must be at least 1, not 0"),
])
def test_check_s_bad_arguments_are_one_line(tmp_path, capsys, argv, problem):
    assert main(["check", str(SHORT), *argv]) == 2
    assert capsys.readouterr().err.strip() == f"testbed: error: {problem}"


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """A baseline sweep of paper at 8 seeds, and a candidate whose filters are told an R a
    hundred times too small (its range and bearing sigmas ten times too small)."""
    folder = tmp_path_factory.mktemp("compare")
    worse = folder / "worse.toml"
    worse.write_text('extends = "paper"\nname = "overconfident"\n[estimators]\n'
                     "range_sigma_m = 0.005\nbearing_sigma_deg = 0.022\n")
    for name, source in (("base", "paper"), ("cand", str(worse))):
        assert main(["sweep", source, "--runs", "8", "--jobs", "2",
                     "--out", str(folder / name)]) == 0
    return folder


@pytest.mark.slow
def test_the_gate_catches_a_filter_told_too_small_an_r(sweeps, capsys):
    code = main(["compare", str(sweeps / "base"), str(sweeps / "cand")])
    said = capsys.readouterr()
    assert code == 1
    assert said.err.strip().startswith("testbed: the candidate regressed: ekf, ukf")
    ekf = next(line for line in said.out.splitlines() if line.startswith("ekf: "))
    assert ekf.endswith(": REGRESSED")
    higher = re.search(r"higher on (\d+)% of 8 seeds", ekf)
    assert higher is not None and int(higher.group(1)) >= 75, ekf
    verdicts = json.loads((sweeps / "cand" / "compare.json").read_text())
    assert verdicts["regressed"] and verdicts["estimators"]["ekf"]["change_low"] > 0.05
    assert "**regressed** (ekf, ukf" in (sweeps / "cand" / "compare.md").read_text()


@pytest.mark.slow
def test_the_gate_passes_an_identical_candidate(sweeps, tmp_path, capsys):
    out = tmp_path / "same.md"
    assert main(["compare", str(sweeps / "base"), str(sweeps / "base"), "--markdown", str(out),
                 "--json", str(tmp_path / "same.json")]) == 0
    assert "no regression" in out.read_text()
    # a margin the change stays inside passes too
    assert main(["compare", str(sweeps / "base"), str(sweeps / "cand"), "--margin", "5",
                 "--markdown", str(out), "--json", str(tmp_path / "wide.json")]) == 0


@pytest.mark.slow
def test_the_gate_refuses_sweeps_of_other_seeds_or_worlds(sweeps, tmp_path, capsys):
    fewer = tmp_path / "fewer"
    fewer.mkdir()
    for seed in range(4):
        name = f"run-seed{seed}.json"
        (fewer / name).write_bytes((sweeps / "base" / name).read_bytes())
    assert main(["compare", str(sweeps / "base"), str(fewer)]) == 2
    assert "not the seeds of" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    for seed in range(8):
        data = json.loads((sweeps / "base" / f"run-seed{seed}.json").read_text())
        data["world"] = "office"
        (other / f"run-seed{seed}.json").write_text(json.dumps(data))
    assert main(["compare", str(sweeps / "base"), str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed 0 ran world 'office'" in err[0]
    assert main(["compare", str(sweeps / "base"), str(sweeps / "cand"), "--metric",
                 "goal_reached"]) == 2
    assert "--metric: must be one of rmse_pos" in capsys.readouterr().err


def _copy_sweep(source: Path, folder: Path, edit) -> Path:
    """The run files of ``source`` in ``folder``, each run's results passed through ``edit``."""
    folder.mkdir()
    for path in sorted(source.glob("run-seed*.json")):
        data = json.loads(path.read_text())
        edit(data)
        (folder / path.name).write_text(json.dumps(data))
    return folder


@pytest.mark.slow
def test_a_candidate_that_loses_the_metric_regresses(sweeps, tmp_path, capsys):
    def lose(data):
        data["estimators"]["faukf"]["rmse_pos"] = None  # what a non-finite value is written as

    lost = _copy_sweep(sweeps / "base", tmp_path / "lost", lose)
    assert main(["compare", str(sweeps / "base"), str(lost)]) == 1
    said = capsys.readouterr()
    assert said.err.strip().startswith("testbed: the candidate regressed: faukf (")
    faukf = next(line for line in said.out.splitlines() if line.startswith("faukf: "))
    assert "no rmse_pos on 8 of the candidate's seeds: REGRESSED" in faukf
    verdicts = json.loads((lost / "compare.json").read_text())  # valid JSON: no NaN in it
    assert verdicts["estimators"]["faukf"]["candidate_mean"] is None


@pytest.mark.parametrize("edit, problem", [
    (lambda d: d["estimators"].update(ukf="x"), "results.estimators.ukf: must be a table"),
    (lambda d: d.update(optimal_path_m="abc"), "results.optimal_path_m: must be a number"),
    (lambda d: d.pop("estimators"), "results: has no field 'estimators'"),
])
@pytest.mark.slow
def test_a_run_file_that_is_not_a_run_s_results_is_one_line(sweeps, tmp_path, capsys, edit,
                                                            problem):
    def spoil_seed_3(data):
        if data["seed"] == 3:
            edit(data)

    spoilt = _copy_sweep(sweeps / "base", tmp_path / "spoilt", spoil_seed_3)
    assert main(["compare", str(sweeps / "base"), str(spoilt)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"testbed: error: {spoilt / 'run-seed3.json'}: is not a run's results "
                   f"({problem}" + err[0].split(problem, 1)[1]], err
    assert not (spoilt / "compare.json").exists()


@pytest.mark.slow
def test_the_gate_s_outputs_may_not_replace_a_run_s_results(sweeps, capsys):
    target = sweeps / "base" / "run-seed0.json"
    before = target.read_bytes()
    assert main(["compare", str(sweeps / "base"), str(sweeps / "base"), "--json",
                 str(target)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"testbed: error: --json {target}: is a run's results in {sweeps / 'base'}; each "
        "output needs a file of its own")
    assert target.read_bytes() == before
