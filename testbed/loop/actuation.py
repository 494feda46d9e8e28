"""The actuation and monitoring stage: wheel commands, the physics steps between control
ticks, and what only the simulator knows: the true pose, contacts and tilt."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.geometry import yaw_from_quaternion
from testbed.robot import tilt_angle
from testbed.sim import Simulation

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TruthSample:
    """The simulator's truth at one control tick."""

    pose: Array  # (3,) [m, m, rad] the base frame (axle centre)
    pose_3d: Array  # (7,) x, y, z [m], qx, qy, qz, qw
    wheel_speeds: Array  # (2,) [m/s] measured rim speeds


class Actuation:
    """Drives the robot's motors, steps the physics, and watches the truth."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.robot = sim.robot
        self.solid = sim.scene.solid
        self.substeps = sim.scenario.rates.substeps
        self.collisions = 0  # times the robot came into contact with something solid
        self.max_tilt = 0.0  # [rad]
        self._touching = False

    def monitor(self) -> TruthSample:
        """The truth now; counts a new contact with a wall, obstacle or pole as a collision."""
        position, orientation, up = self.robot.base_state()
        x, y, z = position
        sample = TruthSample(np.array([x, y, yaw_from_quaternion(orientation)]),
                             np.array([x, y, z, *orientation]), self.robot.wheel_speeds())
        touching = self.robot.touching(self.solid)
        self.collisions += int(touching and not self._touching)
        self._touching = touching
        self.max_tilt = max(self.max_tilt, tilt_angle(up))
        return sample

    def drive(self, wheels: tuple[float, float]) -> tuple[float, float]:
        """Command the wheels' rim speeds [m/s]; returns them as commanded (clipped)."""
        return self.robot.command(*wheels)

    def advance(self) -> None:
        """Step the physics to the next control tick."""
        self.sim.step(self.substeps)

    @property
    def max_tilt_deg(self) -> float:
        return math.degrees(self.max_tilt)

    @property
    def physics_steps(self) -> int:
        return self.sim.steps
