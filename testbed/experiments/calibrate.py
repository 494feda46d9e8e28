"""``testbed calibrate``: measure a scenario's robot and lidar the way a lab calibrates a robot,
and write what the estimators should be told (a calibration file,
:mod:`testbed.scenario.calibration_file`).

The lab has ground truth (motion capture), and the robot is steered by it. Robots are drawn
from seeds of the calibration's own (:data:`CALIBRATION_SEED0` on), never an evaluation's.
Each robot drives:

- the scenario's own route in its world (planned, or its waypoints): the lidar's observations
  of the world's poles, and the motion the filters will see;
- on an open floor of the friction the robot assumes (``[robot] assumed_floor_friction``: the
  lab does not know the building's wet patches, nor does the robot): straight runs out and
  back, launching and stopping at a quarter, a half and all of the follower's acceleration
  limit; Borenstein and Feng's UMBmark square both ways (2 m sides);
  turns on the spot.

From the recordings it fits, in this order:

1. **the lidar**: each landmark observation minus the range and bearing the true pose implies:
   their mean (the bias, taken off the measurements) and standard deviation (R). The
   per-landmark noise the scenario adds is part of the sensor and is measured with it; a
   schedule of noise (a burst) is not: the lab sees the sensor as it usually is.
2. **the odometry's systematic part**: the left and right wheel radii and the wheel base that
   best turn the encoder counts into the true motion, per robot by least squares over the
   lidar-period windows of every drive, then averaged over the robots.
3. **its random part**: the wheel-slip model of :class:`~testbed.estimators.common.WheelNoise`,
   ``var(ds_i) = floor^2 + (k^2 |ds_i| + (c d(ds_i))^2) / mu`` plus an error common to both
   wheels, ``common * ds_i``. ``floor``, ``k`` and ``c`` by maximum likelihood of each window's
   error in distance and heading (after the averaged kinematics) under the variance the model
   sums over the window's ticks; windows of a lidar period, the span over which the filters
   carry the prediction alone. ``common`` starts at the spread of the robots' radii about their
   mean: each run's robot is one of the batch, and its own radius is a constant error the
   filters cannot see. ``mu`` is the friction the robot assumes, the same everywhere.
4. **the scales**: the reference filter (:data:`~testbed.config.registry.REFERENCE_FILTER`, the EKF)
   is replayed on the route drives, told all of the above, from a draw from P0; the variances
   of the slip terms and of the common term are scaled so that its mean position NEES is 2 and
   its pose NEES 3 (NEES-based tuning against ground truth, as Bar-Shalom, Li and Kirubarajan
   describe it).

``testbed calibrate --shipped`` regenerates the shipped calibrations (:func:`shipped_calibrations`).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from testbed import __version__
from testbed.config import resources
from testbed.config.registry import ESTIMATORS, REFERENCE_FILTER
from testbed.config.types import (
    DEFAULT_INITIAL_SIGMA,
    DEFAULT_PROCESS_NOISE,
    ComponentSpec,
    FollowerParams,
    ProcessNoiseConfig,
    Scenario,
    World,
)
from testbed.core.errors import TestbedError
from testbed.core.stats import chi2_quantile
from testbed.evaluation.metrics import nees
from testbed.experiments.manoeuvres import odometry_in_loop
from testbed.loop.estimation import Estimation, build_estimators, initial_estimate
from testbed.loop.navigation import build_planner, configuration_space
from testbed.loop.run import run_scenario
from testbed.models import RANGE_BEARING, Measurement, measure, range_bearing_residual, wrap_angle
from testbed.outputs.export import atomic_text
from testbed.planning.base import plan_seed
from testbed.scenario.calibration_file import calibration_text
from testbed.scenario.loading import calibration_named, load_scenario
from testbed.sensors.base import Reading
from testbed.sensors.lidar import ScanRecord
from testbed.sim.simulation import Simulation

Array = NDArray[np.float64]

CALIBRATION_SEED0 = 1_000_000_000  # the calibration's robots: seeds from here on
DEFAULT_RUNS = 16  # robots drawn
ACCELERATION_SHARES = (0.25, 0.5, 1.0)  # of the follower's max_accel_m_s2, for the launches
FLOOR_SIZE = 6.0  # [m] the open test floors are this square
SQUARE_SIDE = 2.0  # [m] the UMBmark squares' side
STRAIGHT_M = 2.0  # [m] out and back
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Drive:
    """What one robot's drive of one calibration route recorded."""

    route: str
    seed: int
    truth: Array  # (k, 3) true poses at the control ticks
    odometry: Array  # (k, 2) [m] ds_l, ds_r with the nominal radius (0 at t_0)
    friction: Array  # (k,) the friction the robot assumes under its true pose
    lidar_errors: Array  # (n, 2) each landmark observation minus the truth's [m, rad]
    lidar_ranges: Array  # (n,) [m] the true range of each
    measurements: tuple[tuple[int, Measurement], ...] = ()  # (the tick it arrived, what)


