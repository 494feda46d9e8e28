"""The package's shape, read from its source: configuration at the bottom of the import
graph, no import cycles between modules, the sub-packages in layers that import only the
layers below them, each outside library behind its one module, and no shipped estimator's
name outside the registry."""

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

# The sub-packages (and the top-level modules) from the bottom up: each may import only those
# before it, at the top of a module or inside a function alike. docs/development.md draws it.
LAYERS = ("core", "config", "models", "worlds", "evaluation", "estimators", "planning", "sim",
          "control", "scenario", "sensors", "loop", "outputs", "experiments", "plugins",
          "api", "cli", "__main__", "__init__")


def _package(module: str) -> str:
    """The layer a module belongs to: its sub-package, or itself if it is a top-level module
    (``testbed`` itself, the front door, is ``__init__``)."""
    parts = module.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def _package_imports() -> dict[str, set[tuple[str, str]]]:
    """Layer -> the (layer, importing module) pairs it imports, anywhere in its modules."""
    found: dict[str, set[tuple[str, str]]] = {}
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                targets = [node.module] if node.module != "testbed" else [
                    f"testbed.{a.name}" for a in node.names if f"testbed.{a.name}" in MODULES]
            for target in targets:
                if target.startswith("testbed.") and _package(target) != _package(name):
                    found.setdefault(_package(name), set()).add((_package(target), name))
    return found


PACKAGE_GRAPH = _package_imports()


def test_configuration_types_import_nothing_of_the_package():
    assert GRAPH["testbed.config.types"] == set()
    assert not {m for m in _all_imports(MODULES["testbed.config.types"]) if m == "testbed"}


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


@pytest.mark.parametrize("library, home", [("rerun", {"testbed.outputs.recording"}),
                                           ("ompl", {"testbed.planning.ompl"}),
                                           ("pybullet", {"testbed.sim.physics"})])
def test_each_outside_library_is_behind_its_one_module(library, home):
    users = {name for name, path in MODULES.items() if library in _all_imports(path)}
    assert users == home


def test_no_shipped_estimator_is_named_outside_the_registry_and_its_own_package():
    allowed = {"testbed.config.registry", "testbed.estimators"}
    for name, path in MODULES.items():
        if name in allowed:
            continue
        literals = {node.value for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                    if isinstance(node, ast.Constant) and isinstance(node.value, str)}
        assert not literals & SHIPPED_ESTIMATORS, (name, literals & SHIPPED_ESTIMATORS)


def test_every_sub_package_has_its_layer():
    assert {_package(name) for name in MODULES} == set(LAYERS)


def test_each_layer_imports_only_the_layers_below_it():
    upward = sorted(f"{module} ({layer}) imports {target}"
                    for layer, imports in PACKAGE_GRAPH.items() for target, module in imports
                    if LAYERS.index(target) >= LAYERS.index(layer))
    assert not upward


def test_the_layer_check_finds_an_import_upwards():
    PACKAGE_GRAPH.setdefault("worlds", set()).add(("planning", "testbed.worlds.generate"))
    try:
        with pytest.raises(AssertionError):
            test_each_layer_imports_only_the_layers_below_it()
    finally:
        PACKAGE_GRAPH["worlds"].discard(("planning", "testbed.worlds.generate"))


def test_the_cycle_check_finds_a_cycle():
    # the check above must be able to fail: two modules importing each other
    GRAPH["testbed.config.types"].add("testbed.scenario.loading")
    try:
        with pytest.raises(pytest.fail.Exception, match="import cycle"):
            test_there_are_no_import_cycles()
    finally:
        GRAPH["testbed.config.types"].discard("testbed.scenario.loading")
