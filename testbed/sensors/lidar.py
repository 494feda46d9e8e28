"""The ray-cast lidar: a fan of ``rayTestBatch`` rays from the lidar link, and the landmark
observations derived from the rays that hit each pole.

How an observation is made from the rays (all in the lidar's own frame first):
- the bearing of a pole is the mean angle of the rays that hit it (the rays that see a pole
  are a contiguous fan around its centre unless something hides part of it);
- the range to its centre is the median, over its rays, of where each ray's hit puts the
  centre of a circle of the pole's radius on that bearing (:func:`centre_distance`): with
  noisy rays the shortest hit plus the radius would be biased short by the noise;
- the centre so found is moved into the robot's base frame (the axle centre) with the lidar's
  mount offset, and the range and bearing reported are from the base origin, the point whose
  pose the filters estimate.
A pole is reported only when its whole outline is in view: hit by at least ``min_hits``
(``[lidar] min_hits``, 2) rays with no return from anything else between them (a ray that
returned nothing, a dropout, may), not touching the edge of the field of view, and with
neither neighbouring ray stopped by something nearer. A pole cut short by the edge or
by an occluder would have its bearing pulled off its centre (by up to half its angular width:
4 degrees for a 2 cm pole at 0.3 m). Occlusion and the field of view are physical: a pole
behind a wall is never hit.

The rays are what a small time-of-flight lidar measures: each ray's range has Gaussian noise
(``lidar.ray_range_sigma_m``) and each ray may return nothing (``lidar.ray_dropout``), so the
observations' errors come from the sensor and the geometry. :class:`LidarSensor` is what the
sensing stage reads: scans (optionally taken over ``scan_time_s`` while the robot moves, and
delivered ``latency_s`` late), the paper's per-landmark noise if the scenario asks for it, and
the observations as a range-bearing :class:`~testbed.models.Measurement` of the known
landmarks they came from.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Fault, Landmark, LidarConfig, Scenario
from testbed.core.geometry import yaw_from_quaternion
from testbed.core.streams import stream
from testbed.models import (
    RANGE_BEARING,
    UNIDENTIFIED,
    LaserScan,
    Measurement,
    motion,
    poles_reported,
    range_bearing_residual,
    wrap_angle,
)
from testbed.sensors import detection
from testbed.sensors.base import Reading, SensorSetup
from testbed.sensors.encoders import counted_angles
from testbed.sim import faults as fault_effects
from testbed.sim.physics import pybullet
from testbed.sim.robot import RAYS_SKIP_ROBOT, Robot
from testbed.sim.scene import SceneBodies


@dataclass(frozen=True)
class Scan:
    """One sweep of the lidar as it measured it: noise and dropouts in, and each ray from where
    the lidar was when that ray was taken. Angles are relative to the lidar's heading."""

    origins: NDArray[np.float64]  # (n, 3) lidar position in the world at each ray [m]
    headings: NDArray[np.float64]  # (n,) lidar yaw in the world at each ray [rad]
    angles: NDArray[np.float64]  # (n,) [rad]
    ranges: NDArray[np.float64]  # (n,) [m] measured; max_range where nothing returned
    hit: NDArray[np.bool_]  # (n,) the ray returned something
    landmark: NDArray[np.int64]  # (n,) index into the world's landmarks, -1 if none

    @property
    def origin(self) -> NDArray[np.float64]:
        """Where the lidar was at the scan's first ray (3,) [m]."""
        return self.origins[0]

    @property
    def heading(self) -> float:
        return float(self.headings[0])

    def endpoints(self) -> NDArray[np.float64]:
        """Where each ray ended, (n, 3) world [m]."""
        a = self.headings + self.angles
        return np.stack([self.origins[:, 0] + self.ranges * np.cos(a),
                         self.origins[:, 1] + self.ranges * np.sin(a), self.origins[:, 2]],
                        axis=1)


