"""The trace of a run: each control tick's rows, gathered into the :class:`RunResult`, whose
:class:`~testbed.evaluation.summary.RunSummary` is built here and nowhere else."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol, TypedDict

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import WHEELS, Scenario, World
from testbed.core import palette
from testbed.core.geometry import path_length
from testbed.evaluation.metrics import (
    error_before,
    error_summary,
    nees,
    nis_consistency,
    path_curvature,
    path_jerk,
    recovery_time,
    rpe_rmse,
)
from testbed.evaluation.summary import (
    AssociationSummary,
    DiagnosticSummary,
    EstimatorSummary,
    FaultSummary,
    LidarSummary,
    PerceptionSummary,
    RelocalisationSummary,
    RobotProperties,
    RobotSummary,
    RunSummary,
)
from testbed.loop.actuation import Actuation, Kidnap, TruthSample
from testbed.loop.estimation import (
    DiagnosticSeries,
    Estimation,
    Pairing,
    Relocalisation,
    diagnostics_of,
)
from testbed.loop.navigation import Navigation, PlanRecord
from testbed.planning.cspace import ConfigurationSpace
from testbed.planning.visibility import shortest_route
from testbed.sensors.base import Reading
from testbed.sensors.lidar import ScanRecord
from testbed.sim.people import Crowd, Walk
from testbed.sim.robot import Robot, RobotGeometry
from testbed.worlds.footprint import world_footprint

Array = NDArray[np.float64]


class SensorReadings:
    """The readings of a run (or a replay), by sensor name, in order (``readings``)."""

    readings: dict[str, list[Reading]]

    @property
    def encoders(self) -> Array:
        """(k, 2) [m] ds_l, ds_r read at each tick (0 at t_0)."""
        return np.array([r.odometry for r in self.readings.get("encoders", [])]).reshape(-1, 2)

    @property
    def scans(self) -> list[ScanRecord]:
        """The lidar's scans, with the observations as the estimators received them."""
        return [r.raw for r in self.readings.get("lidar", [])]


@dataclass
class RunResult(SensorReadings):
    """Everything one run produced: per-tick trajectories, the readings and the summary."""

    scenario: Scenario
    seed: int
    times: Array  # (k,) [s] the control ticks
    truth: Array  # (k, 3) true poses
    truth_3d: Array  # (k, 7) true 3-D base pose: x, y, z, qx, qy, qz, qw
    estimates: dict[str, Array]  # name -> (k, 3)
    covariances: dict[str, Array]  # name -> (k, 3, 3)
    diagnostics: dict[str, dict[str, DiagnosticSeries]]  # name -> what it reported, by key
    colours: dict[str, palette.Colour]  # name -> its colour in the recording
    readings: dict[str, list[Reading]]  # sensor name -> its readings, in order
    wheel_commands: Array  # (k, 2) [m/s] rim speeds commanded at each tick
    wheel_speeds: Array  # (k, 2) [m/s] rim speeds measured at each tick
    targets: Array  # (k, 2) [m] the point the controller steered for at each tick
    plans: list[PlanRecord]  # the first plan and every replan; empty for a fixed route
    cspace: ConfigurationSpace | None  # what the plans were made in
    kidnaps: list[Kidnap] = field(default_factory=list)  # the kidnap faults, as they happened
    relocalisations: list[Relocalisation] = field(default_factory=list)  # of the in-loop one
    pairings: dict[str, list[Pairing]] = field(default_factory=dict)  # name -> each scan's
    walks: tuple[Walk, ...] = ()  # the people's walks as the run drew them
    people_clocks: Array = field(default_factory=lambda: np.zeros((0, 0)))  # (k, people) [s]
    # each person's walk clock at each tick (sim time less what they stood for the robot)
    summary: RunSummary = field(init=False)  # set once the result is whole


