"""Shared helpers: small worlds and scenarios written to a temporary folder."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType

import pytest

from testbed.loop.run import run_scenario
from testbed.loop.trace import RunResult
from testbed.scenario.loading import Scenario, find_scenario, load_scenario

DATA = Path(__file__).resolve().parent / "data"
ROOT = DATA.parent.parent  # the repository


def docs_script(name: str) -> ModuleType:
    """One of the docs' scripts (``docs/NAME.py``), imported as a module under its own name."""
    spec = importlib.util.spec_from_file_location(f"docs_{name}", ROOT / "docs" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

OPEN_WORLD = """
name = "open"
[bounds]
min = [-5.0, -5.0]
max = [5.0, 5.0]
[[landmarks]]
id = 1
position = [4.5, 4.5]
"""


@pytest.fixture
def write(tmp_path: Path):
    """Write a text file (dedented) into the test's temporary folder and return its path."""

    def _write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
        return path

    return _write


@pytest.fixture
def make_scenario(write):
    """Build a Scenario from a world's TOML text and extra scenario lines (``start`` as the
    file gives it: x, y [m], heading [deg])."""

    def _make(world: str = OPEN_WORLD, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
              goal: tuple[float, float] = (1.0, 0.0), extra: str = "",
              duration_s: float = 10.0) -> Scenario:
        world_path = write("world.toml", world)
        scenario_path = write("scenario.toml", f"""
            name = "test"
            world = "{world_path.name}"
            duration_s = {duration_s}
            start = {list(start)}
            goal = {list(goal)}
            """ + textwrap.dedent(extra))
        return load_scenario(scenario_path)

    return _make


_SHIPPED_RUNS: dict[tuple[str, int], RunResult] = {}


def shipped_run(name: str, seed: int = 0) -> RunResult:
    """The run of a shipped scenario at ``seed``, simulated once per test session and shared
    by every test that reads it (the golden comparison, the shipped scenarios' checks, their
    expectations). A test must not change what it is given."""
    key = (name, seed)
    if key not in _SHIPPED_RUNS:
        _SHIPPED_RUNS[key] = run_scenario(load_scenario(find_scenario(name)), seed=seed)
    return _SHIPPED_RUNS[key]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run in parallel (``pytest -n 2``, ``--dist loadgroup``), tests that share an expensive
    set-up stay on one worker, so that one worker makes it, not each: every test that reads
    the session's shipped runs, itself or through a fixture, in one group; the tests of a
    module that share a module-scoped fixture (a run made once for the module) in another."""
    for item in items:
        definitions = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        used = [d for name in getattr(item, "fixturenames", ()) for d in definitions.get(name, ())]
        functions = [getattr(item, "function", None), *(d.func for d in used)]
        codes = [getattr(f, "__code__", None) for f in functions]
        if any(code is not None and "shipped_run" in code.co_names for code in codes):
            item.add_marker(pytest.mark.xdist_group("shipped"))
        elif any(d.scope == "module" for d in used):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


RERUN = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")


def recording_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of rows of data (styling such as series colours aside), as
    ``rerun rrd print`` reads the file back."""
    listing = subprocess.run([RERUN, "rrd", "print", str(path)], capture_output=True, text=True,
                             timeout=120, check=True).stdout
    rows: dict[str, int] = {}
    pattern = r"with (\d+) rows \([^)]*\) - (/\S*) - data columns: \[([^\]]*)\]"
    for match in re.finditer(pattern, listing):
        if match.group(3).startswith("SeriesLines:"):
            continue
        rows[match.group(2)] = rows.get(match.group(2), 0) + int(match.group(1))
    return rows