def _open_floor(world: World, friction: float) -> World:
    """An empty floor of ``friction``: nothing on it, no one walking across it."""
    return dataclasses.replace(
        world, name=f"{world.name}_floor", description=f"an open floor of friction {friction:g}",
        bounds_min=(0.0, 0.0), bounds_max=(FLOOR_SIZE, FLOOR_SIZE), floor_friction=friction,
        walls=(), boxes=(), cylinders=(), landmarks=(), zones=(), furniture=(), people=())


def _with_accel(scenario: Scenario, share: float) -> Scenario:
    params = scenario.controller.spec.params
    if not isinstance(params, FollowerParams):  # a plug-in controller: as it is
        return scenario
    spec = dataclasses.replace(scenario.controller.spec, params=dataclasses.replace(
        params, max_accel_m_s2=share * params.max_accel_m_s2))
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller,
                                                                        spec=spec))


def _fixed_route(scenario: Scenario, world: World, start: tuple[float, float, float],
                 points: Sequence[tuple[float, float]]) -> Scenario:
    length = float(np.sum(np.hypot(*np.diff(np.array([start[:2], *points]), axis=0).T)))
    return dataclasses.replace(scenario, world=world, start=start, waypoints=tuple(points[:-1]),
                               goal=points[-1], duration_s=4.0 * length + 15.0)


Waypoints = tuple[tuple[float, float], ...]


def lab_route(scenario: Scenario, robot_radius: float) -> Waypoints:
    """The waypoints the calibration's robots follow through the scenario's world: its own, or
    those of the path its planner finds with the scenario's seed. One route for every robot,
    as a lab marks one on its floor."""
    if scenario.waypoints:
        return scenario.waypoints
    cspace = configuration_space(scenario, robot_radius)
    plan = build_planner(scenario, cspace).plan(scenario.start[:2], scenario.goal,
                                                plan_seed(scenario.seed, 0))
    if not plan.exact:
        raise TestbedError(f"{scenario.path}: the planner found no route from the start to the "
                           "goal to calibrate on")
    inner = [(float(x), float(y)) for x, y in plan.path[1:-1]]
    if not inner:  # a straight line: its midpoint keeps it a fixed route
        inner = [(0.5 * (scenario.start[0] + scenario.goal[0]),
                  0.5 * (scenario.start[1] + scenario.goal[1]))]
    return tuple(inner)


def calibration_routes(scenario: Scenario, waypoints: Waypoints) -> dict[str, Scenario]:
    """The routes a calibration drives, by name, each a scenario steered by the truth with dead
    reckoning alone running: the nominal robot's encoders, the lidar without a noise schedule,
    the world without its people (the lab is cleared for it).
    ``waypoints``: the :func:`lab_route` through the scenario's world."""
    first = scenario.lidar.landmark_noise[0]
    base = odometry_in_loop(dataclasses.replace(  # the sensors as they usually are: no faults,
        scenario, lidar=dataclasses.replace(scenario.lidar, landmark_noise=(first,)), faults=(),
        world=dataclasses.replace(scenario.world, people=())))  # and no one walking through
    routes = {"route": dataclasses.replace(base, waypoints=waypoints)}
    c, lo, hi = FLOOR_SIZE / 2, (FLOOR_SIZE - SQUARE_SIDE) / 2, (FLOOR_SIZE + SQUARE_SIDE) / 2
    for mu in (scenario.robot.assumed_floor_friction,):  # the lab's floor, as the robot's
        floor = _open_floor(scenario.world, mu)
        tag = f"mu{mu:g}"
        for share in ACCELERATION_SHARES:
            out = (c - STRAIGHT_M / 2, c)
            routes[f"straight_a{share:g}_{tag}"] = _with_accel(_fixed_route(
                base, floor, (*out, 0.0), [(c + STRAIGHT_M / 2, c), out]), share)
        routes[f"umbmark_ccw_{tag}"] = _fixed_route(
            base, floor, (lo, lo, 0.0), [(hi, lo), (hi, hi), (lo, hi), (lo, lo)])
        routes[f"umbmark_cw_{tag}"] = _fixed_route(
            base, floor, (lo, lo, math.pi / 2), [(lo, hi), (hi, hi), (hi, lo), (lo, lo)])
        routes[f"turns_{tag}"] = _fixed_route(
            base, floor, (c, c, 0.0), [(c + 0.3, c), (c, c), (c, c + 0.3), (c, c)])
    return routes