class Trace:
    """Rows of one run, written tick by tick into arrays allocated for the whole run
    (``ticks`` rows at most), so that a long run's memory is known from its start; the
    readings, whose number varies, are kept as lists."""

    def __init__(self, scenario: Scenario, seed: int, ticks: int,
                 estimators: Iterable[str], crowd: Crowd | None = None) -> None:
        self.scenario = scenario
        self.crowd = crowd
        self.people_clocks = np.zeros((ticks, len(crowd.walks) if crowd is not None else 0))
        self.seed = seed
        self.k = 0  # rows written
        self.times = np.zeros(ticks)
        self.truth = np.zeros((ticks, 3))
        self.truth_3d = np.zeros((ticks, 7))
        self.wheel_speeds = np.zeros((ticks, 2))
        self.estimates = {name: np.zeros((ticks, 3)) for name in estimators}
        self.covariances = {name: np.zeros((ticks, 3, 3)) for name in self.estimates}
        self.commands = np.zeros((ticks, 2))
        self.targets = np.zeros((ticks, 2))
        self.readings: dict[str, list[Reading]] = {}

    def record(self, t: float, readings: list[Reading], truth: TruthSample,
               estimation: Estimation) -> None:
        """The tick's readings, the truth and every estimate at sim time ``t`` [s]."""
        k = self.k
        self.times[k] = t
        self.truth[k], self.truth_3d[k], self.wheel_speeds[k] = (truth.pose, truth.pose_3d,
                                                                 truth.wheel_speeds)
        for reading in readings:
            self.readings.setdefault(reading.sensor, []).append(reading)
        if self.crowd is not None and self.crowd.walks:
            self.people_clocks[k] = self.crowd.clocks(t)
        for name, estimator in estimation.estimators.items():
            self.estimates[name][k] = estimator.x
            self.covariances[name][k] = estimator.P

    def command(self, wheels: tuple[float, float], target: Array) -> None:
        """The wheel speeds commanded after the tick's record, and the point steered for; the
        tick's row is then complete."""
        self.commands[self.k] = wheels
        self.targets[self.k] = target
        self.k += 1

    def result(self, estimation: Estimation, navigation: Navigation, actuation: Actuation,
               wall_s: float) -> RunResult:
        colours = estimator_colours(estimation)
        n = self.k
        result = RunResult(
            scenario=self.scenario, seed=self.seed, times=self.times[:n].copy(),
            truth=self.truth[:n].copy(), truth_3d=self.truth_3d[:n].copy(),
            estimates={name: rows[:n].copy() for name, rows in self.estimates.items()},
            covariances={name: rows[:n].copy() for name, rows in self.covariances.items()},
            diagnostics=estimation.diagnostics, colours=colours, readings=self.readings,
            wheel_commands=self.commands[:n].copy(), wheel_speeds=self.wheel_speeds[:n].copy(),
            targets=self.targets[:n].copy(), plans=navigation.plans, cspace=navigation.cspace,
            kidnaps=list(actuation.kidnaps), relocalisations=list(estimation.relocalisations),
            pairings=estimation.pairings, walks=actuation.sim.crowd.walks,
            people_clocks=self.people_clocks[:n].copy())
        result.summary = summarize(result, estimation, navigation, actuation, wall_s)
        return result


def estimator_colours(estimation: Estimation) -> dict[str, palette.Colour]:
    """Each estimator's own colour, or the next spare one for those that bring none."""
    spare = iter(palette.MORE_ESTIMATORS * (1 + len(estimation.estimators)))
    return {name: getattr(e, "colour", None) or next(spare)
            for name, e in estimation.estimators.items()}


def _diagnostic_summaries(series: dict[str, DiagnosticSeries], estimator: Any,
                          name: str) -> dict[str, DiagnosticSummary]:
    summaries = {key: DiagnosticSummary(s.values[-1], float(np.mean(s.values)))
                 for key, s in series.items() if s.values}
    for key, value in diagnostics_of(estimator, name).items():
        if key not in summaries:  # never reported at an update: as it stands now
            summaries[key] = DiagnosticSummary(value, value)
    return summaries


def summarize(result: RunResult, estimation: Estimation, navigation: Navigation,
              actuation: Actuation, wall_s: float) -> RunSummary:
    """The run's summary, from its rows."""
    scenario = result.scenario
    truth = result.truth
    final_distance = float(np.hypot(*(truth[-1, :2] - np.asarray(scenario.goal))))
    scans = result.scans
    rows = estimator_summaries(truth, result.estimates, result.covariances, estimation, scans)
    first = result.plans[0] if result.plans else None
    arrived = bool(navigation.controller.arrived)
    goal_reached = arrived and final_distance <= scenario.controller.goal_tolerance
    driven = path_length(truth)
    optimal = optimal_path(scenario, navigation.robot_radius)
    told = scenario.estimators.calibration
    calibration = told.stem if told is not None else "none"
    return RunSummary(
        scenario=scenario.name, world=scenario.world.name, seed=result.seed,
        sim_s=float(result.times[-1]), wall_s=wall_s, physics_steps=actuation.physics_steps,
        distance_m=driven, goal_reached=goal_reached,
        goal_distance_m=final_distance, collisions=actuation.collisions,
        max_tilt_deg=actuation.max_tilt_deg, estimator_in_loop=estimation.in_loop_name,
        lidar=lidar_summary(scans, float(result.times[-1])),
        estimators=rows, time_to_goal_s=navigation.arrived_at if goal_reached else None,
        planner=first.planner if first else None, path_length_m=navigation.route_length,
        path_length_raw_m=first.plan.raw_length if first else None,
        planning_s=float(sum(r.planning_s for r in result.plans)),
        replans=max(len(result.plans) - 1, 0),
        min_clearance_m=float(np.min(world_footprint(scenario.world).distance(truth[:, :2]))),
        robot=robot_summary(actuation.robot), calibration=calibration,
        faults=fault_summaries(result),
        relocalisations=relocalisation_summaries(result.relocalisations),
        optimal_path_m=optimal,
        spl=None if optimal is None else float(goal_reached) * optimal / max(driven, optimal),
        path_jerk=path_jerk(result.times, truth), path_curvature=path_curvature(truth),
        perception=perception_summary(scans, scenario.lidar.detector),
        people_collisions=actuation.people_collisions)


