"""The package's shape, read from its source: configuration at the bottom of the import
graph, no import cycles, each outside library behind its one module, and no shipped
estimator's name outside the registry."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "testbed"
SHIPPED_ESTIMATORS = {"odometry", "ekf", "ukf", "faukf", "aukf"}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _top_level_imports(path: Path) -> set[str]:
    """The testbed modules a module imports when it is imported (not inside functions)."""
    found: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("testbed"))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("testbed"):
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                found.add(full if full in MODULES else node.module)
    return {name for name in found if name in MODULES}


def _all_imports(path: Path) -> set[str]:
    """Every module name a module imports anywhere in it, outside libraries included."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module.split(".")[0])
    return found


GRAPH = {name: _top_level_imports(path) for name, path in MODULES.items()}


def test_configuration_types_import_nothing_of_the_package():
    assert GRAPH["testbed.config"] == set()
    assert not {m for m in _all_imports(MODULES["testbed.config"]) if m == "testbed"}


def test_there_are_no_import_cycles():
    done: set[str] = set()

    def visit(name: str, stack: list[str]) -> None:
        if name in stack:
            pytest.fail("import cycle: " + " -> ".join([*stack[stack.index(name):], name]))
        if name in done:
            return
        for imported in sorted(GRAPH[name] - {name}):
            if name.startswith(imported + "."):
                continue  # a module of a package imports the package's __init__ first
            visit(imported, [*stack, name])
        done.add(name)

    for module in sorted(GRAPH):
        visit(module, [])


@pytest.mark.parametrize("library, home", [("rerun", {"testbed.recording"}),
                                           ("ompl", {"testbed.planning"}),
                                           ("pybullet", {"testbed.physics"})])
def test_each_outside_library_is_behind_its_one_module(library, home):
    users = {name for name, path in MODULES.items() if library in _all_imports(path)}
    assert users == home


def test_no_shipped_estimator_is_named_outside_the_registry_and_its_own_package():
    allowed = {"testbed.registry", "testbed.estimators"}
    for name, path in MODULES.items():
        if name in allowed:
            continue
        literals = {node.value for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                    if isinstance(node, ast.Constant) and isinstance(node.value, str)}
        assert not literals & SHIPPED_ESTIMATORS, (name, literals & SHIPPED_ESTIMATORS)


def test_the_cycle_check_finds_a_cycle():
    # the check above must be able to fail: two modules importing each other
    GRAPH["testbed.config"].add("testbed.scenario")
    try:
        with pytest.raises(pytest.fail.Exception, match="import cycle"):
            test_there_are_no_import_cycles()
    finally:
        GRAPH["testbed.config"].discard("testbed.scenario")