def _drive(scenario_path: str, waypoints: Waypoints, route: str, seed: int) -> Drive:
    """One robot (``seed``) driving one calibration route (a worker's task)."""
    loaded = load_scenario(Path(scenario_path), calibrated=False)
    scenario = calibration_routes(loaded, waypoints)[route]
    result = run_scenario(scenario, seed=seed, steer_by_truth=True)
    truth = result.truth
    dt = 1.0 / scenario.rates.control_hz
    positions = scenario.world.landmark_positions()
    index = {m.id: i for i, m in enumerate(scenario.world.landmarks)}
    errors, ranges, arrived = [], [], []
    for reading in result.readings.get("lidar", []):
        measurement = reading.measurement
        if measurement is None:
            continue
        measurement = labelled_by_truth(measurement, reading.raw, positions, index)
        if len(measurement) == 0:
            continue
        arrived.append((round((measurement.t + scenario.lidar.latency) / dt), measurement))
        at = truth[min(round(measurement.t / dt), len(truth) - 1)]
        true = measure(at, positions[[index[int(i)] for i in measurement.ids]])
        errors.append(range_bearing_residual(measurement.z, true))
        ranges.append(true[:, 0])
    friction = np.array([scenario.assumed_friction_at(float(x), float(y)) for x, y, _ in truth])
    return Drive(route, seed, truth, result.encoders, friction,
                 np.concatenate(errors) if errors else np.zeros((0, 2)),
                 np.concatenate(ranges) if ranges else np.zeros(0), tuple(arrived))


def labelled_by_truth(measurement: Measurement, record: ScanRecord, positions: Array,
                      index: dict[int, int]) -> Measurement:
    """A scan's measurement as the lab knows it: each detection named by the pole it truly
    is (the scan detector names none), a false one left out. The calibration measures the
    detector's errors on true detections; what its false ones cost is the association's."""
    truth = record.observations.true_ids
    if np.array_equal(truth, measurement.ids) and bool(np.all(truth >= 0)):
        return measurement
    keep = truth >= 0
    at = positions[[index[int(i)] for i in truth[keep]]].reshape(-1, 2)
    return Measurement(measurement.model, measurement.z[keep], at, measurement.R,
                       truth[keep].astype(np.int64), measurement.t)


def _drive_task(task: tuple[str, Waypoints, str, int]) -> Drive:
    return _drive(*task)


def drive_all(scenario_path: Path, waypoints: Waypoints, runs: int, jobs: int | None = None,
              progress: Progress | None = None) -> list[Drive]:
    """Every calibration route driven by each of ``runs`` robots, in a fixed order."""
    scenario = load_scenario(scenario_path, calibrated=False)
    tasks = [(str(scenario_path), waypoints, route, CALIBRATION_SEED0 + i)
             for i in range(runs) for route in calibration_routes(scenario, waypoints)]
    drives: list[Drive] = []
    if jobs == 1:
        if progress is not None:
            progress(0, len(tasks))
        for task in tasks:
            drives.append(_drive_task(task))
            if progress is not None:
                progress(len(drives), len(tasks))
        return drives
    if progress is not None:
        progress(0, len(tasks))
    context = multiprocessing.get_context("fork")
    by_task: dict[int, Drive] = {}
    with ProcessPoolExecutor(max_workers=jobs or multiprocessing.cpu_count(),
                             mp_context=context) as pool:
        futures = {pool.submit(_drive_task, task): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):  # shown as each ends, kept in the tasks' order
            by_task[futures[future]] = future.result()
            if progress is not None:
                progress(len(by_task), len(tasks))
    return [by_task[i] for i in range(len(tasks))]


