"""The ray-cast lidar: a fan of ``rayTestBatch`` rays from the lidar link, and the landmark
observations derived from the rays that hit each pole.

How an observation is made from the rays (all in the lidar's own frame first):
- the bearing of a pole is the mean angle of the rays that hit it (the rays that see a pole
  are a contiguous fan around its centre unless something hides part of it);
- the range to its centre is the shortest hit range plus the pole's radius (the shortest ray
  is the one closest to the centre line; the bias is below ``radius * (1 - cos(spacing))``);
- the centre so found is moved into the robot's base frame (the axle centre) with the lidar's
  mount offset, and the range and bearing reported are from the base origin, the point whose
  pose the filters estimate.
A pole is reported only when its whole outline is in view: hit by at least ``min_hits``
(``[lidar] min_hits``, 2) contiguous rays, not touching the edge of the field of view, and
with neither neighbouring ray stopped by something nearer. A pole cut short by the edge or
by an occluder would have its bearing pulled off its centre (by up to half its angular width:
4 degrees for a 2 cm pole at 0.3 m). Occlusion and the field of view are physical: a pole
behind a wall is never hit.

:class:`LidarSensor` is what the sensing stage reads: a scan, the scenario's noise added from
the run's sensor stream, and the observations as a range-bearing
:class:`~testbed.models.Measurement` of the known landmarks they came from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.config import Landmark, LidarConfig
from testbed.geometry import yaw_from_quaternion
from testbed.models import RANGE_BEARING, Measurement, wrap_angle
from testbed.physics import pybullet
from testbed.robot import Robot
from testbed.scene import SceneBodies
from testbed.sensors import Reading


@dataclass(frozen=True)
class Scan:
    """One sweep of the lidar. Angles are relative to the lidar's heading."""

    origin: NDArray[np.float64]  # (3,) lidar position in the world [m]
    heading: float  # lidar yaw in the world [rad]
    angles: NDArray[np.float64]  # (n,) [rad]
    ranges: NDArray[np.float64]  # (n,) [m]; max_range where nothing was hit
    hit: NDArray[np.bool_]  # (n,)
    landmark: NDArray[np.int64]  # (n,) index into the world's landmarks, -1 if none

    def endpoints(self) -> NDArray[np.float64]:
        """Where each ray ended, (n, 3) world [m]."""
        a = self.heading + self.angles
        return np.stack([self.origin[0] + self.ranges * np.cos(a),
                         self.origin[1] + self.ranges * np.sin(a),
                         np.full_like(a, self.origin[2])], axis=1)


@dataclass(frozen=True)
class Observations:
    """Landmarks seen in one scan: ids, and range [m] and bearing [rad] from the base frame."""

    ids: NDArray[np.int64]  # (m,) landmark ids as the world names them
    ranges: NDArray[np.float64]  # (m,)
    bearings: NDArray[np.float64]  # (m,)

    def __len__(self) -> int:
        return len(self.ids)

    def with_noise(self, range_sigma: float, bearing_sigma: float,
                   rng: np.random.Generator) -> Observations:
        """The same observations with additive zero-mean Gaussian noise drawn from ``rng``."""
        if len(self) == 0 or (range_sigma == 0.0 and bearing_sigma == 0.0):
            return self
        noise = rng.standard_normal((2, len(self)))
        return Observations(self.ids, self.ranges + range_sigma * noise[0],
                            wrap_angle(self.bearings + bearing_sigma * noise[1]))


