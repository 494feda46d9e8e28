"""The sensing stage: every sensor of the run, each read at its own rate.

The robot's own sensors (the wheel encoders, then the lidar) come first, then the scenario's
``[[sensors]]`` in the file's order; each is built through its factory in
:data:`testbed.config.registry.SENSORS` with a :class:`~testbed.sensors.base.SensorSetup`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from testbed.config import registry
from testbed.config.types import ComponentSpec, Scenario
from testbed.core.errors import ConfigError
from testbed.core.streams import stream
from testbed.sensors.base import Reading, Sensor, SensorSetup
from testbed.sim.simulation import Simulation


def sensor_setup(name: str, scenario: Scenario, sim: Simulation, seed: int) -> SensorSetup:
    """What the sensor called ``name`` is built from: the simulation, and its own stream."""
    return SensorSetup(name, sim.client, sim.robot, sim.scene, scenario, seed,
                       stream(seed, "sensors", name))


def build_sensor(spec: ComponentSpec, setup: SensorSetup, file: Path) -> Sensor:
    """One sensor through its factory, checked against the protocol: a plug-in that does not
    meet it is a one-line ConfigError naming the scenario and the field."""
    where = f"sensors.{spec.name}"
    sensor: Sensor = registry.construct(registry.SENSORS, spec, setup, file, where)
    period = getattr(sensor, "period", None)
    if not (isinstance(period, int) and not isinstance(period, bool) and period >= 1):
        raise ConfigError(file, where, f"{spec.name} ({spec.source}): its period must be a "
                          f"whole number of control ticks, at least 1, not {period!r}")
    if getattr(sensor, "name", None) != spec.name:
        raise ConfigError(file, where, f"{spec.name} ({spec.source}): its name must be the "
                          f"one the run gave it ({spec.name!r}), not "
                          f"{getattr(sensor, 'name', None)!r}")
    noise = sensor.noise
    if not isinstance(noise, dict) or not all(isinstance(key, str) and _covariance(value)
                                              for key, value in noise.items()):
        raise ConfigError(file, where, f"{spec.name} ({spec.source}): its noise must be a "
                          f"table of square, finite R matrices by measurement model name")
    return sensor


def _covariance(value: object) -> bool:
    """Whether ``value`` is a square, finite matrix of numbers (an R)."""
    try:
        matrix = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return (matrix.ndim == 2 and matrix.shape[0] == matrix.shape[1] >= 1
            and bool(np.isfinite(matrix).all()))


def robot_sensor(name: str) -> ComponentSpec:
    """One of the robot's own sensors, as the registry ships it."""
    found = registry.SENSORS.resolve(name, None, None)
    return ComponentSpec(name, found.factory, None, found.source)


def sensors_for(scenario: Scenario, sim: Simulation, seed: int) -> list[Sensor]:
    """The sensors of a run, in the order they are read each tick: the robot's own (the wheel
    encoders every tick, the lidar every ``ticks_per_scan`` ticks), then the scenario's."""
    specs = [robot_sensor(name) for name in registry.ROBOT_SENSORS] + list(scenario.sensors)
    return [build_sensor(spec, sensor_setup(spec.name, scenario, sim, seed), scenario.path)
            for spec in specs]


class Sensing:
    """Reads the sensors that are due at each control tick."""

    def __init__(self, sensors: list[Sensor]) -> None:
        self.sensors = sensors

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        """Measurement model name -> the R the sensors state for it, for the estimators."""
        noise: dict[str, NDArray[np.float64]] = {}
        for sensor in self.sensors:
            noise.update(sensor.noise)
        return noise

    def read(self, k: int, t: float) -> list[Reading]:
        """The readings of control tick ``k`` at sim time ``t`` [s]."""
        readings = (sensor.read(t) for sensor in self.sensors if k % sensor.period == 0)
        return [reading for reading in readings if reading is not None]