# -- the fits ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Windows:
    """The drives cut into windows of ``ticks`` control ticks: per window, the true distance
    and heading change in the body frame, and per tick of it the encoder distances."""

    ticks: int
    true_ds: Array  # (w,) [m] the true distance along the heading, summed over the window
    true_dtheta: Array  # (w,) [rad] the true heading change
    lateral: Array  # (w,) [m] the true sideways motion, summed (no model term covers it)
    u: Array  # (w, ticks, 2) [m] the encoder distances, nominal radius
    u_previous: Array  # (w, ticks, 2) the tick before each
    friction: Array  # (w, ticks)
    robot: NDArray[np.int64]  # (w,) which robot (index)


def body_motion(truth: Array) -> tuple[Array, Array, Array]:
    """Per tick from ``truth`` (k, 3): the distance along the mid heading, the heading change
    and the sideways motion, each (k - 1,)."""
    d = np.diff(truth, axis=0)
    dtheta = wrap_angle(d[:, 2])
    mid = truth[:-1, 2] + 0.5 * dtheta
    along = d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)
    side = -d[:, 0] * np.sin(mid) + d[:, 1] * np.cos(mid)
    return along, dtheta, side


def windows_of(drives: Sequence[Drive], ticks: int) -> Windows:
    seeds = sorted({d.seed for d in drives})
    parts: dict[str, list[Any]] = {k: [] for k in ("s", "th", "lat", "u", "up", "mu", "robot")}
    for drive in drives:
        along, dtheta, side = body_motion(drive.truth)
        u = drive.odometry[1:]  # tick j's increment moves the robot from truth[j-1] to truth[j]
        up = np.vstack([np.zeros((1, 2)), u[:-1]])
        mu = drive.friction[:-1]
        n = len(u) // ticks
        if n == 0:
            continue
        cut = slice(0, n * ticks)
        parts["s"].append(along[cut].reshape(n, ticks).sum(axis=1))
        parts["th"].append(dtheta[cut].reshape(n, ticks).sum(axis=1))
        parts["lat"].append(side[cut].reshape(n, ticks).sum(axis=1))
        parts["u"].append(u[cut].reshape(n, ticks, 2))
        parts["up"].append(up[cut].reshape(n, ticks, 2))
        parts["mu"].append(mu[cut].reshape(n, ticks))
        parts["robot"].append(np.full(n, seeds.index(drive.seed)))
    if not parts["s"]:
        raise TestbedError("the calibration drives were too short to cut into windows")
    joined = {key: np.concatenate(value) for key, value in parts.items()}
    return Windows(ticks, joined["s"], joined["th"], joined["lat"], joined["u"], joined["up"],
                   joined["mu"], joined["robot"].astype(np.int64))


def kinematic_residuals(w: Windows, scale_l: float, scale_r: float,
                        base: float) -> tuple[Array, Array]:
    """Each window's true distance and heading change minus the odometry's with these wheel
    radius scales and wheel base."""
    sum_u = w.u.sum(axis=1)
    ds = 0.5 * (scale_l * sum_u[:, 0] + scale_r * sum_u[:, 1])
    dtheta = (scale_r * sum_u[:, 1] - scale_l * sum_u[:, 0]) / base
    return w.true_ds - ds, w.true_dtheta - dtheta