@dataclass(frozen=True)
class Observations:
    """Poles seen in one scan: range [m] and bearing [rad] from the base frame, and the id of
    the landmark each is as the robot's perception names it (the oracle detector's; the scan
    detector names none: :data:`~testbed.models.UNIDENTIFIED`). ``truth`` is which landmark
    each truly is, as the simulator knows it (UNIDENTIFIED: none, a false detection): for
    measuring the perception, never given to the estimators."""

    ids: NDArray[np.int64]  # (m,) landmark ids as the robot's perception names them
    ranges: NDArray[np.float64]  # (m,)
    bearings: NDArray[np.float64]  # (m,)
    truth: NDArray[np.int64] | None = None  # (m,) the true landmark ids; None: ids are true

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def true_ids(self) -> NDArray[np.int64]:
        """(m,) which landmark each observation truly is, UNIDENTIFIED for none."""
        return self.ids if self.truth is None else self.truth

    def with_noise(self, range_sigma: float, bearing_sigma: float,
                   rng: np.random.Generator) -> Observations:
        """The same observations with additive zero-mean Gaussian noise drawn from ``rng``."""
        if len(self) == 0 or (range_sigma == 0.0 and bearing_sigma == 0.0):
            return self
        noise = rng.standard_normal((2, len(self)))
        return Observations(self.ids, self.ranges + range_sigma * noise[0],
                            wrap_angle(self.bearings + bearing_sigma * noise[1]), self.truth)


NO_OBSERVATIONS = Observations(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))


def centre_distance(ranges: NDArray[np.float64], offsets: NDArray[np.float64],
                    radius: float) -> float:
    """The distance [m] to a pole's centre from the rays that hit it: each ray that hits the
    pole at range ``d``, ``offset`` [rad] off the pole's bearing, puts the centre at
    ``d cos(offset) + sqrt(radius^2 - (d sin(offset))^2)``; the median of those, so that the
    grazing rays at the pole's edges (where a little range noise moves the estimate a lot)
    cannot pull it."""
    across = np.minimum(np.abs(ranges * np.sin(offsets)), radius)
    return float(np.median(ranges * np.cos(offsets) + np.sqrt(radius**2 - across**2)))


