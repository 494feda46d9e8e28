"""``testbed compare`` on hostile sweeps: a candidate's crashed seeds, estimators one sweep ran,
nothing in common, values beyond floating point, and run files that are not JSON at all. The
gate never passes on what it did not measure: it regresses (exit 1) or refuses in one line
(exit 2), and never prints a NaN or lets numpy warn. Fast: the sweeps are written by hand from
a golden run's results, with the values each case needs."""

from __future__ import annotations

import copy
import json
import os
import re
import tempfile
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed.cli.main import main
from testbed.core.errors import TestbedError
from testbed.evaluation.compare import (
    LOWER_IS_BETTER,
    compare,
    document,
    markdown,
    outcome_lines,
    regression_line,
)
from testbed.outputs.export import finite_or_null

from .golden import ESTIMATOR_TIMING_FIELDS, TIMING_FIELDS, golden_path
from .test_fuzz import HOSTILE_NUMBERS, VALUES

NAN = re.compile(r"\bnan\b", re.IGNORECASE)
SEEDS = range(6)
# rmse_pos per seed, a little spread so that a real change is significant and none is not
BASE = [0.050, 0.052, 0.047, 0.055, 0.049, 0.051]


def _results(seed: int, rmse: dict[str, Any]) -> dict[str, Any]:
    """A run's results (a golden run's, timing put back) of ``seed``, its estimators those of
    ``rmse`` with that rmse_pos (each a copy of the golden run's EKF row)."""
    data = json.loads(golden_path("paper_route3", 0).read_text())
    for key in TIMING_FIELDS:
        data[key] = 1.0
    row = data["estimators"]["ekf"]
    for key in ESTIMATOR_TIMING_FIELDS:
        row[key] = 0.01
    data["estimators"] = {name: {**copy.deepcopy(row), "rmse_pos": value}
                          for name, value in rmse.items()}
    data["seed"] = seed
    return data


def _write(folder: Path, runs: dict[int, Any]) -> Path:
    """A sweep folder: each seed's run file holding ``runs[seed]`` (a document as JSON, or
    bytes as they are)."""
    folder.mkdir()
    for seed, run in runs.items():
        path = folder / f"run-seed{seed}.json"
        if isinstance(run, bytes):
            path.write_bytes(run)
        else:
            path.write_text(json.dumps(run))
    return folder


def _sweep(folder: Path, values: dict[str, list[Any]], crashed: tuple[int, ...] = ()) -> Path:
    """A sweep of SEEDS whose estimators have these rmse_pos per seed; ``crashed``: the seeds
    whose run file is an error record."""
    return _write(folder, {s: {"seed": s, "error": "RuntimeError: the robot caught fire"}
                           if s in crashed else _results(s, {n: v[s] for n, v in values.items()})
                           for s in SEEDS})


def _compare(tmp_path: Path, capsys: pytest.CaptureFixture[str], base: Path,
             cand: Path) -> tuple[int, str, str, str, dict[str, Any] | None]:
    """``testbed compare`` with every warning an error: its exit code, stdout, stderr, and the
    Markdown and JSON it wrote (empty, None when it wrote none)."""
    md, js = tmp_path / "out.md", tmp_path / "out.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["compare", str(base), str(cand), "--markdown", str(md), "--json", str(js)])
    said = capsys.readouterr()
    return (code, said.out, said.err, md.read_text() if md.exists() else "",
            json.loads(js.read_text()) if js.exists() else None)


WORSE = [1.5 * v for v in BASE]