def fit_kinematics(w: Windows, nominal_base: float) -> tuple[Array, Array]:
    """Per robot, the wheel radius scales (left, right) and the wheel base that fit its
    windows best (least squares; heading errors weighted as the wheel travel they take, at
    half the nominal base): (robots, 3) rows of ``[scale_l, scale_r, base]``, and their mean."""
    fits = []
    for robot in np.unique(w.robot):
        mine = dataclasses.replace(w, **{f.name: getattr(w, f.name)[w.robot == robot]
                                         for f in dataclasses.fields(w) if f.name != "ticks"})

        def residuals(p: Array, mine: Windows = mine) -> Array:
            e_s, e_th = kinematic_residuals(mine, p[0], p[1], p[2])
            return np.concatenate([e_s, e_th * 0.5 * nominal_base])

        fit = least_squares(residuals, np.array([1.0, 1.0, nominal_base]), x_scale="jac")
        fits.append(fit.x)
    table = np.array(fits)
    return table, table.mean(axis=0)


def slip_basis(w: Windows, scale: Array, per_friction: bool) -> Array:
    """The window covariances of the distance and heading errors that each unit parameter of
    the slip model gives: (3, w, 2, 2) for floor^2, k^2 and c^2 (wheel base ``scale[2]``)."""
    u = w.u * scale[:2]
    change = u - w.u_previous * scale[:2]
    slip = 1.0 / np.maximum(w.friction, 1e-3)[..., None] if per_friction else 1.0
    terms = [np.ones_like(u), np.abs(u) * slip, change**2 * slip]  # per tick, per wheel
    base = scale[2]
    out = np.empty((3, len(u), 2, 2))
    for i, var in enumerate(terms):
        vl, vr = var[..., 0].sum(axis=1), var[..., 1].sum(axis=1)
        out[i, :, 0, 0] = 0.25 * (vl + vr)  # ds = (ds_l + ds_r) / 2
        out[i, :, 1, 1] = (vl + vr) / base**2  # dtheta = (ds_r - ds_l) / L
        out[i, :, 0, 1] = out[i, :, 1, 0] = 0.5 * (vr - vl) / base
    return out


def window_nees(errors: Array, cov: Array) -> Array:
    return np.einsum("wi,wij,wj->w", errors, np.linalg.inv(cov), errors)


def fit_slip(errors: Array, basis: Array) -> tuple[Array, float]:
    """The slip model's ``[floor^2, k^2, c^2]`` of greatest likelihood for the window errors
    (w, 2) under covariances ``sum_i theta_i basis_i``, and its negative log-likelihood."""

    def nll(log_theta: Array) -> float:
        cov = np.tensordot(np.exp(log_theta), basis, axes=1)
        det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] ** 2
        return float(np.sum(np.log(det) + window_nees(errors, cov)))

    start = np.log([1e-8, 1e-6, 1e-2])
    best = minimize(nll, start, method="Nelder-Mead",
                    options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 4000, "maxfev": 8000})
    best = minimize(nll, best.x, method="Nelder-Mead",
                    options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 4000, "maxfev": 8000})
    return np.exp(best.x), float(best.fun)


TUNING_ESTIMATOR = REFERENCE_FILTER  # the slip model's scales are set on this filter
LAB_INITIAL_SIGMA = (DEFAULT_INITIAL_SIGMA[0], DEFAULT_INITIAL_SIGMA[1],
                     math.radians(DEFAULT_INITIAL_SIGMA[2]))  # [m, m, rad] the widest it replays
SCALE_RANGE = (0.01, 1e4)  # the scales on Q are searched within this range


