"""The docs' numbers are the measured ones: every results table in the pages is what
``docs/results.py`` makes from the sweep folders kept in ``docs/results/`` (it only reads
JSON), and the README stays a door: at most 300 lines, with a Python example that runs."""

from __future__ import annotations

import json
import re

import pytest

import testbed

from .conftest import ROOT, docs_script, shipped_run

README = ROOT / "README.md"
RESULTS = docs_script("results")


@pytest.mark.parametrize("page", RESULTS.PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_page_s_tables_are_what_the_sweep_folders_give(page):
    text = page.read_text(encoding="utf-8")
    assert RESULTS.MARKER.search(text), f"{page.name} has no results table"
    assert RESULTS.rewrite(text, page) == text, (
        f"{page.relative_to(ROOT)}: a results table is stale: run `python docs/results.py`")


def test_every_table_stands_in_a_page():
    used = {m.group("key") for page in RESULTS.PAGES
            for m in RESULTS.MARKER.finditer(page.read_text(encoding="utf-8"))}
    assert used == set(RESULTS.TABLES)


def test_a_table_edited_by_hand_is_found_stale():
    text = README.read_text(encoding="utf-8")
    edited = re.sub(r"(\| faukf \| )\d+\.\d", r"\g<1>9.9", text, count=1)
    assert edited != text
    assert RESULTS.rewrite(edited, README) == text


@pytest.mark.parametrize("name", sorted(RESULTS.SWEEPS))
def test_each_sweep_folder_holds_its_runs_as_json_and_nothing_more(name):
    _, runs = RESULTS.SWEEPS[name]
    folder = RESULTS.RESULTS / name
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert summary["seeds"] == list(range(runs)) and summary["runs"] == runs
    assert not summary["failed"]
    expected = {"summary.json", *(f"run-seed{seed}.json" for seed in range(runs))}
    assert {p.name for p in folder.iterdir()} == expected  # no .npz, no anees.csv
    first = json.loads((folder / "run-seed0.json").read_text(encoding="utf-8"))
    assert first["scenario"] == summary["scenario"] == name  # each folder is its scenario's


def test_the_readme_is_at_most_300_lines():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines"


def test_the_readme_s_python_example_runs(monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL)
    assert len(blocks) == 1
    code = blocks[0]
    assert 'testbed.run("paper", seed=1)' in code and len(code.strip().splitlines()) == 3

    def run(scenario, seed=None, progress=None):
        # the session's run of paper at seed 1: testbed.run gives the same run bit for bit
        # (tests/test_api.py), and simulating it again would cost seconds
        assert (scenario, seed, progress) == ("paper", 1, None)
        return shipped_run("paper", 1)

    monkeypatch.setattr(testbed, "run", run)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.strip()
    assert printed == str(shipped_run("paper", 1).summary.estimators["faukf"].rmse_pos)
    assert 0 < float(printed) < 0.02  # [m]
