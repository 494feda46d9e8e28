"""``run_scenario``: one closed-loop run of a scenario, the library call behind ``testbed run``.

Per control tick ``k`` (time ``t_k = k / control_hz``): read the wheel encoders (the motion
since ``t_{k-1}``) and predict every estimator; on a lidar tick, scan and update every
estimator with the same observations; record the truth and every estimate at ``t_k``; let the
controller choose wheel speeds from the in-loop estimator's estimate; step the physics to
``t_{k+1}``. The run ends when the robot is at rest at the goal or the time limit is reached.
Every estimator sees the identical sensor stream; each one's CPU time is measured around its
own calls.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.control import WaypointFollower
from testbed.cspace import ConfigurationSpace
from testbed.errors import ConfigError
from testbed.estimators import build_estimators
from testbed.estimators.adapt import FuzzyAdaptation
from testbed.estimators.ukf import UKF
from testbed.lidar import Observations, Scan
from testbed.metrics import error_summary, nees, path_length
from testbed.planning import Plan, plan_seed
from testbed.planning import plan as plan_path
from testbed.robot import planar_pose
from testbed.scenario import Scenario
from testbed.sim import Simulation

Progress = Callable[[float, float], None]  # (sim time, time limit) [s]


@dataclass(frozen=True)
class ScanRecord:
    t: float  # [s]
    scan: Scan
    observations: Observations  # as the estimators receive them (noise added)


@dataclass
class AdaptationTrace:
    """An adaptive filter's R over its updates; for the FAUKF also DOM and alpha."""

    times: list[float] = field(default_factory=list)
    r_trace: list[float] = field(default_factory=list)
    dom: list[float] = field(default_factory=list)
    alpha: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class PlanRecord:
    t: float  # [s] sim time at which the plan was made
    plan: Plan


@dataclass
class RunResult:
    """Everything one run produced: per-tick trajectories, the scans and the summary."""

    scenario: Scenario
    seed: int
    times: NDArray[np.float64]  # (k,) [s] the control ticks
    truth: NDArray[np.float64]  # (k, 3) true poses
    truth_z: NDArray[np.float64]  # (k, 7) true 3-D base pose: x, y, z, qx, qy, qz, qw
    estimates: dict[str, NDArray[np.float64]]  # name -> (k, 3)
    covariances: dict[str, NDArray[np.float64]]  # name -> (k, 3, 3)
    adaptation: dict[str, AdaptationTrace]  # adaptive filters only
    encoders: NDArray[np.float64]  # (k, 2) [m] ds_l, ds_r read at each tick (0 at t_0)
    wheel_commands: NDArray[np.float64]  # (k, 2) [m/s] rim speeds commanded at each tick
    wheel_speeds: NDArray[np.float64]  # (k, 2) [m/s] rim speeds measured at each tick
    scans: list[ScanRecord]
    targets: NDArray[np.float64]  # (k, 2) [m] the point the controller steered for at each tick
    plans: list[PlanRecord]  # the first plan and every replan; empty for a fixed route
    cspace: ConfigurationSpace | None  # what the plans were made in
    summary: dict[str, Any] = field(default_factory=dict)


def configuration_space(scenario: Scenario, robot_radius: float) -> ConfigurationSpace:
    """The world's footprint inflated by the robot's radius and the planner's margin."""
    return ConfigurationSpace(scenario.world.footprint(),
                              robot_radius + scenario.planner.margin)


def initial_plan(scenario: Scenario, cspace: ConfigurationSpace, seed: int) -> Plan:
    """Plan from the scenario's start to its goal, or say in one line why that cannot be."""
    for key, xy in (("start", scenario.start[:2]), ("goal", scenario.goal)):
        spare = cspace.clearance_at(*xy)
        if not cspace.is_free(*xy):
            raise ConfigError(scenario.path, key, f"{[round(v, 4) for v in xy]} is too close to "
                              f"an obstacle or the edge for the robot: clearance {spare:.3f} m, "
                              f"needs more than {cspace.inflation + cspace.margin:.3f} m (the "
                              f"robot's radius plus planner.margin_m)")
    if not cspace.connected(scenario.start[:2], scenario.goal):
        raise ConfigError(scenario.path, "goal", "cannot be reached from the start: no free "
                          "passage wide enough for the robot joins them")
    plan = plan_path(cspace, scenario.start[:2], scenario.goal, scenario.planner,
                     plan_seed(seed, 0))
    if not plan.exact:
        raise ConfigError(scenario.path, "planner.iterations", f"{scenario.planner.name} found "
                          f"no path to the goal in {scenario.planner.iterations} iterations")
    return plan