@pytest.mark.parametrize("base, cand, crashed, code, said", [
    pytest.param({"ekf": BASE}, {"ekf": BASE}, (), 0, ["ekf: rmse_pos 0.05067 -> 0.05067"],
                 id="the same sweep"),
    pytest.param({"ekf": BASE}, {"ekf": WORSE}, (), 1, ["+50.0%", ": REGRESSED"],
                 id="a candidate half as bad again on every seed"),
    pytest.param({"ekf": BASE}, {"ekf": BASE}, (0,), 1,
                 ["its run failed on seed 0: REGRESSED",
                  "the candidate's run failed on seed 0 (seed 0: RuntimeError: the robot caught"],
                 id="a candidate whose seed 0 crashed"),
    pytest.param({"ekf": BASE}, {"ekf": BASE}, tuple(SEEDS), 1,
                 ["ekf: rmse_pos 0.05067 -> none (no seed to pair), its run failed on seeds 0, "
                  "1, 2, 3, 4 and 1 more: REGRESSED"],
                 id="a candidate whose every seed crashed"),
    pytest.param({"ekf": BASE}, {"ekf": BASE, "pf": BASE}, (), 0,
                 ["pf: not compared (in the candidate only)"],
                 id="an estimator only the candidate ran"),
    pytest.param({"ekf": BASE, "ukf": BASE}, {"ekf": BASE}, (), 0,
                 ["ukf: not compared (in the baseline only)"],
                 id="an estimator only the baseline ran"),
    pytest.param({"ekf": BASE}, {"ekf": [*BASE[:5], 1e308]}, (), 1,
                 ["ekf: rmse_pos 0.05067 -> 1.667e+307 on 6 seeds (a change too large to "
                  "measure): REGRESSED"],
                 id="a candidate rmse of 1e308 on one seed"),
    pytest.param({"ekf": BASE}, {"ekf": [1e308] * 6}, (), 1, ["ekf: rmse_pos 0.05067 -> inf"],
                 id="a candidate rmse of 1e308 on every seed"),
    pytest.param({"ekf": BASE}, {"ekf": [*BASE[:5], None]}, (), 1,
                 ["no rmse_pos on 1 of the candidate's seeds: REGRESSED"],
                 id="a candidate rmse of null on one seed"),
    pytest.param({"ekf": BASE}, {"ekf": [*BASE[:5], float("nan")]}, (), 1,
                 ["no rmse_pos on 1 of the candidate's seeds: REGRESSED"],
                 id="a candidate rmse of NaN on one seed"),
    pytest.param({"ekf": BASE}, {"ekf": [*BASE[:5], float("inf")]}, (), 1,
                 ["no rmse_pos on 1 of the candidate's seeds: REGRESSED"],
                 id="a candidate rmse of Infinity on one seed"),
    pytest.param({"ekf": BASE}, {"ekf": [*BASE[:5], -1.0]}, (), 1,
                 ["no rmse_pos on 1 of the candidate's seeds: REGRESSED"],
                 id="a candidate rmse below zero on one seed"),
    pytest.param({"ekf": BASE}, {"ekf": [None] * 6}, (), 1,
                 ["ekf: rmse_pos 0.05067 -> none (no seed to pair), no rmse_pos on 6 of the "
                  "candidate's seeds: REGRESSED"],
                 id="a candidate rmse of null on every seed"),
    pytest.param({"ekf": BASE, "ukf": [None] * 6}, {"ekf": BASE, "ukf": BASE}, (), 0,
                 ["ukf: not compared (no rmse_pos in the baseline on a seed both finished)"],
                 id="a baseline rmse of null on every seed of one estimator"),
    pytest.param({"ekf": [0.0] * 6}, {"ekf": BASE}, (), 1,
                 ["ekf: rmse_pos 0 -> 0.05067 on 6 seeds (a change too large to measure): "
                  "REGRESSED"],
                 id="a baseline of 0 on every seed against a candidate above it"),
    pytest.param({"ekf": [0.0] * 6}, {"ekf": [0.0] * 6}, (), 0,
                 ["ekf: rmse_pos 0 -> 0 (+0 a seed, +0.0%, interval [+0.0%, +0.0%]"],
                 id="a baseline and a candidate of 0 on every seed"),
])
def test_what_the_gate_says_of_a_candidate(tmp_path, capsys, base, cand, crashed, code, said):
    base_dir = _sweep(tmp_path / "base", base)
    cand_dir = _sweep(tmp_path / "cand", cand, crashed)
    exit_code, out, err, md, js = _compare(tmp_path, capsys, base_dir, cand_dir)
    assert exit_code == code, (out, err)
    for words in said:
        assert words in out, out
    assert not NAN.search(out) and not NAN.search(md)
    assert js is not None and js["regressed"] == (code == 1)
    if code == 1:
        assert err.startswith("testbed: the candidate regressed") and err.count("\n") == 1
    else:
        assert err == "" and "no regression" in md
    for name in set(cand) - set(base):  # listed as not compared, everywhere
        assert js["not_compared"][name] == "in the candidate only" and f"- {name}: not" in md
    for name in set(base) - set(cand):
        assert js["not_compared"][name] == "in the baseline only"
    if crashed:
        assert set(js["failed"]) == {str(s) for s in crashed}
        assert js["failed"]["0"] == "RuntimeError: the robot caught fire"
        assert js["estimators"]["ekf"]["failed"] == list(crashed)
        assert "its run failed on seed" in err and "its run failed on seed" in md