class Lidar:
    """A planar lidar mounted on the robot's lidar link."""

    def __init__(self, client: int, robot: Robot, scene: SceneBodies,
                 config: LidarConfig) -> None:
        self.client = client
        self.robot = robot
        self.scene = scene
        self.config = config
        self.min_hits = config.min_hits
        self.angles = np.linspace(-config.fov / 2, config.fov / 2, config.rays)
        self._landmark_bodies = np.array(scene.landmarks, dtype=int)

    def scan(self) -> tuple[Scan, Observations]:
        """Cast the rays now; returns the scan and the noise-free landmark observations."""
        p = pybullet()
        state = p.getLinkState(self.robot.body, self.robot.lidar_link,
                               computeForwardKinematics=True, physicsClientId=self.client)
        origin = np.array(state[4])
        heading = yaw_from_quaternion(state[5])
        world_angles = heading + self.angles
        r = self.config.max_range
        ends = np.stack([origin[0] + r * np.cos(world_angles), origin[1] + r * np.sin(world_angles),
                         np.full_like(world_angles, origin[2])], axis=1)
        starts = np.broadcast_to(origin, ends.shape)
        results = p.rayTestBatch(starts.tolist(), ends.tolist(), numThreads=1,
                                 physicsClientId=self.client)
        body = np.array([res[0] for res in results], dtype=int)
        fraction = np.array([res[2] for res in results])
        hit = (body >= 0) & (body != self.robot.body)
        ranges = np.where(hit, fraction * r, r)
        landmark = np.full(len(results), -1, dtype=np.int64)
        on_pole = hit & np.isin(body, self._landmark_bodies)
        if on_pole.any():
            points = np.array([results[i][3][:2] for i in np.flatnonzero(on_pole)])
            landmark[on_pole] = self.scene.landmark_at(points)
        scan = Scan(origin, heading, self.angles, ranges, hit, landmark)
        return scan, self._observe(scan)

    def _observe(self, scan: Scan) -> Observations:
        seen = np.unique(scan.landmark[scan.landmark >= 0])
        ids, ranges, bearings = [], [], []
        ox, oy, _ = self.robot.geometry.lidar_offset
        last = len(scan.angles) - 1
        for index in seen:
            rays = scan.landmark == index
            hits = np.flatnonzero(rays)
            first, end = int(hits[0]), int(hits[-1])
            if len(hits) < self.min_hits or end - first + 1 != len(hits):
                continue  # too few rays, or split by something in front of it
            if first == 0 or end == last:
                continue  # cut by the edge of the field of view
            near = float(np.min(scan.ranges[rays]))
            if any(scan.hit[i] and scan.ranges[i] < near for i in (first - 1, end + 1)):
                continue  # partly hidden behind something nearer
            bearing = float(np.mean(scan.angles[rays]))
            distance = float(np.min(scan.ranges[rays])) + float(self.scene.landmark_radius[index])
            cx, cy = ox + distance * np.cos(bearing), oy + distance * np.sin(bearing)
            ids.append(int(self.scene.landmark_ids[index]))
            ranges.append(float(np.hypot(cx, cy)))
            bearings.append(float(np.arctan2(cy, cx)))
        return Observations(np.array(ids, dtype=np.int64), np.array(ranges), np.array(bearings))


@dataclass(frozen=True)
class ScanRecord:
    """One scan as the run saw it: the rays, and the observations as the estimators received
    them (noise added)."""

    t: float  # [s]
    scan: Scan
    observations: Observations


class LidarSensor:
    """The lidar as a sensor of the loop: scans every ``period`` control ticks, adds the
    scenario's noise (``config.noise_at(t)``) from ``rng``, and reports the observations as a
    range-bearing measurement of the landmarks they name, with the filters' ``R``."""

    name = "lidar"

    def __init__(self, lidar: Lidar, period: int, landmarks: tuple[Landmark, ...],
                 R: NDArray[np.float64], rng: np.random.Generator) -> None:
        self.lidar = lidar
        self.period = period
        self.R = R
        self.rng = rng
        self._positions = {m.id: m.position for m in landmarks}

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        return {RANGE_BEARING.name: self.R}

    def read(self, t: float) -> Reading:
        scan, seen = self.lidar.scan()
        noise = self.lidar.config.noise_at(t)
        observed = seen.with_noise(noise.range_sigma, noise.bearing_sigma, self.rng)
        z = np.column_stack([observed.ranges, observed.bearings])
        at = np.array([self._positions[int(i)] for i in observed.ids]).reshape(-1, 2)
        measurement = Measurement(RANGE_BEARING, z, at, self.R, observed.ids, t)
        return Reading(self.name, t, measurement=measurement,
                       raw=ScanRecord(t, scan, observed))
