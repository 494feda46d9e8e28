"""The estimation stage: every estimator of the run on the identical readings, each one's CPU
time measured around its own calls, its diagnostics gathered after each update, and its
consistency watched (:mod:`testbed.loop.watchdog`): the in-loop one, once lost, is set again
from the landmarks."""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import models
from testbed.config import registry
from testbed.config.types import (
    ComponentSpec,
    EstimatorsConfig,
    ProcessNoiseConfig,
    Scenario,
    WatchdogConfig,
    World,
)
from testbed.core.errors import ConfigError
from testbed.core.streams import stream
from testbed.estimators import association
from testbed.estimators.base import Estimator, EstimatorSetup
from testbed.estimators.common import (
    Friction,
    InputNoise,
    ProcessCovariance,
    SpeedTurnNoise,
    WheelNoise,
    friction_unknown,
    gate_threshold,
    process_covariance,
)
from testbed.loop.watchdog import Relocaliser, Watchdog, best_prior_nis
from testbed.models import RANGE_BEARING, UNIDENTIFIED, LaserScan, Measurement
from testbed.sensors.base import Reading
from testbed.sensors.lidar import lidar_noise

Array = NDArray[np.float64]


UNSURE_START_M = 0.1  # [m] an in-loop estimate that starts with a position sd above this (a
# global localisation) holds the robot, turning to look, until it is as sure as a relocalised one


@dataclass(frozen=True)
class LandmarkMap:
    """The landmark poles as the robot's map has them: what detections are paired with."""

    ids: NDArray[np.int64]  # (n,)
    xy: Array  # (n, 2) [m]

    @classmethod
    def of(cls, landmarks: Any) -> LandmarkMap:
        """The map of a world's ``landmarks`` (each with an ``id`` and a ``position``)."""
        return cls(np.array([m.id for m in landmarks], dtype=np.int64),
                   np.array([m.position for m in landmarks], dtype=float).reshape(-1, 2))


@dataclass(frozen=True)
class Pairing:
    """How one estimator paired one scan's detections with the map."""

    t: float  # [s] the scan's time
    ids: NDArray[np.int64]  # (m,) the landmark id each detection was paired with, or
    # UNIDENTIFIED: left out
    nodes: int = 0  # hypotheses the search visited
    capped: bool = False  # it stopped at its bound


def paired(measurement: Measurement, method: str, x: Array, P: Array, R: Array,
           landmarks: LandmarkMap, gate_probability: float | None,
           max_nodes: int) -> tuple[Measurement, Pairing]:
    """A range-bearing measurement with its items paired with the map's landmarks by
    ``method`` (``[estimators] association``; :mod:`testbed.estimators.association`) from the
    estimate ``x``, ``P`` and the per-item noise ``R`` the estimator believes in: the items
    paired, each with its landmark's id and position, and how each item was paired. With
    ``"known"``, the items keep the names the sensor gave them."""
    if method == "known":
        return measurement, Pairing(measurement.t, measurement.ids)
    m = len(measurement)
    if m == 0 or len(landmarks.ids) == 0:
        return (Measurement(measurement.model, measurement.z[:0], measurement.args[:0].reshape(
                    0, 2), measurement.R, measurement.ids[:0], measurement.t),
                Pairing(measurement.t, np.full(m, UNIDENTIFIED, dtype=np.int64)))
    if method == "nearest":
        found = association.nearest(measurement.z, x, P, landmarks.xy, R,
                                    gate_threshold(gate_probability, 2))
    else:
        found = association.jcbb(measurement.z, x, P, landmarks.xy, R,
                                 1.0 if gate_probability is None else gate_probability,
                                 max_nodes)
    keep = found.landmark >= 0
    ids = np.where(keep, landmarks.ids[np.maximum(found.landmark, 0)], UNIDENTIFIED)
    used = Measurement(measurement.model, measurement.z[keep],
                       landmarks.xy[found.landmark[keep]], measurement.R, ids[keep],
                       measurement.t)
    return used, Pairing(measurement.t, ids.astype(np.int64), found.nodes, found.capped)


def input_noise(config: ProcessNoiseConfig, wheel_base: float, dt: float) -> InputNoise:
    """The noise on the wheel distances that the scenario's process noise model states."""
    if config.model == "wheel":
        return WheelNoise(config.wheel_k, config.wheel_floor, config.wheel_c, config.per_friction,
                          config.wheel_common)
    return SpeedTurnNoise(config.sigma_v, config.sigma_gamma, dt, wheel_base)


