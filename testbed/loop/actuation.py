"""The actuation and monitoring stage: wheel commands, the physics steps between control
ticks, the robot's faults (a stalled motor, a kidnap: :mod:`testbed.sim.faults`), and what only
the simulator knows: the true pose, contacts and tilt."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.core.errors import ConfigError
from testbed.core.geometry import yaw_from_quaternion
from testbed.sim.faults import kidnapped_pose, stalled_wheels
from testbed.sim.robot import tilt_angle
from testbed.sim.simulation import Simulation
from testbed.worlds.footprint import world_footprint

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TruthSample:
    """The simulator's truth at one control tick."""

    pose: Array  # (3,) [m, m, rad] the base frame (axle centre)
    pose_3d: Array  # (7,) x, y, z [m], qx, qy, qz, qw
    wheel_speeds: Array  # (2,) [m/s] measured rim speeds


@dataclass(frozen=True)
class Kidnap:
    """A kidnap as it happened: when, and the true pose before and after [m, m, rad]."""

    t: float  # [s]
    before: tuple[float, float, float]
    after: tuple[float, float, float]


class Actuation:
    """Drives the robot's motors, steps the physics, and watches the truth."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.robot = sim.robot
        self.solid = sim.scene.solid
        self.substeps = sim.scenario.rates.substeps
        self.collisions = 0  # times the robot came into contact with something solid
        self.people = sim.crowd.solid
        self.people_collisions = 0  # and with a person
        self.max_tilt = 0.0  # [rad]
        self._touching = False
        self._bumped = False
        faults = sim.scenario.faults
        self._stalls = tuple(f for f in faults if f.kind == "wheel_stall")
        self._kidnaps = sorted(((i, f) for i, f in enumerate(faults) if f.kind == "kidnap"),
                               key=lambda item: item[1].from_s)  # in the order they happen
        self.kidnaps: list[Kidnap] = []

    def monitor(self) -> TruthSample:
        """The truth now; counts a new contact with a wall, obstacle or pole as a collision, and
        one with a person apart."""
        position, orientation, up = self.robot.base_state()
        x, y, z = position
        sample = TruthSample(np.array([x, y, yaw_from_quaternion(orientation)]),
                             np.array([x, y, z, *orientation]), self.robot.wheel_speeds())
        touched = self.robot.touched()
        touching = not touched.isdisjoint(self.solid)
        self.collisions += int(touching and not self._touching)
        self._touching = touching
        bumped = not touched.isdisjoint(self.people)
        self.people_collisions += int(bumped and not self._bumped)
        self._bumped = bumped
        self.max_tilt = max(self.max_tilt, tilt_angle(up))
        return sample

    def drive(self, wheels: tuple[float, float]) -> tuple[float, float]:
        """Command the wheels' rim speeds [m/s]; returns them as commanded (clipped)."""
        return self.robot.command(*wheels)

    def advance(self, t: float) -> None:
        """Step the physics from the control tick at ``t`` [s] to the next, the robot's faults
        in force: a stalled motor; a kidnap due by ``t``, done first."""
        if self._stalls:
            self.robot.stalled = stalled_wheels(self._stalls, t)
        while self._kidnaps and self._kidnaps[0][1].from_s <= t + 1e-9:
            index, fault = self._kidnaps.pop(0)
            self._kidnap(index, fault.offset, t)
        self.sim.step(self.substeps)

    def _kidnap(self, index: int, offset: tuple[float, float, float], t: float) -> None:
        before = tuple(float(v) for v in self.robot.pose())
        after = kidnapped_pose((before[0], before[1], before[2]), offset)
        footprint = world_footprint(self.sim.scenario.world)
        radius = self.robot.actual.radius
        if float(footprint.clearance([after[:2]])[0]) < radius:
            raise ConfigError(self.sim.scenario.path, f"faults[{index}].offset",
                              f"the kidnap at {t:g} s would set the robot down at "
                              f"({after[0]:.3f}, {after[1]:.3f}) m, where it does not fit "
                              f"(an obstacle or the bounds are nearer than its radius, "
                              f"{radius:.3f} m)")
        self.robot.set_down(*after)
        self.kidnaps.append(Kidnap(t, (before[0], before[1], before[2]), after))

    @property
    def max_tilt_deg(self) -> float:
        return math.degrees(self.max_tilt)

    @property
    def physics_steps(self) -> int:
        return self.sim.steps