def run_scenario(scenario: Scenario, seed: int | None = None,
                 progress: Progress | None = None) -> RunResult:
    """Run ``scenario`` headless with ``seed`` (default: the scenario's) and return the result."""
    seed = scenario.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    rates = scenario.rates
    dt = 1.0 / rates.control_hz
    wall_start = time.perf_counter()
    landmark_xy = {m.id: m.position for m in scenario.world.landmarks}
    with Simulation(scenario) as sim:
        robot = sim.robot
        wheel_base = robot.geometry.wheel_base
        estimators = build_estimators(scenario.estimators, np.array(scenario.start), wheel_base,
                                      dt)
        in_loop = next(e for e in estimators if e.name == scenario.estimators.in_loop)
        cpu = {e.name: 0.0 for e in estimators}
        adaptive = {e.name: AdaptationTrace() for e in estimators
                    if isinstance(e, UKF) and e.adaptation is not None}
        cspace: ConfigurationSpace | None = None
        plans: list[PlanRecord] = []
        if scenario.waypoints:
            route = scenario.route
        else:
            cspace = configuration_space(scenario, robot.geometry.radius)
            plans.append(PlanRecord(0.0, initial_plan(scenario, cspace, seed)))
            route = tuple(map(tuple, plans[0].plan.path[1:]))
        controller = WaypointFollower(route, scenario.start[:2], scenario.controller,
                                      wheel_base, dt)
        targets: list[NDArray[np.float64]] = []
        replan = scenario.replan
        best_to_goal, best_at, arrived_at = np.inf, 0.0, None
        solid = sim.scene.solid
        times: list[float] = []
        truth: list[NDArray[np.float64]] = []
        truth_3d: list[NDArray[np.float64]] = []
        estimates: dict[str, list[NDArray[np.float64]]] = {e.name: [] for e in estimators}
        covariances: dict[str, list[NDArray[np.float64]]] = {e.name: [] for e in estimators}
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
                observed = seen.with_noise(noise.range_sigma, noise.bearing_sigma, rng)
                scans.append(ScanRecord(t, scan, observed))
                z = np.column_stack([observed.ranges, observed.bearings])
                at = np.array([landmark_xy[int(i)] for i in observed.ids]).reshape(-1, 2)
                for estimator in estimators:
                    began = time.process_time()
                    estimator.update(z, at)
                    cpu[estimator.name] += time.process_time() - began
                    if estimator.name in adaptive and len(z):
                        _trace(adaptive[estimator.name], t, estimator)
            position, orientation = robot.pose_3d()
            times.append(t)
            truth.append(planar_pose(position, orientation))
            truth_3d.append(np.concatenate([position, orientation]))
            for estimator in estimators:
                estimates[estimator.name].append(estimator.x.copy())
                covariances[estimator.name].append(estimator.P.copy())
            encoders.append(u)
            speeds.append(robot.wheel_speeds())
            now_touching = robot.touching(solid)
            collisions += int(now_touching and not touching)
            touching = now_touching
            max_tilt = max(max_tilt, robot.tilt())
            if progress is not None:
                progress(t, scenario.duration_s)
            if controller.arrived and arrived_at is None:
                arrived_at = t
            if controller.stopped or k == ticks:
                commands.append((0.0, 0.0))
                targets.append(controller.aim.copy())
                break
            if cspace is not None and not controller.arrived and len(plans) <= replan.max_replans:
                to_goal = float(np.hypot(*(in_loop.x[:2] - np.asarray(scenario.goal))))
                if to_goal < best_to_goal - 0.05:
                    best_to_goal, best_at = to_goal, t
                strayed = controller.distance_to_route(in_loop.x[:2]) > replan.stray
                stalled = t - best_at > replan.stall_s
                here = (float(in_loop.x[0]), float(in_loop.x[1]))
                if (strayed or stalled) and cspace.is_free(*here):
                    fresh = plan_path(cspace, here, scenario.goal, scenario.planner,
                                      plan_seed(seed, len(plans)))
                    if fresh.exact:
                        plans.append(PlanRecord(t, fresh))
                        controller.replace_route(tuple(map(tuple, fresh.path[1:])), here)
                    best_to_goal, best_at = to_goal, t
            commands.append(robot.command(*controller.step(in_loop.x)))
            targets.append(controller.aim.copy())
            sim.step(rates.substeps)
        steps = sim.steps
    wall_s = time.perf_counter() - wall_start
    result = RunResult(
        scenario=scenario, seed=seed, times=np.array(times), truth=np.array(truth),
        truth_z=np.array(truth_3d),
        estimates={name: np.array(rows) for name, rows in estimates.items()},
        covariances={name: np.array(rows) for name, rows in covariances.items()},
        adaptation=adaptive, encoders=np.array(encoders), wheel_commands=np.array(commands),
        wheel_speeds=np.array(speeds), scans=scans, targets=np.array(targets).reshape(-1, 2),
        plans=plans, cspace=cspace)
    result.summary = _summary(result, wall_s, steps, collisions, max_tilt, controller.arrived,
                              in_loop.name, cpu, {e.name: e for e in estimators})
    first = plans[0].plan if plans else None
    result.summary.update({
        "time_to_goal_s": arrived_at,
        "planner": first.planner if first else None,
        "path_length_m": first.length if first else path_length(np.array(
            [scenario.start[:2], *scenario.route])),
        "path_length_raw_m": first.raw_length if first else None,
        "planning_s": float(sum(r.plan.planning_s for r in plans)),
        "replans": max(len(plans) - 1, 0),
        "min_clearance_m": float(np.min(scenario.world.footprint().distance(result.truth[:, :2]))),
    })
    return result