def initial_estimate(config: EstimatorsConfig, start: Array, seed: int) -> Array:
    """Where every estimator of the run starts: a draw from ``N(start, P0)``, ``P0`` the
    scenario's ``initial_sigma``, from the run's own stream for it, the heading wrapped. The
    same draw for every estimator, so that they are compared from one start. With
    ``initial = "truth"`` they start at the true start."""
    z = stream(seed, "initial").standard_normal(3)
    if config.initial == "truth":
        return np.asarray(start, dtype=float).copy()
    x0 = np.asarray(start, dtype=float) + np.asarray(config.initial_sigma) * z
    x0[2] = models.wrap_angle(x0[2])
    return x0


def estimator_setups(config: EstimatorsConfig, x0: Array, wheel_base: float, dt: float,
                     noise: Mapping[str, Array], seed: int,
                     friction: Friction = friction_unknown,
                     world: World | None = None) -> list[EstimatorSetup]:
    """What each estimator of ``config.run`` is given: the same for all, but name and stream.
    ``friction`` is the floor's friction the robot is told it has at a point (for a process
    noise model that grows with 1/mu); ``world`` the map (its occupancy grid at
    ``config.map_resolution``)."""
    P0 = np.diag(np.square(config.initial_sigma))
    q: ProcessCovariance = process_covariance(input_noise(config.process_noise, wheel_base, dt),
                                              models.motion_jacobians, wheel_base, friction)
    return [EstimatorSetup(spec.name, x0, P0, wheel_base, dt, q, noise, config.gate_probability,
                           config.sigma_points, stream(seed, "estimators", spec.name),
                           world=world, map_resolution=config.map_resolution)
            for spec in config.run]


def build_estimator(spec: ComponentSpec, setup: EstimatorSetup, file: Path) -> Estimator:
    """Build one estimator through its factory and check that it meets the protocol; a
    plug-in that does not is a one-line ConfigError naming the scenario and the field."""
    where = f"estimators.{spec.name}"
    estimator: Estimator = registry.construct(registry.ESTIMATORS, spec, setup, file, where)
    for name, shape in (("x", (3,)), ("P", (3, 3))):
        if np.shape(getattr(estimator, name)) != shape:
            raise ConfigError(file, where, f"{spec.name} ({spec.source}): its {name} must "
                              f"have shape {shape}, not {np.shape(getattr(estimator, name))}")
    return estimator


def build_estimators(config: EstimatorsConfig, x0: Array, wheel_base: float, dt: float,
                     noise: Mapping[str, Array], seed: int, file: Path,
                     friction: Friction = friction_unknown,
                     world: World | None = None) -> dict[str, Estimator]:
    """The estimators of ``config.run``, by name in that order, all starting from ``x0``
    (also for replaying a recorded stream through them outside a run), with the ``world``
    for those that weigh scans against its map."""
    setups = estimator_setups(config, x0, wheel_base, dt, noise, seed, friction, world)
    return {setup.name: build_estimator(spec, setup, file)
            for spec, setup in zip(config.run, setups, strict=True)}


def diagnostics_of(estimator: Any, name: str = "") -> dict[str, float]:
    """What an estimator (called ``name``) reports of itself now (``diagnostics()``, optional
    for a plug-in), its values that are not finite left out; PluginStateError if it is not a
    table of numbers by name."""
    report = getattr(estimator, "diagnostics", None)
    if report is None:
        return {}
    found = report()
    if not isinstance(found, dict) or not all(
            isinstance(k, str) and isinstance(v, numbers.Real) and not isinstance(v, bool)
            for k, v in found.items()):  # numpy's numbers too
        raise PluginStateError("its diagnostics() must return a table of numbers by name, "
                               f"not {found!r:.60}", name)
    return {key: float(value) for key, value in found.items() if math.isfinite(value)}


class PluginStateError(Exception):
    """A plug-in estimator left in a state the run cannot go on from (its x or P of the wrong
    shape or kind, or, in the loop, not finite); :class:`Estimation` adds whose it is."""

    def __init__(self, problem: str, estimator: str = "") -> None:
        super().__init__(problem)
        self.problem = problem
        self.estimator = estimator


