"""Registries: estimators, planners, controllers and sensors by name.

A scenario names each component it uses. A name resolves, in this order, to
1. a component registered in this process with :meth:`Registry.register` (scripts, notebooks);
2. one the testbed ships (``SHIPPED`` below: the one place our own components are listed);
3. one an installed package declares as an entry point in the group ``testbed.estimators``,
   ``testbed.planners``, ``testbed.controllers`` or ``testbed.sensors``;
and a scenario can instead give an import path, ``module:Class`` (or ``module:function``),
whose module is looked for first in the scenario's own folder and then on ``sys.path``.

Whatever the source, a component is a *factory*: a class or function called with one
argument, ``setup`` (what the run gives every component of its kind), or two, ``(setup,
params)``; the type annotation of ``params`` names a frozen dataclass whose fields (declared
with :func:`testbed.config.types.param`) the scenario's table fills. Our components go through
exactly this path. What a component of each kind must have is its protocol (``Estimator``,
``Planner``, ``Controller``, ``Sensor``: :mod:`testbed.plugins`); a class that lacks one of the
protocol's methods is refused when the scenario is loaded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import re
import sys
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from testbed.config.types import PLUGIN_TIME_LIMIT_S, ComponentSpec
from testbed.core.errors import ConfigError, printable
from testbed.core.guard import PluginError, guard_methods, plugin_code

NO_PLACE = (Path(), "")  # an import's errors are placed by the scenario reader that asked

Factory = Callable[..., Any]

_REFERENCE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


class ComponentError(Exception):
    """A component that cannot be found or does not fit its protocol; the scenario loader
    turns it into a one-line error naming the file and the field."""


@dataclasses.dataclass(frozen=True)
class Found:
    factory: Factory
    source: str  # "testbed", "entry point NAME = VALUE", "module X (path)", "registered"
    params: type | None = None  # the parameter dataclass it takes (once resolved)


class Registry:
    """Names to factories for one kind of component."""

    def __init__(self, kind: str, group: str, shipped: dict[str, str], protocol: str) -> None:
        self.kind = kind  # "estimator", "planner", "controller" or "sensor"
        self.group = group  # the entry-point group
        self.shipped = dict(shipped)  # name -> "module:attribute", imported when first used
        self.protocol = protocol  # "module:Protocol", what a component of this kind must have
        self._registered: dict[str, Factory] = {}

    @functools.cached_property
    def required(self) -> tuple[str, ...]:
        """The methods the kind's protocol declares: a component must have each."""
        return protocol_methods(import_object(self.protocol, None))

    @functools.cached_property
    def attributes(self) -> tuple[str, ...]:
        """The data attributes the kind's protocol declares: annotated (an estimator's ``x``
        and ``P``) or as properties (a sensor's ``noise``)."""
        protocol = import_object(self.protocol, None)
        properties = [name for name, member in vars(protocol).items()
                      if isinstance(member, property)]
        return tuple(name for name in (*getattr(protocol, "__annotations__", {}), *properties)
                     if not name.startswith("_"))

    def missing(self, component: Any) -> list[str]:
        """The members of the kind's protocol that a built component lacks: the methods it
        cannot call, then the attributes it does not have."""
        return ([name for name in self.required if not callable(getattr(component, name, None))]
                + [name for name in self.attributes if not hasattr(component, name)])

    def register(self, name: str, factory: Factory) -> None:
        """Make ``factory`` available under ``name`` in this process (a script's or a
        notebook's own component); it takes precedence over a shipped one of that name."""
        check_factory(factory, self.required, self.kind)
        self._registered[name] = factory

    def unregister(self, name: str) -> None:
        self._registered.pop(name, None)

    def _entry_points(self) -> dict[str, importlib.metadata.EntryPoint]:
        return {ep.name: ep for ep in importlib.metadata.entry_points(group=self.group)}

    def names(self) -> list[str]:
        """Every name this registry resolves: registered, shipped, installed."""
        return list(dict.fromkeys([*self._registered, *self.shipped, *self._entry_points()]))

    def find(self, name: str) -> Found | None:
        """The factory registered, shipped or installed under ``name``, or None."""
        if name in self._registered:
            return Found(self._registered[name], "registered")
        if name in self.shipped:
            return Found(import_object(self.shipped[name], None), "testbed")
        entry = self._entry_points().get(name)
        if entry is None:
            return None
        try:
            with plugin_code(NO_PLACE, f"package {entry.value}", "its import",
                             PLUGIN_TIME_LIMIT_S):
                factory = entry.load()
        except Exception as err:  # a broken plug-in package: say which, in one line
            raise ComponentError(f"the entry point {name} = {entry.value} (group {self.group}) "
                                 f"cannot be loaded: {type(err).__name__}: {err}") from None
        return Found(factory, f"entry point {name} = {entry.value}")

    def resolve(self, name: str, reference: str | None, folder: Path | None) -> Found:
        """The factory of component ``name``: by its import path ``reference`` if given (the
        module looked for in ``folder`` first), else by name. Raises ComponentError."""
        if reference is not None:
            found = Found(import_object(reference, folder), reference)
        else:
            known = self.find(name)
            if known is None:
                raise ComponentError(f"no {self.kind} named {name!r} (known: "
                                     f"{', '.join(self.names())})")
            found = known
        kind = check_factory(found.factory, self.required, self.kind)
        return dataclasses.replace(found, params=kind)