class Lidar:
    """A planar lidar mounted on the robot's lidar link. Its rays skip the robot's own links
    (their collision group), so a ray taken from where the lidar was a moment ago never hits
    the robot where it is now."""

    def __init__(self, client: int, robot: Robot, scene: SceneBodies,
                 config: LidarConfig) -> None:
        self.client = client
        self.robot = robot
        self.scene = scene
        self.config = config
        self.min_hits = config.min_hits
        self.angles = np.linspace(-config.fov / 2, config.fov / 2, config.rays)
        self.detector = detection_settings(config, scene.landmark_radius)
        # body id -> whether it is a landmark's pole (one lookup per ray instead of a search)
        self._is_landmark = np.zeros(max(scene.landmarks, default=-1) + 2, dtype=bool)
        self._is_landmark[list(scene.landmarks)] = True

    def pose(self) -> tuple[NDArray[np.float64], float]:
        """The lidar's position (3,) [m] and yaw [rad] in the world now."""
        p = pybullet()
        state = p.getLinkState(self.robot.body, self.robot.lidar_link,
                               computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), yaw_from_quaternion(state[5])

    def cast(self, origins: NDArray[np.float64], headings: NDArray[np.float64],
             rng: np.random.Generator | None = None) -> Scan:
        """Cast each ray from its own lidar pose; with ``rng``, add the rays' range noise and
        dropouts (always one normal and one uniform draw per ray, whatever the settings)."""
        p = pybullet()
        world_angles = headings + self.angles
        r = self.config.max_range
        ends = np.stack([origins[:, 0] + r * np.cos(world_angles),
                         origins[:, 1] + r * np.sin(world_angles), origins[:, 2]], axis=1)
        results = p.rayTestBatch(origins.tolist(), ends.tolist(), numThreads=1,
                                 collisionFilterMask=RAYS_SKIP_ROBOT,
                                 physicsClientId=self.client)
        # each result is (body, link, fraction, position, normal): transposed in one go
        bodies, _, fractions, positions, _ = zip(*results, strict=True)
        body = np.array(bodies, dtype=int)
        hit = body >= 0
        ranges = np.where(hit, np.array(fractions) * r, r)
        landmark = np.full(len(results), -1, dtype=np.int64)
        lookup = self._is_landmark
        on_pole = hit & lookup[np.where(hit & (body < len(lookup)), body, -1)]
        if on_pole.any():
            points = np.array([positions[i][:2] for i in np.flatnonzero(on_pole).tolist()])
            landmark[on_pole] = self.scene.landmark_at(points)
        if rng is not None:
            noise = rng.standard_normal(len(ranges))
            kept = rng.random(len(ranges)) >= self.config.ray_dropout
            hit = hit & kept
            ranges = np.where(hit, np.clip(ranges + self.config.ray_range_sigma * noise, 0.0, r),
                              r)
            landmark = np.where(hit, landmark, -1)
        return Scan(origins, headings, self.angles, ranges, hit, landmark)

    def scan(self, rng: np.random.Generator | None = None) -> tuple[Scan, Observations]:
        """Cast every ray now; returns the scan and the landmark observations made from it."""
        origin, heading = self.pose()
        n = len(self.angles)
        scan = self.cast(np.tile(origin, (n, 1)), np.full(n, heading), rng)
        return scan, self.observe(scan)

    def observe(self, scan: Scan) -> Observations:
        """The pole observations made from a scan's rays by the scenario's detector
        (``[lidar] detector``), from the base frame as the robot's software knows the lidar's
        mount (nominal)."""
        if self.config.detector == "scan":
            return self.detect(scan)
        return self.oracle(scan)

    def to_base(self, distance: NDArray[np.float64], bearing: NDArray[np.float64],
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Range and bearing of points seen at ``distance`` and ``bearing`` from the lidar,
        from the base origin, through the lidar's nominal mount."""
        return lidar_to_base(self.robot.nominal.lidar_offset, distance, bearing)

    def oracle(self, scan: Scan) -> Observations:
        """The oracle's observations: the rays grouped by the pole each hit, which names it."""
        indices = poles_reported(scan.landmark, scan.hit, scan.ranges, self.min_hits)
        distances, bearings = [], []
        for index in indices:
            rays = scan.landmark == index
            bearing = float(np.mean(scan.angles[rays]))
            distances.append(centre_distance(scan.ranges[rays], scan.angles[rays] - bearing,
                                             float(self.scene.landmark_radius[index])))
            bearings.append(bearing)
        ranges, base_bearings = self.to_base(np.array(distances), np.array(bearings))
        return Observations(self.scene.landmark_ids[indices].astype(np.int64), ranges,
                            base_bearings)

    def detect(self, scan: Scan) -> Observations:
        """The scan detector's observations (:mod:`testbed.sensors.detection`): poles found
        from the ranges and angles alone, named by none; each one's ``truth`` is the pole
        most of its rays hit, if most did (else it is a false detection)."""
        found = detection.detect_poles(scan.angles, scan.ranges, scan.hit, self.detector,
                                       self.config.max_range)
        ranges, bearings = self.to_base(found.ranges, found.bearings)
        truth = np.full(len(found), UNIDENTIFIED, dtype=np.int64)
        for i, (first, last) in enumerate(zip(found.first.tolist(), found.last.tolist(),
                                              strict=True)):
            labels = scan.landmark[first:last + 1][scan.hit[first:last + 1]]
            if len(labels):
                values, counts = np.unique(labels, return_counts=True)
                best = int(np.argmax(counts))
                if values[best] >= 0 and 2 * counts[best] > len(labels):
                    truth[i] = self.scene.landmark_ids[int(values[best])]
        return Observations(np.full(len(found), UNIDENTIFIED, dtype=np.int64), ranges,
                            bearings, truth)

    def in_view(self, scan: Scan) -> NDArray[np.int64]:
        """The ids of the poles whose whole outline a scan's rays saw (the oracle's rule,
        :func:`~testbed.models.poles_reported`): what a perfect detector would report."""
        indices = poles_reported(scan.landmark, scan.hit, scan.ranges, self.min_hits)
        return self.scene.landmark_ids[indices].astype(np.int64)


def landmark_measurement(observed: Observations,
                         positions: dict[int, tuple[float, float]],
                         bias: NDArray[np.float64], R: NDArray[np.float64],
                         t: float) -> Measurement:
    """A scan's observations as the estimators get them: a range-bearing measurement at
    ``t`` [s] of the landmarks they name (each one's map ``positions``; NaN for one named by
    none), less the ``bias`` (range [m], bearing [rad]) a calibration measured, with the
    per-landmark ``R``. A run's lidar and a bag's replay make it alike."""
    z = range_bearing_residual(np.column_stack([observed.ranges, observed.bearings]), bias)
    at = np.array([positions.get(int(i), (np.nan, np.nan))
                   for i in observed.ids]).reshape(-1, 2)
    return Measurement(RANGE_BEARING, z, at, R, observed.ids, t)


def lidar_to_base(offset: tuple[float, float, float], distance: NDArray[np.float64],
                  bearing: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                         NDArray[np.float64]]:
    """Range and bearing from the base origin of points seen at ``distance`` [m] and
    ``bearing`` [rad] from a lidar mounted at ``offset`` (x, y, z [m]) in the base frame."""
    ox, oy, _ = offset
    cx, cy = ox + distance * np.cos(bearing), oy + distance * np.sin(bearing)
    return np.hypot(cx, cy), np.arctan2(cy, cx)


def scan_ray_poses(ray_times: NDArray[np.float64], times: NDArray[np.float64],
                   wheels: NDArray[np.float64], odometry: tuple[float, float, float],
                   mount: NDArray[np.float64]) -> NDArray[np.float64]:
    """The lidar's pose (n, 3) at each ray, taken at ``ray_times`` [s], in the base frame at
    the scan's start: dead reckoning from the wheel joints' angles ``wheels`` (k, 2) [rad] at
    ``times`` (k,) [s] with the left and right radii and wheel base ``odometry`` [m] the
    software knows, interpolated between them, and the lidar's ``mount`` (x, y, yaw)."""
    left, right, wheel_base = odometry
    rolled = np.diff(wheels, axis=0) * np.array([left, right])
    base = np.zeros((len(wheels), 3))
    for i, u in enumerate(rolled):
        base[i + 1] = motion(base[i], u, wheel_base)
    yaw = np.unwrap(base[:, 2])
    bx, by, byaw = (np.interp(ray_times, times, base[:, 0]),
                    np.interp(ray_times, times, base[:, 1]), np.interp(ray_times, times, yaw))
    c, s = np.cos(byaw), np.sin(byaw)
    return np.column_stack([bx + c * mount[0] - s * mount[1],
                            by + s * mount[0] + c * mount[1], byaw + mount[2]])


def detection_settings(config: LidarConfig,
                       radii: NDArray[np.float64]) -> detection.DetectorConfig:
    """The scan detector's settings for a lidar: the scenario's ``[lidar.pole_detector]``,
    the poles' radius the map's median where it names none, and the rays' noise and dropout
    rate as the lidar's datasheet states them."""
    poles = config.pole_detector
    radius = poles.radius if poles.radius is not None else (
        float(np.median(radii)) if len(radii) else 0.02)
    return detection.DetectorConfig(radius=radius, radius_tolerance=poles.radius_tolerance,
                                    jump=poles.jump, min_points=poles.min_points,
                                    max_residual=poles.max_residual,
                                    ray_sigma=max(config.ray_range_sigma, 1e-4),
                                    lost_ray=config.ray_dropout)


@dataclass(frozen=True)
class ScanRecord:
    """One scan as the run saw it: the rays, and the observations as the estimators received
    them (noise added)."""

    t: float  # [s] when the scan began (the time its observations are stamped with)
    scan: Scan
    observations: Observations
    spurious: NDArray[np.bool_] | None = None  # (m,) which observations are a fault's false
    # returns; None: none are
    faults: tuple[str, ...] = ()  # the lidar faults in force for this scan
    in_view: NDArray[np.int64] | None = None  # the ids of the poles wholly in view (truth)
    truth_known: bool = True  # whether the observations' truth is known (not a replayed bag's)


class LidarSensor:
    """The lidar as a sensor of the loop. A scan begins every ``period`` control ticks; its
    rays are taken over ``lidar.scan_time_s`` (the lidar's pose for each ray interpolated
    between the control ticks, the world being static), their noise and dropouts drawn from
    ``rng``; the observations made from them get the scenario's per-landmark noise
    (``lidar.landmark_noise``) from ``rng`` too, and reach the estimators ``lidar.latency_s``
    later, stamped with the time the scan began, as a range-bearing measurement of the
    landmarks they name with the filters' ``R``, less the ``bias`` (range [m], bearing [rad]) a
    calibration measured. The scenario's lidar ``faults`` apply to the scans begun while they
    are in force (:mod:`testbed.sim.faults`), their false returns drawn from ``fault_rng``."""

    name = "lidar"

    def __init__(self, lidar: Lidar, period: int, landmarks: tuple[Landmark, ...],
                 R: NDArray[np.float64], rng: np.random.Generator,
                 bias: tuple[float, float] = (0.0, 0.0), faults: tuple[Fault, ...] = (),
                 fault_rng: np.random.Generator | None = None,
                 scan_interval_s: float = 0.2,
                 odometry: tuple[float, float, float] | None = None,
                 ticks_per_rev: float = 0.0) -> None:
        """``odometry``: the left and right wheel radii and the wheel base [m] the robot's
        software knows, with which the scan's rays are placed by what the wheel encoders
        (of ``ticks_per_rev`` counts a revolution) counted while it was under way (default:
        the drawing's)."""
        self.lidar = lidar
        nominal = lidar.robot.nominal
        self.odometry = odometry if odometry is not None else (
            nominal.wheel_radius, nominal.wheel_radius, nominal.wheel_base)
        self.scan_interval_s = scan_interval_s  # [s] from one scan's start to the next's
        self.ticks_per_rev = ticks_per_rev
        self.faults = tuple(f for f in faults
                            if f.kind in ("lidar_blackout", "spurious_landmarks", "lidar_bias"))
        self.fault_rng = fault_rng if fault_rng is not None else np.random.default_rng(0)
        self._ids = np.array(sorted(m.id for m in landmarks), dtype=np.int64)
        self.bias = np.array(bias, dtype=float)
        self.scan_period = period
        config = lidar.config
        self.period = 1 if config.scan_time > 0 or config.latency > 0 else period
        self.R = R
        self.rng = rng
        self._positions = {m.id: m.position for m in landmarks}
        self._ticks = 0  # reads so far
        # the scan under way: at each tick, the time, the lidar's true position and yaw, and
        # the wheel joints' angles (what the encoders count)
        self._poses: list[tuple[float, NDArray[np.float64], float, NDArray[np.float64]]] = []
        self._waiting: deque[tuple[float, Reading]] = deque()  # (due, reading)

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        return {RANGE_BEARING.name: self.R}

    def read(self, t: float) -> Reading | None:
        config = self.lidar.config
        starts = self._ticks % self.scan_period == 0 if self.period == 1 else True
        self._ticks += 1
        if self._poses or starts:
            origin, heading = self.lidar.pose()
            wheels = (np.array(counted_angles(self.lidar.robot.wheel_angles(),
                                              self.ticks_per_rev))
                      if config.scan_time > 0 else np.zeros(2))
            if self._poses:  # a scan under way: one more pose, and the end if it is time
                self._poses.append((t, origin, heading, wheels))
                if t >= self._poses[0][0] + config.scan_time - 1e-9:
                    self._finish_scan()
            if starts:
                self._poses = [(t, origin, heading, wheels)]
                if config.scan_time == 0:
                    self._finish_scan()
        if self._waiting and self._waiting[0][0] <= t + 1e-9:
            return self._waiting.popleft()[1]
        return None

    def _finish_scan(self) -> None:
        """Cast the rays of the scan under way and queue its reading for delivery."""
        config = self.lidar.config
        times = np.array([s[0] for s in self._poses])
        began = float(times[0])
        n = len(self.lidar.angles)
        mount = np.array([*self.lidar.robot.nominal.lidar_offset[:2], 0.0])
        if len(self._poses) == 1:
            origins = np.tile(self._poses[0][1], (n, 1))
            headings = np.full(n, self._poses[0][2])
            ray_poses = np.tile(mount, (n, 1))
        else:
            ray_times = began + config.scan_time * np.linspace(0.0, 1.0, n)
            positions = np.array([s[1] for s in self._poses])
            yaws = np.unwrap([s[2] for s in self._poses])
            origins = np.column_stack([np.interp(ray_times, times, positions[:, i])
                                       for i in range(3)])
            headings = np.interp(ray_times, times, yaws)
            ray_poses = self._ray_poses(ray_times, times, mount)
        self._poses = []
        scan = self.lidar.cast(origins, headings, self.rng)
        seen = self.lidar.observe(scan)
        noise = config.landmark_noise_at(began)
        observed = seen.with_noise(noise.range_sigma, noise.bearing_sigma, self.rng)
        spurious: NDArray[np.bool_] | None = None
        kinds: tuple[str, ...] = ()
        if self.faults:
            scan, observed, spurious, kinds = self._with_faults(began, scan, observed)
        measurement = landmark_measurement(observed, self._positions, self.bias, self.R, began)
        reading = Reading(self.name, began, measurement=measurement,
                          raw=ScanRecord(began, scan, observed, spurious, kinds,
                                         self.lidar.in_view(scan)),
                          scan=self._laser_scan(began, scan, ray_poses, kinds))
        self._waiting.append((began + config.latency, reading))

    def _ray_poses(self, ray_times: NDArray[np.float64], times: NDArray[np.float64],
                   mount: NDArray[np.float64]) -> NDArray[np.float64]:
        """The lidar's pose at each ray in the base frame at the scan's start, from the
        wheel angles the encoders counted at each tick of the scan (dead reckoning with the
        radii and wheel base the software knows), interpolated between the ticks."""
        return scan_ray_poses(ray_times, times, np.array([s[3] for s in self._poses]),
                              self.odometry, mount)

    def _laser_scan(self, began: float, scan: Scan, poses: NDArray[np.float64],
                    faults: tuple[str, ...]) -> LaserScan:
        """The scan as the robot's software receives it: ranges, angles and which rays
        returned, each ray's pose from the encoders, with the ``lidar_bias`` fault's offsets
        in force (a blackout's blank scan is already blank). The ranges of the rays that
        returned are single precision, as a lidar's driver gives them (a ROS LaserScan's
        float32), so that the scan a bag holds is the scan the estimators weighed. The
        calibration's bias is the pole observations' and is not taken off the rays."""
        ranges, angles = scan.ranges, scan.angles
        range_bias, bearing_bias = (fault_effects.lidar_bias(self.faults, began)
                                    if "lidar_bias" in faults else (0.0, 0.0))
        if range_bias:
            ranges = np.where(scan.hit, np.clip(ranges + range_bias, 0.0,
                                                self.lidar.config.max_range), ranges)
        ranges = np.where(scan.hit, ranges.astype(np.float32).astype(np.float64), ranges)
        if bearing_bias:
            angles = angles + bearing_bias
        return LaserScan(began, angles, ranges, scan.hit, self.lidar.config.max_range, poses)

    def _with_faults(self, t: float, scan: Scan, observed: Observations,
                     ) -> tuple[Scan, Observations, NDArray[np.bool_] | None, tuple[str, ...]]:
        """The scan begun at ``t`` and its observations as the lidar's faults in force leave
        them, which observations are false returns, and the faults' kinds."""
        config = self.lidar.config
        kinds = tuple(sorted({f.kind for f in self.faults if f.active(t)}))
        if "lidar_blackout" in kinds:
            n = len(scan.angles)
            blank = Scan(scan.origins, scan.headings, scan.angles, np.full(n, config.max_range),
                         np.zeros(n, dtype=bool), np.full(n, -1, dtype=np.int64))
            return blank, NO_OBSERVATIONS, None, kinds
        ids, ranges, bearings = observed.ids, observed.ranges, observed.bearings
        truth = observed.true_ids
        range_bias, bearing_bias = fault_effects.lidar_bias(self.faults, t)
        if "lidar_bias" in kinds:
            ranges, bearings = ranges + range_bias, wrap_angle(bearings + bearing_bias)
        spurious = None
        for fault in fault_effects.in_force(self.faults, "spurious_landmarks", t):
            false_ids, false_ranges, false_bearings = fault_effects.spurious_returns(
                self.fault_rng, fault.rate_hz, self.scan_interval_s,
                config.fov, config.max_range, self._ids, ids)
            real = np.zeros(len(ids), dtype=bool) if spurious is None else spurious
            spurious = np.concatenate([real, np.ones(len(false_ids), dtype=bool)])
            truth = np.concatenate([truth, np.full(len(false_ids), UNIDENTIFIED)])
            if self.lidar.config.detector == "scan":  # a false return is named by none
                false_ids = np.full(len(false_ids), UNIDENTIFIED, dtype=np.int64)
            ids = np.concatenate([ids, false_ids])
            ranges = np.concatenate([ranges, false_ranges])
            bearings = np.concatenate([bearings, false_bearings])
        return scan, Observations(ids, ranges, bearings, truth.astype(np.int64)), spurious, kinds


def lidar(setup: SensorSetup) -> LidarSensor:
    """The robot's lidar as the scenario sets it (``[lidar]``), with the R and the bias
    correction the estimators are told (``[estimators]``, a calibration's). Its noise comes
    from the run's sensor stream itself, and its faults' false returns from the faults'
    stream: the streams it drew from before sensors had streams of their own, so that its
    draws, and every shipped result, stay what they were."""
    scenario, config = setup.scenario, setup.scenario.estimators
    ray_caster = Lidar(setup.client, setup.robot, setup.scene, scenario.lidar)
    nominal = setup.robot.nominal
    left, right = config.kinematics.radii(nominal.wheel_radius)
    return LidarSensor(ray_caster, scenario.rates.ticks_per_scan, scenario.world.landmarks,
                       lidar_noise(scenario), stream(setup.seed, "sensors"),
                       (config.range_bias, config.bearing_bias), scenario.faults,
                       stream(setup.seed, "faults"), 1.0 / scenario.rates.lidar_hz,
                       (left, right, config.kinematics.base(nominal.wheel_base)),
                       scenario.robot.encoder_ticks_per_rev)


def lidar_noise(scenario: Scenario) -> NDArray[np.float64]:
    """The per-landmark R (2, 2) the filters are told the lidar has: ``[estimators]
    range_sigma_m`` and ``bearing_sigma_deg``."""
    config = scenario.estimators
    return np.diag([config.range_sigma**2, config.bearing_sigma**2])