def test_a_seed_the_baseline_crashed_on_is_left_out(tmp_path, capsys):
    base_dir = _sweep(tmp_path / "base", {"ekf": BASE}, crashed=(2,))
    cand_dir = _sweep(tmp_path / "cand", {"ekf": BASE}, crashed=(2,))
    code, out, _, _, js = _compare(tmp_path, capsys, base_dir, cand_dir)
    assert code == 0 and "of 5 seeds" in out and "seed 2: left out (the baseline's run failed)" \
        in out
    assert js is not None and js["left_out"] == [2] and js["failed"] == {}


NESTED = b"[" * 200_000


@pytest.mark.parametrize("base, cand, problem", [
    pytest.param({"ekf": BASE}, {"pf": BASE}, "{cand}: shares no estimator with {base} (the "
                 "candidate ran pf, the baseline ekf): nothing to compare",
                 id="a candidate that shares no estimator with the baseline"),
    pytest.param({"ekf": [None] * 6}, {"ekf": BASE}, "{cand}: nothing to compare with {base} "
                 "(ekf: no rmse_pos in the baseline on a seed both finished)",
                 id="a baseline with no value of the metric"),
    pytest.param({"ekf": BASE}, NESTED, "{cand}/run-seed0.json: is not a run's results (JSON "
                 "nested too deep)", id="a run file of 200,000 nested ["),
    pytest.param(NESTED, {"ekf": BASE}, "{base}/run-seed0.json: is not a run's results (JSON "
                 "nested too deep)", id="a baseline run file of 200,000 nested ["),
    pytest.param({"ekf": BASE}, b"\xff\xfe garbage", "{cand}/run-seed0.json: is not a run's "
                 "results (unreadable JSON)", id="a run file of garbage bytes"),
    pytest.param({"ekf": BASE}, {"seed": True, "error": "x"}, "{cand}/run-seed0.json: is not a "
                 "run's results (no seed from 0 to 2^63)", id="a run file whose seed is true"),
    pytest.param({"ekf": BASE}, {"seed": 5, "error": "x"}, "{cand}/run-seed0.json: holds the "
                 "run of seed 5, not the seed its name says", id="a run file of another seed"),
    pytest.param({"ekf": BASE}, {**_results(0, {"ekf": 0.05}), "world": "w" * 10_000},
                 "{cand}: seed 0 ran world 'wwwwwwwwwwww", id="a world name of 10,000 characters"),
    pytest.param({"ekf": BASE}, {**_results(0, {"ekf": 0.05}), "optimal_path_m": 10**400},
                 "{cand}: seed 0 drove another route than {base} (shortest path inf m",
                 id="a shortest path of 10^400"),
])
def test_a_sweep_the_gate_cannot_judge_is_one_line(tmp_path, capsys, base, cand, problem):
    def folder(name: str, runs: Any) -> Path:
        if isinstance(runs, dict) and all(isinstance(v, list) for v in runs.values()):
            return _sweep(tmp_path / name, runs)
        return _write(tmp_path / name, {0: runs, **{s: _results(s, {"ekf": BASE[s]})
                                                    for s in SEEDS if s}})

    base_dir, cand_dir = folder("base", base), folder("cand", cand)
    code, out, err, _, js = _compare(tmp_path, capsys, base_dir, cand_dir)
    assert code == 2 and out == "" and js is None
    lines = err.splitlines()
    assert len(lines) == 1 and len(lines[0]) < 400, err
    assert lines[0].startswith("testbed: error: " + problem.format(base=base_dir, cand=cand_dir))


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes")
def test_a_run_file_that_is_a_named_pipe_is_one_line_not_a_hang(tmp_path, capsys):
    base_dir = _sweep(tmp_path / "base", {"ekf": BASE})
    cand_dir = _sweep(tmp_path / "cand", {"ekf": BASE})
    (cand_dir / "run-seed3.json").unlink()
    os.mkfifo(cand_dir / "run-seed3.json")
    code, _, err, _, _ = _compare(tmp_path, capsys, base_dir, cand_dir)
    assert code == 2
    assert err == f"testbed: error: {cand_dir / 'run-seed3.json'}: is a named pipe, not a file\n"