def lidar_summary(scans: list[ScanRecord], end_s: float) -> LidarSummary:
    """How many scans and observations a run's lidar gave, and its longest stretch without
    one (to the run's end ``end_s`` [s])."""
    seen_at = [s.t for s in scans if len(s.observations)]
    gaps = np.diff([0.0, *seen_at, end_s]) if scans else np.array([0.0])
    return LidarSummary(scans=len(scans),
                        observations=int(sum(len(s.observations) for s in scans)),
                        scans_with_landmark=len(seen_at), longest_blind_s=float(np.max(gaps)))


def estimator_summaries(truth: Array, estimates: dict[str, Array],
                        covariances: dict[str, Array], estimation: Estimation,
                        scans: list[ScanRecord] | None) -> dict[str, EstimatorSummary]:
    """Each estimator's row of the results, against ``truth``: its errors, consistency and
    the CPU time it took; how its pairings fared against the truth the ``scans`` carry (None:
    they carry none, as a replayed bag's)."""
    rows: dict[str, EstimatorSummary] = {}
    for name, estimate in estimates.items():
        P = covariances[name]
        estimator = estimation.estimators[name]
        rows[name] = EstimatorSummary(
            **error_summary(truth, estimate), cpu_s=estimation.cpu[name],
            nees_mean=float(np.mean(nees(truth, estimate, P, 2))),
            nees3_mean=float(np.mean(nees(truth, estimate, P, 3))),
            updates=int(getattr(estimator, "updates", 0)),
            rejected=int(getattr(estimator, "rejected", 0)),
            diagnostics=_diagnostic_summaries(estimation.diagnostics[name], estimator, name),
            diverged=estimation.watchdogs[name].diverged_at is not None,
            diverged_at_s=estimation.watchdogs[name].diverged_at,
            **_consistency(truth, estimate, estimation.watchdogs[name].innovations),
            association=association_summary(
                scans, estimation.pairings[name], estimation.associations[name])
            if scans is not None and name in estimation.pairings else None)
    return rows


def perception_summary(scans: list[ScanRecord], detector: str) -> PerceptionSummary:
    """What the lidar's detector found in a run's scans, against the truth they carry."""
    detections = true = missed = 0
    for record in scans:
        truth = record.observations.true_ids
        detections += len(truth)
        true += int(np.count_nonzero(truth >= 0))
        if record.in_view is not None:
            missed += len(np.setdiff1d(record.in_view, truth))
    return PerceptionSummary(detector, detections, true, missed, detections - true)


def association_summary(scans: list[ScanRecord], pairings: list[Pairing],
                        method: str) -> AssociationSummary:
    """How an estimator's pairings of a run's scans (one a scan, in order) fared against
    the truth the scans carry (:class:`~testbed.evaluation.summary.AssociationSummary`)."""
    correct = wrong = missed = false_accepted = capped = 0
    for record, pairing in zip(scans, pairings, strict=True):
        truth = record.observations.true_ids
        if len(truth) != len(pairing.ids):
            raise ValueError(f"the pairing at {pairing.t:g} s has {len(pairing.ids)} items, "
                             f"its scan {len(truth)}")
        real, named = truth >= 0, pairing.ids >= 0
        correct += int(np.count_nonzero(real & named & (pairing.ids == truth)))
        wrong += int(np.count_nonzero(real & named & (pairing.ids != truth)))
        missed += int(np.count_nonzero(real & ~named))
        false_accepted += int(np.count_nonzero(~real & named))
        capped += int(pairing.capped)
    return AssociationSummary(method, correct, wrong, missed, false_accepted, capped)


