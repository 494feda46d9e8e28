"""The tyres' slip measured as a vehicle engineer measures it: a straight launch at a fixed
acceleration on a uniform floor, the slip ratio against the force the floor gives per unit of
load.

The measurement uses the simulator's truth only (each wheel's centre velocity, its spin, the
contact's normal forces and the robot's mass), never the tyre model's own numbers, so that it
checks the model rather than repeats it: ``benchmarks/slip.py`` prints it beside the brush
model's analytic curve (:func:`testbed.sim.tyre.slip_of_force`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from testbed.config.types import Scenario
from testbed.sim.physics import pybullet
from testbed.sim.simulation import Simulation
from testbed.sim.tyre import slip_of_force

SHARES = (0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 0.97)  # of the most the robot can accelerate
PAST_LIMIT = 1.5  # times mu g: a launch that slides
SETTLE_S = 0.1  # [s] of the launch left out: over three motor time constants, the lag's transient
MIN_SPEED_M_S = 0.1  # [m/s] below this the slip ratio is a ratio of small numbers


@dataclass(frozen=True)
class Launch:
    """What one launch measured, over its steady part."""

    acceleration_m_s2: float  # the robot's measured acceleration
    force_per_load: float  # the floor's drive force over the wheels' load, F / N
    friction: float  # the floor's friction coefficient, mu (the tyres' nominal times the floor's)
    slip_ratio: float  # (rim speed - ground speed) / ground speed, both wheels, mean

    @property
    def share_of_limit(self) -> float:
        """F / (mu N): how much of the friction the launch uses."""
        return self.force_per_load / self.friction


def on_uniform_floor(scenario: Scenario, floor_friction: float) -> Scenario:
    """The scenario with its world's floor one friction everywhere, ``floor_friction``."""
    world = dataclasses.replace(scenario.world, floor_friction=floor_friction, zones=())
    return dataclasses.replace(scenario, world=world)


def launch(scenario: Scenario, acceleration_m_s2: float, top_speed_m_s: float = 1.45,
           distance_m: float = 3.0) -> Launch:
    """Launch the scenario's robot straight from rest, its rim speed commanded up at
    ``acceleration_m_s2`` until ``top_speed_m_s``, or the speed that takes it ``distance_m``
    (a gentle launch ends before the lab's far wall), and measure the slip over the ramp.

    Measured at each physics step, once ``SETTLE_S`` has passed and the wheels' centres move
    faster than ``MIN_SPEED_M_S``: each wheel's slip ratio ``(omega R - v) / v`` with ``v`` its
    centre's speed along its heading, ``omega`` its spin and ``R`` its radius; the wheels' load,
    the normal force of their contacts with the floor. The drive force is the robot's mass times
    its acceleration, the slope of a line fitted to the axle's speed, plus the casters' rolling
    resistance times their load: nothing else acts along the floor."""
    if not acceleration_m_s2 > 0.0:
        raise ValueError(f"acceleration must be positive, not {acceleration_m_s2}")
    p = pybullet()
    hz = scenario.rates.physics_hz
    dt = 1.0 / hz
    top_speed_m_s = min(top_speed_m_s, math.sqrt(2.0 * acceleration_m_s2 * distance_m))
    steps = math.ceil((top_speed_m_s / acceleration_m_s2 + 0.05) * hz)
    times, speeds, slips, loads, caster_loads = [], [], [], [], []
    with Simulation(scenario, 0) as sim:
        robot, client, floor = sim.robot, sim.client, sim.scene.floor
        radii = robot.actual.wheel_radii
        wheels = list(robot.wheels)
        for k in range(steps):
            rim = min(acceleration_m_s2 * (k + 1) * dt, top_speed_m_s)
            robot.command(rim, rim)
            sim.step(1)
            t = (k + 1) * dt
            states = p.getLinkStates(robot.body, wheels, computeLinkVelocity=1,
                                     computeForwardKinematics=1, physicsClientId=client)
            joints = p.getJointStates(robot.body, wheels, physicsClientId=client)
            heading = robot.pose()[2]
            forward = (math.cos(heading), math.sin(heading))
            centre = [s[6][0] * forward[0] + s[6][1] * forward[1] for s in states]
            spin = [j[1] for j in joints]  # straight: a joint's speed is the wheel's spin
            if t < SETTLE_S or min(centre) < MIN_SPEED_M_S or rim >= top_speed_m_s:
                continue
            times.append(t)
            speeds.append(0.5 * (centre[0] + centre[1]))
            slips.append(float(np.mean([(w * r - v) / v
                                        for w, r, v in zip(spin, radii, centre, strict=True)])))
            contacts = p.getContactPoints(bodyA=robot.body, bodyB=floor,
                                          physicsClientId=client)
            loads.append(sum(c[9] for c in contacts if c[3] in robot.wheels))
            caster_loads.append(sum(c[9] for c in contacts if c[3] not in robot.wheels))
        mass = robot.actual.mass
        friction = scenario.robot.wheel_friction * scenario.world.floor_friction
    if len(times) < 3:
        raise ValueError(f"a launch at {acceleration_m_s2} m/s^2 has no steady part to measure")
    slope = float(np.polyfit(times, speeds, 1)[0])
    drive = mass * slope + scenario.robot.caster_rolling_resistance * float(np.mean(caster_loads))
    return Launch(acceleration_m_s2=slope, force_per_load=drive / float(np.mean(loads)),
                  friction=friction, slip_ratio=float(np.mean(slips)))


def slip_curve(scenario: Scenario, floor_friction: float,
               shares: tuple[float, ...] = SHARES) -> tuple[list[Launch], Launch]:
    """Launches on a uniform floor of ``floor_friction``: first one past its limit, which
    measures the most the robot can accelerate there (the rear caster takes load as it does),
    then one at each share of that. Each launch's rim acceleration is the share times that
    most, times one plus the brush model's slip at the share: the rim speeds up faster than
    the robot by the slip. Returns the launches and the sliding one."""
    floor = on_uniform_floor(scenario, floor_friction)
    sliding = launch(floor, PAST_LIMIT * floor_friction * 9.81)
    stiffness = scenario.robot.tyre.longitudinal
    launches = [launch(floor, share * sliding.acceleration_m_s2
                       * (1.0 + slip_of_force(share, stiffness, sliding.friction)))
                for share in shares]
    return launches, sliding