# the fuzzer: two sweeps of up to three seeds, each run file a valid run's results with some
# of its fields set to anything, an error record, garbage or deep nesting
SETTINGS = settings(max_examples=150, derandomize=True, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
ESTIMATORS = ("ekf", "ukf", "pf")
FIELDS = (*LOWER_IS_BETTER, "diagnostics", "updates")
VALUE = st.tuples(st.just("estimator"), st.sampled_from(ESTIMATORS), st.sampled_from(FIELDS),
                  st.one_of(HOSTILE_NUMBERS, HOSTILE_NUMBERS, st.none(), VALUES))
EDITS = st.one_of(  # mostly an estimator's value, so that many examples reach the statistics
    VALUE, VALUE, VALUE, VALUE,
    st.tuples(st.just("drop"), st.sampled_from(ESTIMATORS), st.none(), st.none()),
    st.tuples(st.just("top"), st.sampled_from(["world", "optimal_path_m", "seed", "estimators",
                                               "error", "fingerprint"]), st.none(), VALUES))
RESULTS = st.lists(EDITS, max_size=4).map(lambda edits: ("results", edits))
GARBAGE = st.one_of(st.binary(max_size=40), st.sampled_from(
    [b"[" * 200_000, b'{"seed": 0, "estimators": ' + b"{" * 100_000, b"", b"NaN",
     b'{"seed": 0}'])).map(lambda data: ("bytes", data))


def _sweeps(n: int) -> st.SearchStrategy[list[tuple[str, Any]]]:
    """A sweep of ``n`` seeds: mostly results, some error records, and now and then one file
    of garbage (often enough to be tried, rarely enough that most examples reach the
    statistics)."""
    runs = st.lists(st.one_of(RESULTS, RESULTS, RESULTS, RESULTS, RESULTS,
                              st.just(("error", None))),
                    min_size=n, max_size=n)
    spoilt = st.one_of(st.none(), st.none(), st.none(), st.tuples(st.integers(0, n - 1),
                                                                   GARBAGE))
    return st.tuples(runs, spoilt).map(
        lambda drawn: [drawn[1][1] if drawn[1] is not None and i == drawn[1][0] else run
                       for i, run in enumerate(drawn[0])])


PAIRS = st.integers(1, 3).flatmap(lambda n: st.tuples(_sweeps(n), _sweeps(n)))

def _run_file(seed: int, run: tuple[str, Any]) -> Any:
    kind, what = run
    if kind == "bytes":
        return what
    if kind == "error":
        return {"seed": seed, "error": "Killed"}
    data = _results(seed, {"ekf": BASE[seed], "ukf": 1.1 * BASE[seed]})
    row = data["estimators"]["ekf"]
    for where, name, key, value in what:
        rows = data["estimators"]
        if where == "top":
            data[name] = value
        elif isinstance(rows, dict) and where == "estimator":
            rows.setdefault(name, copy.deepcopy(row))
            if isinstance(rows[name], dict):
                rows[name][key] = value
        elif isinstance(rows, dict):
            rows.pop(name, None)
    return data


@SETTINGS
@given(sweeps=PAIRS)
def test_compare_on_anything_returns_verdicts_or_one_line(sweeps):
    base, cand = sweeps
    with tempfile.TemporaryDirectory() as folder:
        names = Path(folder) / "base", Path(folder) / "cand"
        for path, runs in zip(names, (base, cand), strict=True):
            _write(path, {seed: _run_file(seed, run) for seed, run in enumerate(runs)})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                outcome = compare(*names)
            except TestbedError as err:
                assert "\n" not in str(err) and len(str(err)) < 600, str(err)
                return
            lines = outcome_lines(outcome, "rmse_pos")
            text = markdown(outcome, "rmse_pos", 0.05, 0.05, names)
            json.dumps(finite_or_null(document(outcome, "rmse_pos", 0.05, 0.05, names)),
                       allow_nan=False)
            if outcome.regressed:
                assert "\n" not in regression_line(outcome, "rmse_pos", 0.05, 0.05)
        assert outcome.verdicts or outcome.failed  # it never passes on nothing
        assert not any(NAN.search(line) for line in lines), lines
        assert not NAN.search(text), text
        assert all("\n" not in line for line in lines)