def state_problem(estimator: Any, in_loop: bool) -> str | None:
    """What is wrong with an estimator's x and P after a step, or None: each an array of
    numbers of shape (3,) and (3, 3), finite if it is the one the robot drives on, and P, where
    it is finite, a covariance."""
    try:
        x = np.asarray(estimator.x, dtype=float)
        P = np.asarray(estimator.P, dtype=float)
    except (AttributeError, TypeError, ValueError):
        return "its x and P must be arrays of numbers"
    if x.shape != (3,) or P.shape != (3, 3):
        return f"its x and P must have shapes (3,) and (3, 3), not {x.shape} and {P.shape}"
    finite = bool(np.isfinite(x).all() and np.isfinite(P).all())
    if in_loop and not finite:
        return "its estimate is not finite, and the robot drives on it"
    if finite:  # its NEES takes P^-1
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return "its P is not a covariance (symmetric and positive definite)"
        # symmetric to the round-off of its largest entry: F P F^T of a symmetric P leaves
        # 1e-26 against 3e-26 where the pose's terms meet, which is not asymmetry
        if not np.allclose(P, P.T, rtol=0.0, atol=1e-9 * float(np.max(np.abs(P)))):
            return "its P is not a covariance (symmetric and positive definite)"
    return None


@dataclass
class DiagnosticSeries:
    """One diagnostic of one estimator at each update that reported it."""

    times: list[float] = field(default_factory=list)  # [s]
    values: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Cloud:
    """What a sampling estimator showed of itself after a scan (its ``cloud()``): its
    particles (or a subsample of them) and their weights, and the beams it weighed."""

    t: float  # [s] the scan's time
    particles: Array  # (n, 3) [m, m, rad]
    weights: Array  # (n,)
    beams: Array  # (b, 2, 2) [m] each beam from the lidar to its end, from the estimate


@dataclass(frozen=True)
class Relocalisation:
    """The in-loop estimator set again from the landmarks: when it was judged lost, when the
    fix came, and the estimate before and after [m, m, rad]."""

    lost_at: float  # [s]
    t: float  # [s]
    before: tuple[float, float, float]
    after: tuple[float, float, float]


def reset_estimate(estimator: Any, x: Array, P: Array) -> None:
    """Set an estimator's estimate and covariance: through its ``reset(x, P)`` if it has one
    (ours do), else by assigning ``x`` and ``P``."""
    reset = getattr(estimator, "reset", None)
    if callable(reset):
        reset(x, P)
    else:
        estimator.x, estimator.P = np.array(x, dtype=float), np.array(P, dtype=float)


