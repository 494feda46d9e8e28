"""Everything a plug-in needs, in one import: ``from testbed.plugins import ...``.

- an estimator: a class (or function) taking ``(setup: EstimatorSetup)`` or
  ``(setup, params)``, whose product has ``x`` (3,), ``P`` (3, 3), ``predict(u)`` and
  ``update(measurement)``, and optionally ``diagnostics()``, ``updates``, ``rejected`` and
  ``colour`` (:class:`Estimator` has them all);
- a planner: ``(setup: PlannerSetup[, params])``, with ``plan(start, goal, seed) -> Plan``;
  it may tidy its path with ours: :func:`shortcut` (drop what line of sight skips) and
  :func:`pull_taut` (pull it taut in the configuration space);
- a controller: ``(setup: ControllerSetup[, params])``, with ``follow(route, start)``,
  ``step(pose) -> (v_left, v_right)``, ``arrived``, ``stopped``, ``target`` and
  ``remaining()`` (:mod:`testbed.control.follower`);
- ``params``: a frozen dataclass whose fields are declared with :func:`param`; the scenario's
  table for the component fills it, each key checked.

A scenario names a plug-in by its import path, ``class = "module:Class"`` in the component's
table (the module is looked for in the scenario's folder first, then on ``sys.path``); an
installed package can instead declare entry points in the groups ``testbed.estimators``,
``testbed.planners`` and ``testbed.controllers``, and a script can call
``ESTIMATORS.register(name, factory)``. README, "Plug-ins", walks through
``examples/plugins/``.
"""

from __future__ import annotations

from testbed.config.registry import CONTROLLERS, ESTIMATORS, PLANNERS
from testbed.config.types import param
from testbed.control.follower import ControllerSetup
from testbed.estimators.base import Array, Estimator, EstimatorSetup
from testbed.models import RANGE_BEARING, Measurement, MeasurementModel, wrap_angle
from testbed.planning.cspace import ConfigurationSpace
from testbed.planning.ompl import Plan, PlannerSetup, pull_taut, shortcut

__all__ = ["CONTROLLERS", "ESTIMATORS", "PLANNERS", "RANGE_BEARING", "Array",
           "ConfigurationSpace", "ControllerSetup", "Estimator", "EstimatorSetup",
           "Measurement", "MeasurementModel", "Plan", "PlannerSetup", "param", "pull_taut",
           "shortcut", "wrap_angle"]