def _trace(trace: AdaptationTrace, t: float, estimator: UKF) -> None:
    trace.times.append(t)
    trace.r_trace.append(float(np.trace(estimator.R)))
    if isinstance(estimator.adaptation, FuzzyAdaptation):
        trace.dom.append(estimator.adaptation.dom)
        trace.alpha.append(estimator.adaptation.alpha)


def _summary(result: RunResult, wall_s: float, steps: int, collisions: int, max_tilt: float,
             arrived: bool, in_loop: str, cpu: dict[str, float],
             estimators: dict[str, Any]) -> dict[str, Any]:
    scenario = result.scenario
    final_distance = float(np.hypot(*(result.truth[-1, :2] - np.asarray(scenario.goal))))
    seen_at = [s.t for s in result.scans if len(s.observations)]
    gaps = np.diff([0.0, *seen_at, result.times[-1]]) if result.scans else np.array([0.0])
    rows: dict[str, Any] = {}
    for name, estimate in result.estimates.items():
        P = result.covariances[name]
        row: dict[str, Any] = {**error_summary(result.truth, estimate), "cpu_s": cpu[name],
                               "nees_mean": float(np.mean(nees(result.truth, estimate, P, 2))),
                               "nees3_mean": float(np.mean(nees(result.truth, estimate, P, 3))),
                               "updates": estimators[name].updates,
                               "rejected": estimators[name].rejected}
        if name in result.adaptation:
            trace = result.adaptation[name].r_trace or [float(np.trace(estimators[name].R))]
            row["r_trace_final"] = trace[-1]
            row["r_trace_mean"] = float(np.mean(trace))
        rows[name] = row
    return {
        "scenario": scenario.name,
        "world": scenario.world.name,
        "seed": result.seed,
        "sim_s": float(result.times[-1]),
        "wall_s": wall_s,
        "physics_steps": steps,
        "distance_m": path_length(result.truth),
        "goal_reached": bool(arrived and final_distance <= scenario.controller.goal_tolerance),
        "goal_distance_m": final_distance,
        "collisions": collisions,
        "max_tilt_deg": math.degrees(max_tilt),
        "estimator_in_loop": in_loop,
        "lidar": {
            "scans": len(result.scans),
            "observations": int(sum(len(s.observations) for s in result.scans)),
            "scans_with_landmark": len(seen_at),
            "longest_blind_s": float(np.max(gaps)),
        },
        "estimators": rows,
    }