def replay_nees(scenario: Scenario, drives: Sequence[Drive], scales: Array, R: Array,
                bias: Array, noise: ProcessNoiseConfig) -> tuple[float, float]:
    """The reference filter (the EKF) replayed on each drive that saw landmarks, told what the
    calibration would tell the estimators (kinematics ``scales`` [left radius, right radius,
    wheel base], R, the lidar's ``bias``, the process noise), from a draw from P0 about the
    true start as a run's estimators start: its mean position and pose NEES over every tick of
    them. P0 is the scenario's, but no wider than the default (1 cm, 1 deg): the lab knows
    where its robot starts, and a scenario that starts it 5 degrees uncertain (``sparse``)
    must not have its first, nonlinear updates taken for slip and Q scaled up for them."""
    found = ESTIMATORS.resolve(TUNING_ESTIMATOR, None, scenario.path.parent)
    spec = ComponentSpec(TUNING_ESTIMATOR, found.factory, None, found.source)
    lab_start = tuple(min(given, default) for given, default in zip(
        scenario.estimators.initial_sigma, LAB_INITIAL_SIGMA, strict=True))
    config = dataclasses.replace(scenario.estimators, run=(spec,), in_loop=TUNING_ESTIMATOR,
                                 process_noise=noise, initial="draw",
                                 initial_sigma=(lab_start[0], lab_start[1], lab_start[2]))
    dt = 1.0 / scenario.rates.control_hz
    position, pose = [], []
    for drive in drives:
        if not drive.measurements:
            continue
        arrivals: dict[int, list[Reading]] = {}
        for tick, measurement in drive.measurements:
            told = dataclasses.replace(measurement, R=R,
                                       z=range_bearing_residual(measurement.z, bias))
            arrivals.setdefault(tick, []).append(Reading("lidar", tick * dt, measurement=told))
        x0 = initial_estimate(config, drive.truth[0], drive.seed)  # as a run starts
        estimation = Estimation(build_estimators(config, x0, float(scales[2]), dt,
                                                 {RANGE_BEARING.name: R}, 0, scenario.path,
                                                 scenario.assumed_friction_at), TUNING_ESTIMATOR)
        estimator = estimation.in_loop
        estimates, covariances = [], []
        for k in range(len(drive.truth)):  # as the run's estimation stage sees each tick
            odometry = Reading("encoders", k * dt, odometry=drive.odometry[k] * scales[:2])
            estimation.process(k, [odometry, *arrivals.get(k, [])])
            estimates.append(np.array(estimator.x))
            covariances.append(np.array(estimator.P))
        x, P = np.array(estimates), np.array(covariances)
        position.append(nees(drive.truth, x, P, 2))
        pose.append(nees(drive.truth, x, P, 3))
    return float(np.mean(np.concatenate(position))), float(np.mean(np.concatenate(pose)))


def slip_noise(theta: Array, per_friction: bool, scales: tuple[float, float] = (1.0, 1.0),
               common: float = 0.0) -> ProcessNoiseConfig:
    """The wheel-slip model with ``[floor^2, k^2, c^2]`` times ``scales[0]`` and the common
    error's variance ``common^2`` times ``scales[1]``."""
    floor, k, c = np.sqrt(scales[0] * np.asarray(theta))
    return dataclasses.replace(DEFAULT_PROCESS_NOISE, model="wheel", wheel_k=float(k),
                               wheel_floor=float(floor), wheel_c=float(c),
                               per_friction=per_friction,
                               wheel_common=float(math.sqrt(scales[1]) * common))


def fit_scales(nees_at: Callable[[tuple[float, float]], tuple[float, float]]) -> Array:
    """The scales on the slip terms' and the common error's variances at which the replayed
    position and pose NEES are 2 and 3, their expectations (least squares in log scale, each
    within :data:`SCALE_RANGE`)."""

    def residuals(log_scales: Array) -> Array:
        position, pose = nees_at((math.exp(log_scales[0]), math.exp(log_scales[1])))
        return np.log([position / 2.0, pose / 3.0])

    lo, hi = (math.log(v) for v in SCALE_RANGE)
    found = least_squares(residuals, np.zeros(2), bounds=([lo, lo], [hi, hi]), diff_step=0.05,
                          xtol=1e-3, ftol=1e-4)
    return np.exp(found.x)


@dataclass(frozen=True)
class CalibrationFit:
    """Everything a calibration found, ready to be written."""

    scenario: Scenario
    runs: int
    routes: list[str]
    lidar: dict[str, float]  # range/bearing sigma and bias
    lidar_fit: dict[str, Any]
    kinematics: dict[str, float]
    kinematics_fit: dict[str, Any]
    process_noise: dict[str, Any]
    process_noise_fit: dict[str, Any]


def _round(value: float, digits: int = 6) -> float:
    """A value to ``digits`` significant figures, so the file reads well and regenerates the
    same on a machine whose last bits differ."""
    return float(f"{value:.{digits}g}")


