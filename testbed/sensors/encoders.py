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


def counted_angles(angles: NDArray[np.float64], ticks_per_rev: float) -> tuple[float, float]:
    """The two wheel joints' ``angles`` [rad] as encoders of ``ticks_per_rev`` counts a
    revolution count them: down to a whole count (0: not quantised)."""
    left, right = np.asarray(angles, dtype=float).tolist()
    if ticks_per_rev:
        step = 2.0 * math.pi / ticks_per_rev
        return math.floor(left / step) * step, math.floor(right / step) * step
    return left, right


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
        self._counted = self.angles()  # [rad] what each encoder's count stands at, as an angle
        self._slipped = (0.0, 0.0)  # [rad] how far each joint turned while its encoder froze

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        """None: the encoders drive the prediction; they are no measurement."""
        return {}

    def angles(self) -> tuple[float, float]:
        """The two wheel angles [rad] as the encoders count them."""
        return counted_angles(self.robot.wheel_angles(), self.ticks_per_rev)

    def distances(self, frozen: tuple[bool, bool] = (False, False)) -> NDArray[np.float64]:
        """``[ds_l, ds_r]``: distance [m] rolled by each wheel since the last read (none for
        a ``frozen`` encoder), the difference of its counts: the joint's angle less what it
        turned while its encoder was frozen."""
        angles = self.angles()
        counted = []
        for wheel in (0, 1):
            if frozen[wheel]:  # the count stands; the joint's turning is not counted
                counted.append(self._counted[wheel])
            else:  # exactly the joint's angle, unless the encoder ever froze
                counted.append(angles[wheel] - self._slipped[wheel])
        self._slipped = (angles[0] - counted[0], angles[1] - counted[1])
        (left, right), (last_l, last_r) = counted, self._counted
        self._counted = (counted[0], counted[1])
        return np.array([(left - last_l) * self.radii[0], (right - last_r) * self.radii[1]])

    def read(self, t: float) -> Reading:
        """The distances since the last read, and (``raw``) the counts as angles [rad]:
        what a ROS driver publishes as the wheel joints' positions."""
        frozen = frozen_wheels(self.faults, t) if self.faults else (False, False)
        ds = self.distances(frozen)
        return Reading(self.name, t, odometry=ds, raw=np.array(self._counted))


def encoders(setup: SensorSetup) -> WheelEncoders:
    """The robot's wheel encoders: its ``encoder_ticks_per_rev``, the radii the estimators know
    (a calibration's, else the drawing's) and the scenario's ``encoder_freeze`` faults."""
    scenario = setup.scenario
    radii = scenario.estimators.kinematics.radii(setup.robot.nominal.wheel_radius)
    return WheelEncoders(setup.robot, scenario.robot.encoder_ticks_per_rev, radii,
                         scenario.faults)
