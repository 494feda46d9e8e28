"""The sensing stage: every sensor of the run, each read at its own rate."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Scenario
from testbed.core.streams import stream
from testbed.sensors.base import Reading, Sensor
from testbed.sensors.encoders import WheelEncoders
from testbed.sensors.lidar import Lidar, LidarSensor
from testbed.sim.simulation import Simulation


def lidar_noise(scenario: Scenario) -> NDArray[np.float64]:
    """The per-landmark R (2, 2) the filters are told the lidar has: ``[estimators]
    range_sigma_m`` and ``bearing_sigma_deg``."""
    config = scenario.estimators
    return np.diag([config.range_sigma**2, config.bearing_sigma**2])


def sensors_for(scenario: Scenario, sim: Simulation, seed: int) -> list[Sensor]:
    """The sensors of a run, in the order they are read each tick: the wheel encoders every
    tick, the lidar every ``ticks_per_scan`` ticks, its noise from the run's sensor stream. The
    encoders' radii and the lidar's bias correction are the estimators' (a calibration's); the
    scenario's faults act on both (:mod:`testbed.sim.faults`)."""
    lidar = Lidar(sim.client, sim.robot, sim.scene, scenario.lidar)
    config = scenario.estimators
    radii = config.kinematics.radii(sim.robot.nominal.wheel_radius)
    return [WheelEncoders(sim.robot, scenario.robot.encoder_ticks_per_rev, radii,
                          scenario.faults),
            LidarSensor(lidar, scenario.rates.ticks_per_scan, scenario.world.landmarks,
                        lidar_noise(scenario), stream(seed, "sensors"),
                        (config.range_bias, config.bearing_bias), scenario.faults,
                        stream(seed, "faults"), 1.0 / scenario.rates.lidar_hz)]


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
