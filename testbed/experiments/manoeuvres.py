"""Manoeuvres with odometry in the loop, as a lab drives a robot to measure its odometry: fixed
routes (straight runs, Borenstein and Feng's UMBmark square both ways) and turns on the spot.

The robot steers by its own dead reckoning and stops where that says it should; what the
manoeuvre measures is how far the truth is from it then, the way a lab measures a robot against
its marks on the floor. The convergence study (``benchmarks/convergence.py``) and the slip
tests are built on these.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from testbed.config.registry import DEAD_RECKONING, ESTIMATORS
from testbed.config.types import NOMINAL_KINEMATICS, ComponentSpec, Scenario
from testbed.loop.run import run_scenario
from testbed.models import wrap_angle
from testbed.sensors.encoders import WheelEncoders
from testbed.sim.simulation import Simulation


@dataclass(frozen=True)
class OdometryError:
    """Where dead reckoning ends up against the truth after a manoeuvre."""

    distance_m: float  # [m] driven (true)
    position_error_m: float  # [m] at the end
    heading_error_deg: float  # [deg] at the end, truth minus odometry
    collisions: int = 0  # times the robot touched something solid

    @property
    def drift_pct(self) -> float:
        """Position error per distance driven [%]; NaN for a manoeuvre that goes nowhere."""
        return 100.0 * self.position_error_m / self.distance_m if self.distance_m > 0.1 \
            else math.nan


def odometry_in_loop(scenario: Scenario, calibrated: bool = False) -> Scenario:
    """``scenario`` with dead reckoning (the shipped ``odometry``) alone running, in the loop,
    and starting at the true start, as a lab starts it on its marks; with the nominal robot's
    kinematics and no lidar bias correction, whatever the scenario's calibration: the robot as
    it is before it is calibrated. ``calibrated``: with the kinematics of the scenario's
    calibration instead (its effective wheel radii and wheel base, measured on the dry floor),
    so that what is left is the slip, not the geometry."""
    found = ESTIMATORS.resolve(DEAD_RECKONING, None, scenario.path.parent)
    spec = ComponentSpec(DEAD_RECKONING, found.factory, None, found.source)
    kinematics = scenario.estimators.kinematics if calibrated else NOMINAL_KINEMATICS
    return dataclasses.replace(scenario, estimators=dataclasses.replace(
        scenario.estimators, run=(spec,), in_loop=DEAD_RECKONING, initial="truth",
        kinematics=kinematics, range_bias=0.0, bearing_bias=0.0))


def without_friction_zones(scenario: Scenario) -> Scenario:
    """``scenario`` with its world's friction zones dried: the floor's friction everywhere."""
    return dataclasses.replace(scenario, world=dataclasses.replace(scenario.world, zones=()))


def with_physics_rate(scenario: Scenario, physics_hz: int,
                      solver_iterations: int | None = None) -> Scenario:
    """``scenario`` at another physics rate (and solver iteration count)."""
    rates = dataclasses.replace(scenario.rates, physics_hz=physics_hz,
                                solver_iterations=solver_iterations
                                or scenario.rates.solver_iterations)
    if rates.physics_hz % rates.control_hz:
        raise ValueError(f"control_hz {rates.control_hz} does not divide {physics_hz}")
    return dataclasses.replace(scenario, rates=rates)


def route_error(scenario: Scenario, seed: int) -> OdometryError:
    """Drive the scenario's route (fixed or planned) and compare its odometry with the truth
    at the end. The scenario runs as it is: pass :func:`odometry_in_loop` of it to steer by
    dead reckoning."""
    result = run_scenario(scenario, seed=seed)
    odometry = result.estimates[DEAD_RECKONING][-1]
    truth = result.truth[-1]
    return OdometryError(
        distance_m=result.summary.distance_m,
        position_error_m=float(math.hypot(*(odometry[:2] - truth[:2]))),
        heading_error_deg=math.degrees(float(wrap_angle(truth[2] - odometry[2]))),
        collisions=result.summary.collisions)


def spin_error(scenario: Scenario, seed: int, turns: float = 10.0) -> OdometryError:
    """Turn on the spot at the scenario's start, anticlockwise, until dead reckoning says the
    robot has turned ``turns`` times, within the controller's turn rate and turn acceleration
    (``[controller]``); then compare the true turn with it."""
    params = scenario.controller.spec.params
    max_rate = math.radians(getattr(params, "max_turn_rate_deg_s", 79.5))
    max_accel = math.radians(getattr(params, "max_turn_accel_deg_s2", 720.0))
    dt = 1.0 / scenario.rates.control_hz
    with Simulation(scenario, seed) as sim:
        robot = sim.robot
        encoders = WheelEncoders(robot, scenario.robot.encoder_ticks_per_rev)
        base = robot.nominal.wheel_base
        goal = 2.0 * math.pi * turns
        believed, true_turn, w = 0.0, 0.0, 0.0
        last_yaw = robot.pose()[2]
        start = robot.pose()[:2]
        rest = 0
        while rest < round(0.5 / dt):  # half a second at rest after the last turn
            ds_l, ds_r = encoders.distances()
            believed += (ds_r - ds_l) / base
            yaw = robot.pose()[2]
            true_turn += float(wrap_angle(yaw - last_yaw))
            last_yaw = yaw
            left = goal - believed
            # the fastest turn rate that can still stop on the goal angle
            w_goal = min(max_rate, math.sqrt(2.0 * max_accel * left)) if left > 0 else 0.0
            w += max(-max_accel * dt, min(max_accel * dt, w_goal - w))
            rest = rest + 1 if w == 0.0 else 0
            robot.command(-0.5 * w * base, 0.5 * w * base)
            sim.step(scenario.rates.substeps)
        end = robot.pose()[:2]
    return OdometryError(distance_m=0.0,
                         position_error_m=float(math.hypot(*(end - start))),
                         heading_error_deg=math.degrees(true_turn - believed))
