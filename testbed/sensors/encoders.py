"""Wheel encoders: the distance each wheel rolled since the last read, from its joint angle.

At each read, the change of each wheel joint angle times the wheel's radius as the software
knows it gives ``ds_l`` and ``ds_r`` [m]: the nominal radius of the drawing, not of the wheels
the robot was built with, unless a calibration measured them (``estimators.calibration``).
With ``ticks_per_rev`` (by default 358.3: a magnetic encoder of 12 counts per motor
revolution, both edges of both channels, on a 29.86:1 gearmotor) the angle is first quantised
to whole encoder ticks, as a real incremental encoder counts them. No noise is added: their
error against the true motion is the slip of the tyres, the wheels' true radii and the counts'
quantisation. An ``encoder_freeze`` fault (:mod:`testbed.sim.faults`) stops a wheel's encoder
counting: it reports no motion of that wheel while the fault lasts.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Fault
from testbed.sensors.base import Reading, SensorSetup
from testbed.sim.faults import frozen_wheels
from testbed.sim.robot import Robot


class WheelEncoders:
    """The two wheel encoders of one robot, read every control tick."""

    name = "encoders"
    period = 1

    def __init__(self, robot: Robot, ticks_per_rev: float = 0.0,
                 radii: tuple[float, float] | None = None,
                 faults: tuple[Fault, ...] = ()) -> None:
        self.robot = robot
        self.faults = tuple(f for f in faults if f.kind == "encoder_freeze")
        self.ticks_per_rev = ticks_per_rev
        nominal = robot.nominal.wheel_radius
        left, right = radii if radii is not None else (nominal, nominal)
        self.radii = (float(left), float(right))  # [m]
        self._last = self.angles()

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        """None: the encoders drive the prediction; they are no measurement."""
        return {}

    def angles(self) -> tuple[float, float]:
        """The two wheel angles [rad] as the encoders count them."""
        left, right = self.robot.wheel_angles().tolist()
        if self.ticks_per_rev:
            step = 2.0 * math.pi / self.ticks_per_rev
            return math.floor(left / step) * step, math.floor(right / step) * step
        return left, right

    def distances(self, frozen: tuple[bool, bool] = (False, False)) -> NDArray[np.float64]:
        """``[ds_l, ds_r]``: distance [m] rolled by each wheel since the last read (none for
        a ``frozen`` encoder)."""
        angles = self.angles()
        (left, right), (last_l, last_r), (radius_l, radius_r) = angles, self._last, self.radii
        self._last = angles
        return np.array([0.0 if frozen[0] else (left - last_l) * radius_l,
                         0.0 if frozen[1] else (right - last_r) * radius_r])

    def read(self, t: float) -> Reading:
        frozen = frozen_wheels(self.faults, t) if self.faults else (False, False)
        return Reading(self.name, t, odometry=self.distances(frozen))


def encoders(setup: SensorSetup) -> WheelEncoders:
    """The robot's wheel encoders: its ``encoder_ticks_per_rev``, the radii the estimators know
    (a calibration's, else the drawing's) and the scenario's ``encoder_freeze`` faults."""
    scenario = setup.scenario
    radii = scenario.estimators.kinematics.radii(setup.robot.nominal.wheel_radius)
    return WheelEncoders(setup.robot, scenario.robot.encoder_ticks_per_rev, radii,
                         scenario.faults)
