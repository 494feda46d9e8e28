"""``run_scenario``: one closed-loop run of a scenario, the library call behind ``testbed run``.

Per control tick ``k`` (time ``t_k = k / control_hz``): read the wheel encoders (the motion
since ``t_{k-1}``) and predict every estimator; on a lidar tick, scan; record the truth and
every estimate at ``t_k``; let the controller choose wheel speeds from the in-loop estimate;
step the physics to ``t_{k+1}``. The run ends when the robot is at rest at the goal or the
time limit is reached.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import models
from testbed.control import WaypointFollower
from testbed.estimators.odometry import Odometry
from testbed.lidar import Observations, Scan
from testbed.metrics import error_summary, path_length
from testbed.scenario import Scenario
from testbed.sim import Simulation

Progress = Callable[[float, float], None]  # (sim time, time limit) [s]


@dataclass(frozen=True)
class ScanRecord:
    t: float  # [s]
    scan: Scan
    observations: Observations  # as the estimators receive them (noise added)


@dataclass
class RunResult:
    """Everything one run produced: per-tick trajectories, the scans and the summary."""

    scenario: Scenario
    seed: int
    times: NDArray[np.float64]  # (k,) [s] the control ticks
    truth: NDArray[np.float64]  # (k, 3) true poses
    truth_z: NDArray[np.float64]  # (k, 7) true 3-D base pose: x, y, z, qx, qy, qz, qw
    estimates: dict[str, NDArray[np.float64]]  # name -> (k, 3)
    encoders: NDArray[np.float64]  # (k, 2) [m] ds_l, ds_r read at each tick (0 at t_0)
    wheel_commands: NDArray[np.float64]  # (k, 2) [m/s] rim speeds commanded at each tick
    wheel_speeds: NDArray[np.float64]  # (k, 2) [m/s] rim speeds measured at each tick
    scans: list[ScanRecord]
    summary: dict[str, Any] = field(default_factory=dict)


def run_scenario(scenario: Scenario, seed: int | None = None,
                 progress: Progress | None = None) -> RunResult:
    """Run ``scenario`` headless with ``seed`` (default: the scenario's) and return the result."""
    seed = scenario.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    rates = scenario.rates
    dt = 1.0 / rates.control_hz
    wall_start = time.perf_counter()
    with Simulation(scenario) as sim:
        robot = sim.robot
        wheel_base = robot.geometry.wheel_base
        estimators = [Odometry(np.array(scenario.start), wheel_base, models.motion)]
        cpu = {e.name: 0.0 for e in estimators}
        controller = WaypointFollower(scenario.route, scenario.start[:2], scenario.controller,
                                      wheel_base, dt)
        solid = sim.scene.solid
        times: list[float] = []
        truth: list[NDArray[np.float64]] = []
        truth_3d: list[NDArray[np.float64]] = []
        estimates: dict[str, list[NDArray[np.float64]]] = {e.name: [] for e in estimators}
        encoders: list[NDArray[np.float64]] = []
        commands: list[tuple[float, float]] = []
        speeds: list[NDArray[np.float64]] = []
        scans: list[ScanRecord] = []
        collisions, touching, max_tilt = 0, False, 0.0
        ticks = math.floor(scenario.duration_s * rates.control_hz + 1e-9)
        for k in range(ticks + 1):
            t = k * dt
            u = robot.read_encoders()
            if k > 0:
                for estimator in estimators:
                    began = time.process_time()
                    estimator.predict(u)
                    cpu[estimator.name] += time.process_time() - began
            if k % rates.ticks_per_scan == 0:
                scan, seen = sim.lidar.scan()
                noise = scenario.lidar.noise_at(t)
                scans.append(ScanRecord(t, scan, seen.with_noise(noise.range_sigma,
                                                                 noise.bearing_sigma, rng)))
            position, orientation = robot.pose_3d()
            times.append(t)
            truth.append(robot.pose())
            truth_3d.append(np.concatenate([position, orientation]))
            for estimator in estimators:
                estimates[estimator.name].append(estimator.x.copy())
            encoders.append(u)
            speeds.append(robot.wheel_speeds())
            now_touching = robot.touching(solid)
            collisions += int(now_touching and not touching)
            touching = now_touching
            max_tilt = max(max_tilt, robot.tilt())
            if progress is not None:
                progress(t, scenario.duration_s)
            if controller.stopped or k == ticks:
                commands.append((0.0, 0.0))
                break
            commands.append(robot.command(*controller.step(estimators[0].x)))
            sim.step(rates.substeps)
        steps = sim.steps
    wall_s = time.perf_counter() - wall_start
    result = RunResult(
        scenario=scenario, seed=seed, times=np.array(times), truth=np.array(truth),
        truth_z=np.array(truth_3d),
        estimates={name: np.array(rows) for name, rows in estimates.items()},
        encoders=np.array(encoders), wheel_commands=np.array(commands),
        wheel_speeds=np.array(speeds), scans=scans)
    final_distance = float(np.hypot(*(result.truth[-1, :2] - np.asarray(scenario.goal))))
    seen_at = [s.t for s in scans if len(s.observations)]
    gaps = np.diff([0.0, *seen_at, result.times[-1]]) if scans else np.array([0.0])
    result.summary = {
        "scenario": scenario.name,
        "world": scenario.world.name,
        "seed": seed,
        "sim_s": float(result.times[-1]),
        "wall_s": wall_s,
        "physics_steps": steps,
        "distance_m": path_length(result.truth),
        "goal_reached": bool(controller.arrived
                             and final_distance <= scenario.controller.goal_tolerance),
        "goal_distance_m": final_distance,
        "collisions": collisions,
        "max_tilt_deg": math.degrees(max_tilt),
        "estimator_in_loop": estimators[0].name,
        "lidar": {
            "scans": len(scans),
            "observations": int(sum(len(s.observations) for s in scans)),
            "scans_with_landmark": len(seen_at),
            "longest_blind_s": float(np.max(gaps)),
        },
        "estimators": {name: {**error_summary(result.truth, est), "cpu_s": cpu[name]}
                       for name, est in result.estimates.items()},
    }
    return result
