"""Everything a plug-in needs, in one import: ``from testbed.plugins import ...``.

Four kinds of component plug in, each with a protocol saying what it must have and a set-up
the run builds it from (their docstrings document every member):

- an estimator (:class:`Estimator`, built from an :class:`EstimatorSetup`; subclass
  :class:`EstimatorBase` for its optional members), updated with :class:`Measurement`\\ s;
- a planner (:class:`Planner`, from a :class:`PlannerSetup`), returning a :class:`Plan`; it
  may tidy its path with ours, :func:`shortcut` and :func:`pull_taut`;
- a controller (:class:`Controller`, from a :class:`ControllerSetup`);
- a sensor (:class:`Sensor`, from a :class:`SensorSetup`), giving :class:`Reading`\\ s whose
  measurements carry their own :class:`MeasurementModel`; :func:`pybullet` is the PyBullet
  module, imported quietly, for its ray casts (pass ``setup.client`` on every call).

A component's factory, a class or a function, takes ``(setup)`` or ``(setup, params)``;
``params`` is a frozen dataclass whose fields, declared with :func:`param`, are the keys the
component's table in the scenario may hold. A scenario names a plug-in by its import path,
``class = "module:Class"`` in the component's table (the module is looked for beside the
scenario first, then on ``sys.path``); an installed package can declare entry points in the
groups ``testbed.estimators``, ``testbed.planners``, ``testbed.controllers`` and
``testbed.sensors``; a script can call ``ESTIMATORS.register(name, factory)`` (and likewise
for the others). The docs' plug-in and sensor guides walk through ``examples/plugins/`` and
``examples/sensors/``.
"""

from __future__ import annotations

from testbed.config.registry import CONTROLLERS, ESTIMATORS, PLANNERS, SENSORS
from testbed.config.types import param
from testbed.control.base import Controller, ControllerSetup
from testbed.estimators.base import Array, Estimator, EstimatorBase, EstimatorSetup
from testbed.models import RANGE_BEARING, Measurement, MeasurementModel, wrap_angle
from testbed.planning.base import Plan, Planner, PlannerSetup, pull_taut, shortcut
from testbed.planning.cspace import ConfigurationSpace
from testbed.sensors.base import Reading, Sensor, SensorSetup
from testbed.sim.physics import pybullet

__all__ = ["CONTROLLERS", "ESTIMATORS", "PLANNERS", "RANGE_BEARING", "SENSORS", "Array",
           "ConfigurationSpace", "Controller", "ControllerSetup", "Estimator", "EstimatorBase",
           "EstimatorSetup", "Measurement", "MeasurementModel", "Plan", "Planner",
           "PlannerSetup", "Reading", "Sensor", "SensorSetup", "param", "pull_taut", "pybullet",
           "shortcut", "wrap_angle"]