def fit(scenario: Scenario, drives: Sequence[Drive], nominal_radius: float,
        nominal_base: float) -> CalibrationFit:
    """Fit the lidar, the kinematics and the slip model to the drives (module docstring)."""
    errors = np.concatenate([d.lidar_errors for d in drives])
    ranges = np.concatenate([d.lidar_ranges for d in drives])
    if len(errors) < 30:
        raise TestbedError(f"{scenario.path}: the calibration route saw only {len(errors)} "
                           "landmark observations, too few to measure the lidar")
    bias = errors.mean(axis=0)
    sigma = errors.std(axis=0, ddof=1)
    z = np.abs(errors - bias) / sigma
    near = ranges <= np.median(ranges)
    lidar = {"range_sigma_m": _round(sigma[0]), "bearing_sigma_deg": _round(math.degrees(sigma[1])),
             "range_bias_m": _round(bias[0]), "bearing_bias_deg": _round(math.degrees(bias[1]))}
    lidar_fit = {
        "observations": len(errors),
        "range_sigma_near_far_m": [_round(errors[near, 0].std()), _round(errors[~near, 0].std())],
        "bearing_sigma_near_far_deg": [_round(math.degrees(errors[near, 1].std())),
                                       _round(math.degrees(errors[~near, 1].std()))],
        "near_far_split_m": _round(float(np.median(ranges))),
        "share_beyond_3_sigma": [_round(float(np.mean(z[:, 0] > 3))),
                                 _round(float(np.mean(z[:, 1] > 3)))],
    }

    windows = windows_of(drives, scenario.rates.ticks_per_scan)
    per_robot, mean = fit_kinematics(windows, nominal_base)
    e_s0, e_th0 = kinematic_residuals(windows, 1.0, 1.0, nominal_base)
    e_s, e_th = kinematic_residuals(windows, *mean)
    kinematics = {"wheel_radius_l_m": _round(mean[0] * nominal_radius, 7),
                  "wheel_radius_r_m": _round(mean[1] * nominal_radius, 7),
                  "wheel_base_m": _round(mean[2], 7)}
    kinematics_fit = {
        "nominal_wheel_radius_m": _round(nominal_radius, 7),
        "nominal_wheel_base_m": _round(nominal_base, 7),
        "robots_wheel_radius_l_m": [_round(r * nominal_radius, 7) for r in per_robot[:, 0]],
        "robots_wheel_radius_r_m": [_round(r * nominal_radius, 7) for r in per_robot[:, 1]],
        "robots_wheel_base_m": [_round(b, 7) for b in per_robot[:, 2]],
        "window_rms_distance_mm_nominal_fitted": [_round(1e3 * float(np.sqrt(np.mean(e_s0**2)))),
                                                  _round(1e3 * float(np.sqrt(np.mean(e_s**2))))],
        "window_rms_heading_deg_nominal_fitted": [
            _round(math.degrees(float(np.sqrt(np.mean(e_th0**2))))),
            _round(math.degrees(float(np.sqrt(np.mean(e_th**2)))))],
        "window_rms_sideways_mm": _round(1e3 * float(np.sqrt(np.mean(windows.lateral**2)))),
    }

    window_errors = np.column_stack([e_s, e_th])
    # the slip terms may grow with 1/mu only where the robot's assumed friction varies; it
    # assumes one friction everywhere (it cannot see the floor), so they do not
    candidates = [False]
    found = {}
    for per_friction in candidates:
        basis = slip_basis(windows, mean, per_friction)
        theta, nll = fit_slip(window_errors, basis)
        found[per_friction] = (theta, nll, basis)
    per_friction = min(found, key=lambda key: found[key][1])
    theta, nll, basis = found[per_friction]
    cov = np.tensordot(theta, basis, axes=1)
    window = window_nees(window_errors, cov)
    R = np.diag(np.square([lidar["range_sigma_m"], math.radians(lidar["bearing_sigma_deg"])]))
    told_bias = np.array([lidar["range_bias_m"], math.radians(lidar["bearing_bias_deg"])])

    # the robots' own radii against the average: an error common to both wheels, as large as
    # their spread; the replay sets how much of it each tick carries
    common = float(np.std(per_robot[:, :2].mean(axis=1), ddof=1)) if len(per_robot) > 1 else 0.0

    def replayed(scales: tuple[float, float]) -> tuple[float, float]:
        return replay_nees(scenario, drives, mean, R, told_bias,
                           slip_noise(theta, per_friction, scales, common))

    slip_scale, common_scale = fit_scales(replayed)
    scales = (_round(float(slip_scale), 3), _round(float(common_scale), 3))
    before = replayed((1.0, 1.0))
    after = replayed(scales)
    noise = slip_noise(theta, per_friction, scales, common)
    process_noise = {"model": "wheel", "wheel_floor_m": _round(noise.wheel_floor),
                     "wheel_k": _round(noise.wheel_k), "wheel_c": _round(noise.wheel_c),
                     "wheel_common": _round(noise.wheel_common), "per_friction": per_friction}
    process_noise_fit = {
        "windows": len(window_errors),
        "window_ticks": windows.ticks,
        "likelihood_fit_floor_k_c": [_round(v) for v in np.sqrt(theta)],
        "robots_radius_spread": _round(common),
        "negative_log_likelihood": _round(nll),
        "window_nees_mean": _round(float(window.mean())),
        "window_nees_inside_95": _round(float(np.mean(window <= chi2_quantile(0.95, 2)))),
        "tuning_filter": TUNING_ESTIMATOR,
        "variance_scales_slip_common": list(scales),
        "replayed_nees_position_pose_unscaled": [_round(v, 4) for v in before],
        "replayed_nees_position_pose": [_round(v, 4) for v in after],
    }
    if len(found) > 1:
        process_noise_fit["negative_log_likelihood_without_1_over_mu"] = _round(found[False][1])
        process_noise_fit["negative_log_likelihood_with_1_over_mu"] = _round(found[True][1])
    return CalibrationFit(scenario, len({d.seed for d in drives}),
                          list(dict.fromkeys(d.route for d in drives)), lidar, lidar_fit,
                          kinematics, kinematics_fit, process_noise, process_noise_fit)


