"""Which plug-in an error was raised in, from its traceback: so that a plug-in's failure is
one line naming it, and the testbed's own keep their traceback."""

from __future__ import annotations

import inspect
import os

from testbed.config.types import Scenario
from testbed.core.errors import ConfigError, TestbedError, printable


def plugin_failure(scenario: Scenario, err: BaseException) -> TestbedError | None:
    """A one-line error naming the plug-in in whose own code ``err`` was raised (its field,
    its name, the exception and where), or None if it was raised elsewhere: the testbed's own
    errors keep their traceback, which is what mending them needs."""
    specs = [(f"estimators.{spec.name}", spec) for spec in scenario.estimators.run]
    specs += [("planner", scenario.planner.spec), ("controller", scenario.controller.spec)]
    specs += [(f"sensors.{spec.name}", spec) for spec in scenario.sensors]
    by_file: dict[str, list[tuple[str, str, str]]] = {}  # file: (qualname, field, name)
    for field, spec in specs:
        if spec.source == "testbed":
            continue
        try:
            source = inspect.getsourcefile(spec.factory)
        except TypeError:
            continue
        if source is not None:
            by_file.setdefault(os.path.realpath(source), []).append(
                (getattr(spec.factory, "__qualname__", ""), field, spec.name))
    frames = []
    tb = err.__traceback__
    while tb is not None:
        frames.append((tb.tb_frame.f_code, tb.tb_lineno))
        tb = tb.tb_next
    for code, line in reversed(frames):  # the innermost frame in a plug-in's file
        candidates = by_file.get(os.path.realpath(code.co_filename))
        if not candidates:
            continue
        qualname = code.co_qualname
        field, name = next(((f, n) for q, f, n in candidates
                            if qualname == q or qualname.startswith(f"{q}.")),
                           candidates[0][1:])
        return ConfigError(scenario.path, field, f"the plug-in {name} raised "
                           f"{type(err).__name__}: {printable(str(err))} (in {qualname}, "
                           f"{code.co_filename}:{line})")
    return None