def optimal_path(scenario: Scenario, robot_radius: float) -> float | None:
    """The length [m] of the shortest path a disc of the robot's radius could take from the
    start to the goal (through the waypoints, if the route is fixed) among the world's
    obstacles and poles: exact, from a visibility graph (:mod:`testbed.planning.visibility`);
    None if there is none. The planner's margin plays no part: this is what no robot could beat."""
    stops = tuple((float(x), float(y)) for x, y in
                  (scenario.start[:2], *scenario.waypoints, scenario.goal))
    return _optimal_route(scenario.world, stops, robot_radius)


@functools.lru_cache(maxsize=8)
def _optimal_route(world: World, stops: tuple[tuple[float, float], ...],
                   robot_radius: float) -> float | None:
    """:func:`optimal_path` of a route in a world, remembered: the graph takes 0.16 s on
    ``paper``, 0.8 s on ``office`` and 2 s on a generated 12 x 10 m rooms world, and every
    run of a sweep (and every robot of a calibration) drives the same route with the same
    nominal robot. Worlds are frozen dataclasses, compared by value."""
    legs, _ = shortest_route(world_footprint(world), robot_radius, list(stops))
    return float(sum(legs)) if all(math.isfinite(leg) for leg in legs) else None


class Consistency(TypedDict):
    rpe_trans_m: float | None
    rpe_rot_rad: float | None
    nis_mean: float | None
    nis_in_bounds: float | None


def _consistency(truth: Array, estimate: Array,
                 innovations: list[tuple[float, int]]) -> Consistency:
    """The relative pose error over 1 m (as evo's) and the innovations' NIS statistics."""
    rpe_trans, rpe_rot = rpe_rmse(truth, estimate)
    nis = np.array([n for n, _ in innovations], dtype=float)
    dof = np.array([d for _, d in innovations], dtype=int)
    nis_mean, nis_in_bounds = nis_consistency(nis, dof)
    return Consistency(rpe_trans_m=rpe_trans, rpe_rot_rad=rpe_rot, nis_mean=nis_mean,
                       nis_in_bounds=nis_in_bounds)


class Trajectories(Protocol):
    """What a run's or a replay's result has of its rows, for the summaries made of them."""

    scenario: Scenario
    times: Array
    truth: Array
    estimates: dict[str, Array]


def relocalisation_summaries(relocalisations: list[Relocalisation],
                             ) -> list[RelocalisationSummary]:
    """Each relocalisation of the in-loop estimator: when lost, when set again, how far."""
    return [RelocalisationSummary(r.lost_at, r.t, float(np.hypot(r.after[0] - r.before[0],
                                                                 r.after[1] - r.before[1])))
            for r in relocalisations]


def fault_summaries(result: Trajectories) -> list[FaultSummary]:
    """Each of the scenario's faults, with each estimator's recovery time from it, seen before
    the next fault that begins after it has ended."""
    errors = {name: np.hypot(*(estimate[:, :2] - result.truth[:, :2]).T)
              for name, estimate in result.estimates.items()}
    faults = result.scenario.faults
    summaries = []
    for fault in faults:
        until = min((f.from_s for f in faults if f.from_s > fault.to_s), default=None)
        summaries.append(FaultSummary(
            kind=fault.kind, wheel=WHEELS[fault.wheel] if fault.wheel >= 0 else None,
            from_s=fault.from_s, to_s=fault.to_s,
            recovery_s={name: recovery_time(result.times, error, fault.from_s, fault.to_s,
                                            until=until) for name, error in errors.items()},
            error_before_m={name: error_before(result.times, error, fault.from_s)
                            for name, error in errors.items()}))
    return summaries


def robot_summary(robot: Robot) -> RobotSummary:
    """The robot's drawing and the robot as this run built it."""

    def properties(geometry: RobotGeometry, friction: tuple[float, float],
                   gain: tuple[float, float], stiffness: tuple[float, float]
                   ) -> RobotProperties:
        tyres = robot.config.wheel_friction
        longitudinal = robot.config.tyre.longitudinal
        return RobotProperties(
            wheel_radius_l_m=geometry.wheel_radii[0],
            wheel_radius_r_m=geometry.wheel_radii[1],
            wheel_base_m=geometry.wheel_base, tyre_friction_l=tyres * friction[0],
            tyre_friction_r=tyres * friction[1], mass_kg=geometry.mass,
            com_x_m=geometry.com_offset[0], com_y_m=geometry.com_offset[1],
            motor_gain_l=gain[0], motor_gain_r=gain[1],
            tyre_stiffness_l=longitudinal * stiffness[0],
            tyre_stiffness_r=longitudinal * stiffness[1])

    deviation = robot.deviation
    return RobotSummary(nominal=properties(robot.nominal, (1.0, 1.0), (1.0, 1.0), (1.0, 1.0)),
                        actual=properties(robot.actual, deviation.tyre_friction,
                                          deviation.motor_gain, deviation.tyre_stiffness))
