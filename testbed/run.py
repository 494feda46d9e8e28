"""``run_scenario``: one closed-loop run of a scenario, the library call behind ``testbed run``.

The estimators start at one draw from P0 around the true start. Per control tick ``k`` (time
``t_k = k / control_hz``): read the sensors that are due (the wheel encoders every tick: the
motion since ``t_{k-1}``; the lidar at its rate); predict every
estimator with the wheel distances and update every one with the same measurements; record
the truth and every estimate at ``t_k``; let the controller choose wheel speeds from the
in-loop estimator's estimate, replanning first if the policy says so; step the physics to
``t_{k+1}``. The run ends when the robot is at rest at the goal or the time limit is reached.
The stages are :mod:`testbed.loop`'s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from testbed.config import Scenario
from testbed.loop.actuation import Actuation
from testbed.loop.estimation import Estimation, build_estimators, initial_estimate
from testbed.loop.navigation import Navigation
from testbed.loop.sensing import Sensing, sensors_for
from testbed.loop.trace import RunResult, Trace
from testbed.sim import Simulation

__all__ = ["Progress", "RunResult", "run_scenario"]

Progress = Callable[[float, float], None]  # (sim time, time limit) [s]


def run_scenario(scenario: Scenario, seed: int | None = None,
                 progress: Progress | None = None, steer_by_truth: bool = False) -> RunResult:
    """Run ``scenario`` headless with ``seed`` (default: the scenario's) and return the result.

    With ``steer_by_truth`` the controller and the replanning follow the true pose, as in a
    lab with motion capture (``testbed calibrate``); the estimators still run beside it."""
    seed = scenario.seed if seed is None else seed
    dt = 1.0 / scenario.rates.control_hz
    ticks = math.floor(scenario.duration_s * scenario.rates.control_hz + 1e-9)
    began = time.perf_counter()
    with Simulation(scenario, seed) as sim:
        geometry = sim.robot.nominal  # the robot's software knows its drawing
        sensing = Sensing(sensors_for(scenario, sim, seed))
        x0 = initial_estimate(scenario.estimators, np.array(scenario.start), seed)
        wheel_base = scenario.estimators.kinematics.base(geometry.wheel_base)
        estimation = Estimation(build_estimators(scenario.estimators, x0, wheel_base, dt,
                                                 sensing.noise, seed, scenario.path,
                                                 scenario.friction_at),
                                scenario.estimators.in_loop)
        navigation = Navigation(scenario, geometry.radius, geometry.wheel_base, dt, seed)
        actuation = Actuation(sim)
        trace = Trace(scenario, seed, ticks + 1, estimation.estimators)
        for k in range(ticks + 1):
            t = k * dt
            readings = sensing.read(k, t)
            estimation.process(k, readings)
            truth = actuation.monitor()
            trace.record(t, readings, truth, estimation)
            if progress is not None:
                progress(t, scenario.duration_s)
            if navigation.finished(t) or k == ticks:
                trace.command((0.0, 0.0), navigation.target)
                break
            wheels = navigation.step(t, truth.pose if steer_by_truth else estimation.in_loop.x)
            trace.command(actuation.drive(wheels), navigation.target)
            actuation.advance()
        return trace.result(estimation, navigation, actuation, time.perf_counter() - began)