def protocol_methods(protocol: type) -> tuple[str, ...]:
    """The methods a protocol class declares in its own body, in order (its properties and
    attributes aside)."""
    return tuple(name for name, member in vars(protocol).items()
                 if not name.startswith("_") and inspect.isfunction(member))


def import_object(reference: str, folder: Path | None) -> Any:
    """The object a ``module:attribute`` reference names. With ``folder``, a module file there
    (``module.py``, or a package ``module/``) is imported in preference to one on sys.path;
    a single file under a name of its own, so that different folders' same-named plug-ins
    never meet."""
    if not _REFERENCE.match(reference):
        raise ComponentError(f"{reference!r} is not an import path of the form 'module:Class'")
    module_name, attribute = reference.split(":")
    module = _import_module(module_name, folder)
    target: Any = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ComponentError(f"module {module_name} ({_origin(module)}) has no attribute "
                                 f"{attribute!r}")
        target = getattr(target, part)
    return target


def _local_module(folder: Path, module_name: str) -> Path | None:
    base = folder.joinpath(*module_name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate.resolve()
    return None


def _origin(module: Any) -> str:
    return str(getattr(module, "__file__", None) or "built in")


@contextlib.contextmanager
def _on_path(folder: Path) -> Iterator[None]:
    """``folder`` first on sys.path for the duration, so a plug-in's own imports of modules
    beside it resolve."""
    entry = str(folder)
    sys.path.insert(0, entry)
    try:
        yield
    finally:
        sys.path.remove(entry)


def _load_file(module_name: str, file: Path) -> Any:
    """The module in ``file``, imported under a name of its own (derived from the file's
    path), so that two scenarios' folders may each hold a ``filters.py``."""
    digest = hashlib.sha1(str(file).encode("utf-8")).hexdigest()[:12]
    private = f"_testbed_plugin_{digest}_{module_name}"
    if private in sys.modules:
        return sys.modules[private]
    spec = importlib.util.spec_from_file_location(private, file)
    if spec is None or spec.loader is None:
        raise ComponentError(f"{file} cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[private] = module
    try:
        with _on_path(file.parent):
            spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[private]
        raise
    return module


def _import_module(module_name: str, folder: Path | None) -> Any:
    try:
        with plugin_code(NO_PLACE, f"module {module_name}", "its import", PLUGIN_TIME_LIMIT_S):
            return _import_module_unguarded(module_name, folder)
    except PluginError as err:
        raise ComponentError(err.problem) from None


def _import_module_unguarded(module_name: str, folder: Path | None) -> Any:
    local = _local_module(folder, module_name) if folder is not None else None
    try:
        if local is not None and "." not in module_name and local.name != "__init__.py":
            return _load_file(module_name, local)
        if local is not None and folder is not None:
            with _on_path(folder):
                return importlib.import_module(module_name)
        return importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name is not None and (module_name == err.name
                                     or module_name.startswith(err.name + ".")):
            where = f"in {folder} or " if folder is not None else ""
            raise ComponentError(f"no module named {module_name!r} {where}on sys.path") from None
        raise ComponentError(f"importing {module_name} failed: {err}") from None
    except ComponentError:
        raise
    except Exception as err:
        raise ComponentError(f"importing {module_name} failed: {type(err).__name__}: "
                             f"{printable(str(err))}") from None


def params_type(factory: Factory) -> type | None:
    """The parameter dataclass a factory takes as its second argument, or None if it takes
    only ``setup``. Raises ComponentError if the factory takes neither."""
    name = getattr(factory, "__qualname__", repr(factory))
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        raise ComponentError(f"{name} is not a class or function") from None
    arguments = [p for p in signature.parameters.values()
                 if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
                 and p.default is p.empty]
    if len(arguments) == 1:
        return None
    if len(arguments) != 2:
        raise ComponentError(f"{name} must take (setup) or (setup, params), not "
                             f"({', '.join(p.name for p in arguments)})")
    target = getattr(factory, "__init__") if isinstance(factory, type) else factory  # noqa: B009 (mypy refuses instance.__init__)
    try:
        hints = typing.get_type_hints(target)
    except Exception as err:
        raise ComponentError(f"the type hints of {name} cannot be read: {err}") from None
    kind = hints.get(arguments[1].name)
    if not (isinstance(kind, type) and dataclasses.is_dataclass(kind)):
        raise ComponentError(f"{name}: its parameter {arguments[1].name!r} needs a dataclass "
                             f"type annotation (the scenario fills its fields)")
    return kind


def check_factory(factory: Any, required: tuple[str, ...], kind: str) -> type | None:
    """That ``factory`` can build a component of this kind: callable, with ``(setup)`` or
    ``(setup, params)``, and, for a class, the methods of the protocol. Returns the parameter
    dataclass it takes, if any."""
    if not callable(factory):
        raise ComponentError(f"{factory!r} is not a class or function, so it cannot build "
                             f"{kind}s")
    if isinstance(factory, type):
        missing = [m for m in required if not callable(getattr(factory, m, None))]
        if missing:
            raise ComponentError(f"class {factory.__qualname__} does not meet the {kind} "
                                 f"protocol: it has no {', '.join(m + '()' for m in missing)}")
    return params_type(factory)


def build(factory: Factory, setup: Any, params: Any) -> Any:
    """Call a factory with what it takes: ``params`` is None for one that takes none."""
    return factory(setup) if params is None else factory(setup, params)


def construct(registry: Registry, spec: ComponentSpec, setup: Any, file: Path,
              field: str) -> Any:
    """Build the component ``spec`` names with ``setup``, and check it has every member of
    its kind's protocol. A plug-in whose factory raises, or whose product lacks a member, is a
    one-line ConfigError naming ``file`` and ``field``; our own components' errors keep their
    traceback, which is what mending them needs."""
    if spec.source == "testbed":
        component = build(spec.factory, setup, spec.params)
    else:
        try:
            with plugin_code((file, field), spec.name, "its factory", spec.time_limit_s):
                component = build(spec.factory, setup, spec.params)
        except PluginError:
            raise
        except Exception as err:
            raise ConfigError(file, field, f"building {spec.name} ({spec.source}) failed: "
                              f"{type(err).__name__}: {printable(str(err))}") from None
        guard_methods(component, (file, field), spec.name, spec.time_limit_s)
    missing = registry.missing(component)
    if missing:
        article = "an" if registry.kind[0] in "aeiou" else "a"
        raise ConfigError(file, field, f"{spec.name} ({spec.source}) is not {article} "
                          f"{registry.kind}: it has no {', '.join(missing)}")
    return component


ESTIMATORS = Registry("estimator", "testbed.estimators", {
    "odometry": "testbed.estimators:odometry",
    "ekf": "testbed.estimators:ekf",
    "ukf": "testbed.estimators:ukf",
    "faukf": "testbed.estimators:faukf",
    "aukf": "testbed.estimators:aukf",
    "amcl": "testbed.estimators:amcl",
}, protocol="testbed.estimators.base:Estimator")

PLANNERS = Registry("planner", "testbed.planners", {
    "rrtstar": "testbed.planning.ompl:RRTstar",
    "informed_rrtstar": "testbed.planning.ompl:InformedRRTstar",
    "bitstar": "testbed.planning.ompl:BITstar",
    "prmstar": "testbed.planning.ompl:PRMstar",
}, protocol="testbed.planning.base:Planner")

CONTROLLERS = Registry("controller", "testbed.controllers", {
    "follower": "testbed.control.follower:WaypointFollower",
}, protocol="testbed.control.base:Controller")

SENSORS = Registry("sensor", "testbed.sensors", {
    "encoders": "testbed.sensors.encoders:encoders",
    "lidar": "testbed.sensors.lidar:lidar",
}, protocol="testbed.sensors.base:Sensor")

# What a scenario runs when it does not say: every shipped estimator (AMCL too: the baseline
# indoor robots run), the FAUKF in the loop (the paper's), RRT* and the route follower.
DEFAULT_ESTIMATORS = tuple(ESTIMATORS.shipped)
DEFAULT_IN_LOOP = "faukf"
DEAD_RECKONING = "odometry"  # the shipped estimator that is the motion model alone
REFERENCE_FILTER = "ekf"  # the shipped filter ``testbed calibrate`` tunes the process noise on
DEFAULT_PLANNER = "rrtstar"
DEFAULT_CONTROLLER = "follower"
ROBOT_SENSORS = ("encoders", "lidar")  # the robot's own, in every run, read first in this order