def calibrate(scenario_path: Path, runs: int = DEFAULT_RUNS, jobs: int | None = None,
              progress: Progress | None = None) -> CalibrationFit:
    """Drive the calibration routes with ``runs`` robots and fit (module docstring)."""
    scenario = load_scenario(scenario_path, calibrated=False)
    with Simulation(scenario, CALIBRATION_SEED0) as sim:
        nominal = sim.robot.nominal
    waypoints = lab_route(scenario, nominal.radius)
    drives = drive_all(scenario_path, waypoints, runs, jobs, progress)
    return fit(scenario, drives, nominal.wheel_radius, nominal.wheel_base)


def calibration_file_text(found: CalibrationFit) -> str:
    scenario = found.scenario
    header = (f"Calibration of the robot and lidar of scenario {scenario.name!r}, made by "
              f"`testbed calibrate` (testbed {__version__}).\n"
              "Regenerate the shipped ones with `testbed calibrate --shipped`; [fit] records how "
              "this one was made\nand is not read.")
    made = {"scenario": scenario.name, "world": scenario.world.name, "runs": found.runs,
            "robot_seeds": [CALIBRATION_SEED0, CALIBRATION_SEED0 + found.runs - 1],
            "routes": found.routes, "lidar": found.lidar_fit, "kinematics": found.kinematics_fit,
            "process_noise": found.process_noise_fit}
    return calibration_text(header, {"lidar": found.lidar, "kinematics": found.kinematics,
                                     "process_noise": found.process_noise, "fit": made})


def write_calibration(found: CalibrationFit, out: Path) -> None:
    with atomic_text(out) as handle:
        handle.write(calibration_file_text(found))


def shipped_calibrations() -> list[tuple[Path, Path]]:
    """Each calibration file the shipped scenarios name (by shipped name), with the shipped
    scenario of the same name it is made from, sorted by name."""
    scenarios = resources.data_dir("scenario")
    names = set()
    for name in resources.shipped_names("scenario"):
        named = calibration_named(scenarios / f"{name}.toml")
        if named not in (None, "none") and "/" not in named and not named.endswith(".toml"):
            names.add(named)
    pairs = []
    for name in sorted(names):
        source = scenarios / f"{name}.toml"
        if not source.is_file():
            raise TestbedError(f"calibration {name!r} is named by a shipped scenario, but no "
                               f"shipped scenario {name!r} exists to make it from")
        pairs.append((source, resources.data_dir("calibration") / f"{name}.toml"))
    return pairs
