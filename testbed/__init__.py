"""A physics testbed for mobile-robot localization and navigation in indoor worlds.

The front door: a run, a sweep, and the files they read, in one import::

    import testbed

    result = testbed.run("paper", seed=1)  # a shipped name, a path, or a loaded Scenario
    print(result.summary.estimators["faukf"].rmse_pos)  # [m]

:func:`run` returns a :class:`RunResult` (every trajectory, reading and plan of the run, and
its typed :class:`RunSummary`); :func:`sweep` runs many seeds in parallel and returns a
:class:`SweepSummary`; :func:`replay` runs the estimators on a ROS 2 bag and returns a
:class:`ReplayResult`; :func:`load_scenario` and :func:`load_world` read and check a file by
shipped name or path. The names here are imported when first used, so ``import testbed`` costs
next to nothing; the sub-packages hold the rest (``docs/development.md`` draws their layers).
"""

from __future__ import annotations

import importlib

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (a third of the cost)

__version__ = "0.1.0"

# name -> the module that defines it, imported on first use
_EXPORTS = {
    "run": "testbed.api",
    "sweep": "testbed.api",
    "replay": "testbed.api",
    "ReplayResult": "testbed.loop.replay",
    "ReplaySummary": "testbed.evaluation.summary",
    "load_scenario": "testbed.scenario.loading",
    "load_world": "testbed.worlds.loading",
    "RunResult": "testbed.loop.trace",
    "RunSummary": "testbed.evaluation.summary",
    "SweepSummary": "testbed.evaluation.summary",
    "Scenario": "testbed.config.types",
    "World": "testbed.config.types",
    "ConfigError": "testbed.core.errors",
    "TestbedError": "testbed.core.errors",
}

__all__ = ["ConfigError", "ReplayResult", "ReplaySummary", "RunResult", "RunSummary", "Scenario",
           "SweepSummary", "TestbedError", "World", "__version__", "load_scenario", "load_world",
           "replay", "run", "sweep"]

if TYPE_CHECKING:
    from typing import Any

    from testbed.api import replay, run, sweep
    from testbed.config.types import Scenario, World
    from testbed.core.errors import ConfigError, TestbedError
    from testbed.evaluation.summary import ReplaySummary, RunSummary, SweepSummary
    from testbed.loop.replay import ReplayResult
    from testbed.loop.trace import RunResult
    from testbed.scenario.loading import load_scenario
    from testbed.worlds.loading import load_world


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'testbed' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once imported, an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