class Estimation:
    """The run's estimators, by name in run order; one of them is in the loop. Each has a
    :class:`~testbed.loop.watchdog.Watchdog`; with a ``relocaliser``, the in-loop one is set
    again from the landmarks once lost, and :attr:`holding` is true until it has been."""

    def __init__(self, estimators: dict[str, Estimator], in_loop: str,
                 watchdog: WatchdogConfig | None = None,
                 relocaliser: Relocaliser | None = None,
                 plugins: frozenset[str] = frozenset(),
                 landmarks: LandmarkMap | None = None,
                 associations: Mapping[str, str] | None = None,
                 gate_probability: float | None = 0.999,
                 max_nodes: int = association.DEFAULT_MAX_NODES) -> None:
        """``plugins``: the names of the estimators whose state is checked after every step
        (:func:`state_problem`): a plug-in's, which the testbed does not vouch for.
        ``associations``: how each estimator pairs the lidar's detections with the map
        ``landmarks`` (default ``"known"``: by the names the sensor gives), with the gate
        ``gate_probability`` and JCBB's bound ``max_nodes``. An estimator with a true
        ``associates`` attribute is given the detections as they are, to pair itself."""
        self.estimators = estimators
        self.plugins = plugins
        self.in_loop = estimators[in_loop]
        self.in_loop_name = in_loop
        self.cpu = {name: 0.0 for name in estimators}  # [s] process time in each
        self.landmarks = landmarks if landmarks is not None else LandmarkMap(
            np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
        given = dict(associations or {})
        self.associations = {name: ("own" if getattr(estimator, "associates", False) is True
                                    else given.get(name, "known"))
                             for name, estimator in estimators.items()}
        self.gate_probability = gate_probability
        self.max_nodes = max_nodes
        # each lidar scan's pairing, per estimator that the run pairs for (not "own")
        self.pairings: dict[str, list[Pairing]] = {
            name: [] for name, method in self.associations.items() if method != "own"}
        self.diagnostics: dict[str, dict[str, DiagnosticSeries]] = {n: {} for n in estimators}
        config = watchdog if watchdog is not None else WatchdogConfig()
        self.watchdogs = {name: Watchdog(config) for name in estimators}
        self.relocaliser = relocaliser
        self.relocalisations: list[Relocalisation] = []
        self._resume = (config.resume_sigma_m**2, config.resume_sigma**2)
        # set again, or started knowing nothing (a global localisation), and not yet sure
        # enough of itself to drive on
        P = np.asarray(self.in_loop.P, dtype=float)
        self._settling = bool(max(P[0, 0], P[1, 1]) > UNSURE_START_M**2)
        # the robot has moved since the last scan judged lost or not: scans taken standing
        # still (waiting for a person) see the same thing again and are not judged anew
        self._moved = True
        # each sampling estimator's cloud after each scan, when kept (for a recording)
        self.keep_clouds = False
        self.clouds: dict[str, list[Cloud]] = {name: [] for name in estimators}

    @property
    def holding_since(self) -> float:
        """When the in-loop estimator was last judged lost [s] (0 if never)."""
        return self.relocaliser.began_at if self.relocaliser is not None else 0.0

    @property
    def relocalising(self) -> bool:
        """Whether the in-loop estimator is lost and not yet set again."""
        return self.relocaliser is not None and self.relocaliser.active

    @property
    def holding(self) -> bool:
        """Whether the in-loop estimator is lost, or set again (or started with a position
        sd above :data:`UNSURE_START_M`) but not yet sure enough of itself (its position's and
        heading's standard deviations above ``resume_sigma_m`` and ``resume_sigma_deg``):
        the robot should not drive on its estimate."""
        return self.relocalising or self._settling

    def process(self, k: int, readings: list[Reading]) -> None:
        """Predict every estimator with the tick's wheel distances (from the second tick on:
        the first reading is the rest before the clock started), then update every one with
        each measurement, in the order the sensors were read; watch each one's consistency,
        and relocalise the in-loop one when it is lost."""
        for reading in readings:
            if reading.odometry is not None and k > 0 and np.any(reading.odometry != 0.0):
                self._moved = True
            if reading.odometry is not None and k > 0:
                for name, estimator in self.estimators.items():
                    began = time.process_time()
                    estimator.predict(reading.odometry)
                    self.cpu[name] += time.process_time() - began
                    if name in self.plugins:
                        self._check(name, "predict")
                if self.relocalising:
                    assert self.relocaliser is not None
                    self.relocaliser.move(reading.odometry, reading.t)
        for reading in readings:
            measurement = reading.measurement
            if measurement is None:
                continue
            for name, estimator in self.estimators.items():
                used = self._paired(name, estimator, measurement, reading.sensor == "lidar")
                rejected = int(getattr(estimator, "rejected", 0))
                watched = (len(measurement) > 0 and name == self.in_loop_name
                           and self.relocaliser is not None and not self.relocalising
                           and self._moved)
                prior = None
                if watched:
                    prior = self._prior_nis(estimator, measurement, used)
                    self._moved = False  # judged: the next scan judged must come from elsewhere
                began = time.process_time()
                estimator.update(used)
                self.cpu[name] += time.process_time() - began
                if name in self.plugins:
                    self._check(name, "update")
                if len(used):
                    self._note_diagnostics(name, estimator, measurement.t)
                    gated = int(getattr(estimator, "rejected", 0)) - rejected
                    self.watchdogs[name].observe(measurement.t, estimator, len(used), gated)
                if prior is not None and self.watchdogs[name].judge_lost(prior):
                    assert self.relocaliser is not None
                    self.relocaliser.begin(measurement.t, np.asarray(estimator.x))
            if self.relocalising and len(measurement):
                self._relocalise(measurement)
            elif self._settling:
                self._settling = not self._sure_enough()
        for reading in readings:
            if reading.scan is not None:
                self._weigh_scan(reading.scan)
                if self._settling and not self.relocalising:
                    self._settling = not self._sure_enough()

    def _sure_enough(self) -> bool:
        """Whether the in-loop estimate is sure enough to drive on: its position's and
        heading's standard deviations within ``resume_sigma_m`` and ``resume_sigma_deg``."""
        P = np.asarray(self.in_loop.P)
        return bool(max(P[0, 0], P[1, 1]) <= self._resume[0] and P[2, 2] <= self._resume[1])

    def _weigh_scan(self, scan: LaserScan) -> None:
        """Give a whole scan to every estimator that weighs scans (``update_scan``)."""
        for name, estimator in self.estimators.items():
            weigh = getattr(estimator, "update_scan", None)
            if not callable(weigh):
                continue
            began = time.process_time()
            weigh(scan)
            self.cpu[name] += time.process_time() - began
            if name in self.plugins:
                self._check(name, "update_scan")
            self._note_diagnostics(name, estimator, scan.t)
            show = getattr(estimator, "cloud", None)
            if self.keep_clouds and callable(show):
                particles, weights, beams = show()
                self.clouds[name].append(Cloud(scan.t, np.asarray(particles, dtype=float),
                                               np.asarray(weights, dtype=float),
                                               np.asarray(beams, dtype=float).reshape(-1, 2, 2)))

    def _paired(self, name: str, estimator: Any, measurement: Measurement,
                scan: bool) -> Measurement:
        """The measurement as the estimator ``name`` is given it: the lidar's (a ``scan``), or
        any range-bearing one whose items name nothing, paired with the map by its
        association (:func:`paired`), noted for the results when it is a scan; any other as
        it came."""
        method = self.associations[name]
        if (method == "own" or measurement.model.name != RANGE_BEARING.name
                or not (scan or not measurement.identified)):
            return measurement  # another sensor's, naming its own items
        own_R = getattr(estimator, "R", None)
        R = (np.asarray(own_R, dtype=float) if own_R is not None and np.shape(own_R) == (2, 2)
             else measurement.R)
        used, pairing = paired(measurement, method, np.asarray(estimator.x, dtype=float),
                               np.asarray(estimator.P, dtype=float), R, self.landmarks,
                               self.gate_probability, self.max_nodes)
        if scan:
            self.pairings[name].append(pairing)
        return used

    def _prior_nis(self, estimator: Any, measurement: Measurement,
                   used: Measurement) -> float:
        """A scan's best observation's NIS per dof against the estimate before its update, for
        the lost test (:func:`~testbed.loop.watchdog.best_prior_nis`). Detections that name no
        pole are judged as the estimator paired them: none paired, jointly with the map, is
        as lost as a scan gets (inf); each paired one by its NIS. (The best pairing of each
        with any pole of the map would not do: on a map of poles every 0.4 m, some pole is
        always near a detection, however lost the estimate.)"""
        if measurement.identified:
            return best_prior_nis(estimator, measurement)
        if len(used) == 0:
            return math.inf
        return best_prior_nis(estimator, used)

    def doubt(self, t: float) -> None:
        """Take the in-loop estimate for lost at ``t`` [s] (the robot has stood blocked by what
        its map does not explain for too long) and find it again, if there is a relocaliser
        and it is not already looking."""
        if self.relocaliser is not None and not self.relocalising:
            self.relocaliser.begin(t, np.asarray(self.in_loop.x))

    def _check(self, name: str, step: str) -> None:
        problem = state_problem(self.estimators[name], name == self.in_loop_name)
        if problem is not None:
            raise PluginStateError(f"after {step}(), {problem}", name)

    def _relocalise(self, measurement: Any) -> None:
        assert self.relocaliser is not None
        self.relocaliser.observe(measurement)
        fix = self.relocaliser.fix(getattr(self.in_loop, "R", None))
        if fix is None:
            return
        before = tuple(float(v) for v in self.in_loop.x)
        reset_estimate(self.in_loop, *fix)
        self.relocaliser.active = False
        self._settling = True
        self.watchdogs[self.in_loop_name].reset()
        after = tuple(float(v) for v in fix[0])
        self.relocalisations.append(Relocalisation(self.relocaliser.began_at, measurement.t,
                                                   (before[0], before[1], before[2]),
                                                   (after[0], after[1], after[2])))

    def _note_diagnostics(self, name: str, estimator: Any, t: float) -> None:
        for key, value in diagnostics_of(estimator, name).items():
            series = self.diagnostics[name].setdefault(key, DiagnosticSeries())
            series.times.append(t)
            series.values.append(value)


def scenario_estimation(scenario: Scenario, seed: int, wheel_base: float,
                        noise: Mapping[str, Array], relocalise: bool = True) -> Estimation:
    """The estimation stage of a run of ``scenario`` with ``seed``, or of a replay of one's
    sensor stream: every estimator of ``[estimators] run`` from the run's one start
    (:func:`initial_estimate`), the in-loop one watched and, with ``relocalise`` and the
    scenario's watchdog asking for it, set again from the landmarks once lost. ``wheel_base``
    is the one the software knows [m], ``noise`` the R each measurement model has."""
    config = scenario.estimators
    x0 = initial_estimate(config, np.array(scenario.start), seed)
    watchdog = config.watchdog
    relocaliser = (Relocaliser(wheel_base, lidar_noise(scenario), config.gate_probability,
                               watchdog.fix_observations,
                               landmarks=scenario.world.landmark_positions())
                   if watchdog.relocalise and relocalise else None)
    return Estimation(
        build_estimators(config, x0, wheel_base, 1.0 / scenario.rates.control_hz, noise, seed,
                         scenario.path, scenario.assumed_friction_at, scenario.world),
        config.in_loop, watchdog, relocaliser,
        frozenset(spec.name for spec in config.run if spec.source != "testbed"),
        LandmarkMap.of(scenario.world.landmarks), dict(config.association),
        config.gate_probability, config.jcbb_max_nodes)
