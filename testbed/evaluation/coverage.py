"""Landmark coverage along a route: where, and how often, the lidar would see a pole, and which
poles lie so near the route that the robot may brush them. Pure functions, no physics: what
``testbed worlds check`` reports and ``testbed worlds show --scenario`` draws, before anything
is run.

The prediction, and what it leaves out:

- the robot drives the route's polyline exactly, heading along each segment, posed every
  ``spacing`` [m]; at each corner, and at the start from the start heading to the first
  segment's, it turns on the spot the short way, posed every ``turn_step`` [rad] of the turn.
  The follower cuts the smaller corners and swings a few centimetres wide after them: left out;
- time is distance over the cruise speed, plus, given the robot's largest turn rate, the time
  each turn takes at that rate (spent where the turn is, its heading sweeping); without it
  turns take no time. No speeding up and no braking, for corners or at the goal: a real run
  takes longer (the shipped runs 10-50% longer than predicted), and its stretches without a
  pole last somewhat longer in seconds;
- the lidar casts the same fan of rays as :mod:`testbed.sensors.lidar` (its field of view, ray
  count and range) from where it is mounted, in the plane of its height, against the world's
  2-D footprint (:mod:`testbed.worlds.footprint`: walls, boxes, cylinders and the poles
  themselves); anything no taller than the lidar's height neither hides nor is seen. A pole
  counts as seen by the lidar's own rule: at least ``min_hits`` rays hit it, no ray between
  them stops on anything else, neither ray at the edge of the fan is on it, and neither ray
  beside it stops nearer. No ray noise and no dropouts: a pole on the edge of being seen may
  be lost now and then in a run.

The statistics over the times at which a pole is seen (:func:`window_coverage`) are the ones
the shipped scenarios' test asks of real runs, and it calls the same function: the share of
one-second windows (one starting every 0.2 s) holding a sighting, and the longest stretch
without one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.config.types import Box, Landmark, LidarConfig, Wall, World
from testbed.core.geometry import path_length
from testbed.models import poles_reported
from testbed.worlds.footprint import rectangle_of

Array = NDArray[np.float64]

SPACING_M = 0.02  # [m] between the poses sampled along a route (20 ms at 1 m/s)
TURN_STEP = math.radians(2.0)  # [rad] between the headings sampled through a turn on the spot
WINDOW_S = 1.0  # [s] a window of the share
WINDOW_STEP_S = 0.2  # [s] one window begins this long after the last
BRUSH_TOLERANCE_M = 0.04  # [m] how far wide of the route the robot may run: the follower
# swings up to about 2.8 cm wide after a corner, more than corner_swing_m's 2 cm
MIN_SHARE = 0.6  # the shipped scenarios' test: at least this share of windows see a pole
# (office's seed 0: 67%, slower through its door than the prediction's 89%),
MAX_GAP_S = 4.5  # [s] and no stretch without one lasts longer (the follower brakes for the
# bends ahead: office's seed 0 takes 3.8 s over the 0.85 m past its door that it crossed in 1.8)
_PARALLEL = 1e-12  # a ray's direction closer than this to parallel with a rectangle's side


@dataclass(frozen=True)
class LidarMount:
    """Where the lidar sits on the robot: ``x``, ``y`` [m] in the base frame (the axle centre,
    x forward), and the height [m] of its rays above the floor."""

    x: float
    y: float
    height: float


@dataclass(frozen=True)
class Windows:
    """Statistics of the times a pole was seen, over ``[0, end]``."""

    share: float  # of the windows (WINDOW_S long, one every WINDOW_STEP_S) with a sighting
    windows: int  # how many windows there were
    longest_gap_s: float  # [s] the longest stretch without a sighting, from 0 or to the end
    gap_from_s: float  # [s] where it begins (0 or a sighting)
    gap_to_s: float  # [s] where it ends (a sighting or the end)


@dataclass(frozen=True)
class NearPole:
    """A pole so near the route that the robot may brush it."""

    id: int
    position: tuple[float, float]  # [m]
    distance_m: float  # [m] from the route's line to the pole's surface
    along_m: float  # [m] how far along the route it comes nearest


@dataclass(frozen=True)
class CoverageLimits:
    """What a route must give (``testbed worlds check``): at least ``min_share`` of the windows
    with a pole in view, and no stretch without one longer than ``max_gap_s`` [s]."""

    min_share: float = MIN_SHARE
    max_gap_s: float = MAX_GAP_S


@dataclass(frozen=True)
class Coverage:
    """The landmark coverage along a route (:func:`route_coverage`)."""

    route: Array  # (k, 2) [m] the route's vertices, start first, goal last
    length_m: float  # [m]
    speed_m_s: float  # [m/s] the cruise speed distance is turned into time at
    turn_rate: float | None  # [rad/s] and the turn rate turns are; None: they take no time
    poses: Array  # (n, 3) [m, m, rad] the sampled poses of the robot's base
    along_m: Array  # (n,) [m] how far along the route each pose is
    times_s: Array  # (n,) [s] and when the robot is there (:func:`pose_times`)
    lidar_xy: Array  # (n, 2) [m] where the lidar is at each pose
    landmark_ids: tuple[int, ...]  # the world's poles' ids, in the world's order
    landmark_xy: Array  # (poles, 2) [m] and where they stand
    seen: NDArray[np.bool_]  # (n, poles) which poles are in view from each pose
    windows: Windows  # of the times with a pole in view
    gap_from_m: float  # [m] how far along the route the longest stretch without one begins
    gap_to_m: float  # [m] and ends
    gap_from_xy: tuple[float, float]  # [m] where it begins
    gap_to_xy: tuple[float, float]  # [m] and ends
    near: tuple[NearPole, ...]  # the poles the robot may brush, nearest first
    brush_within_m: float  # [m] a pole's surface nearer the route than this is in ``near``

    @property
    def duration_s(self) -> float:
        """[s] how long the route takes: its length at the cruise speed, and its turns."""
        return float(self.times_s[-1])

    @property
    def share(self) -> float:
        return self.windows.share

    @property
    def longest_gap_s(self) -> float:
        return self.windows.longest_gap_s

    @property
    def longest_gap_m(self) -> float:
        """[m] the distance along the route the longest stretch without a pole covers."""
        return self.gap_to_m - self.gap_from_m

    @property
    def in_view(self) -> NDArray[np.bool_]:
        """(n,) whether any pole is in view from each pose."""
        return np.asarray(self.seen.any(axis=1))

    @property
    def seen_anywhere(self) -> NDArray[np.bool_]:
        """(m,) whether each pole is seen from somewhere along the route, in the world's
        order."""
        return np.asarray(self.seen.any(axis=0), dtype=bool)

    @property
    def poles_seen(self) -> tuple[int, ...]:
        """The ids of the poles seen from somewhere along the route, in the world's order."""
        return tuple(i for i, s in zip(self.landmark_ids, self.seen_anywhere.tolist(),
                                       strict=True) if s)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def route_poses(route: ArrayLike, spacing: float = SPACING_M,
                start_heading: float | None = None,
                turn_step: float = TURN_STEP) -> tuple[Array, Array]:
    """Poses (n, 3) [m, m, rad] along a route's polyline (k, 2) [m] and how far along it
    [m] each is (n,): every ``spacing`` [m] along each segment, heading along it, and at each
    corner the headings of a turn on the spot the short way, every ``turn_step`` [rad]; with
    ``start_heading`` [rad] the turn from it to the first segment's heading first. The goal
    is the last pose. Points repeated one after another count once."""
    points = np.asarray(route, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("a route needs at least one point")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
    points = points[keep]
    if len(points) == 1:
        heading = 0.0 if start_heading is None else start_heading
        return np.array([[points[0, 0], points[0, 1], heading]]), np.zeros(1)
    poses: list[Array] = []
    along: list[Array] = []
    done = 0.0  # [m] along the route to the segment's start
    before = start_heading
    for a, b in pairwise(points):
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        if before is not None:
            turn = _wrap(heading - before)
            steps = math.ceil(abs(turn) / turn_step - 1e-9)
            if steps > 0:
                share = np.arange(steps) / steps
                sweep = (before + turn * share + math.pi) % (2.0 * math.pi) - math.pi
                poses.append(np.column_stack([np.full(steps, a[0]), np.full(steps, a[1]),
                                              sweep]))
                along.append(np.full(steps, done))
        length = float(np.hypot(*(b - a)))
        count = max(math.ceil(length / spacing - 1e-9), 1)
        share = np.arange(count) / count
        poses.append(np.column_stack([a[0] + share * (b[0] - a[0]), a[1] + share * (b[1] - a[1]),
                                      np.full(count, heading)]))
        along.append(done + share * length)
        done += length
        before = heading
    assert before is not None
    poses.append(np.array([[points[-1, 0], points[-1, 1], before]]))
    along.append(np.array([done]))
    return np.concatenate(poses), np.concatenate(along)


def pose_times(poses: ArrayLike, along: ArrayLike, speed_m_s: float,
               turn_rate: float | None = None) -> Array:
    """When [s] the robot is at each of the poses (n, 3) [m, m, rad] along a route, ``along``
    (n,) [m] from its start: the distance at the cruise speed ``speed_m_s`` [m/s], plus each
    change of heading at ``turn_rate`` [rad/s] (None: turning takes no time)."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    times = np.asarray(along, dtype=float) / speed_m_s
    if turn_rate is not None and len(p) > 1:
        turning = np.abs(np.diff(p[:, 2]))
        turning = np.minimum(turning, 2.0 * math.pi - turning)  # the short way round
        times = times + np.concatenate([[0.0], np.cumsum(turning)]) / turn_rate
    return times


def lidar_positions(poses: ArrayLike, mount: LidarMount) -> Array:
    """Where the lidar is (n, 2) [m] at base poses (n, 3) [m, m, rad]."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    return np.column_stack([p[:, 0] + c * mount.x - s * mount.y,
                            p[:, 1] + s * mount.x + c * mount.y])


@dataclass(frozen=True)
class _Shapes:
    """What the rays can hit, in the plane of the lidar's height."""

    centres: Array  # (c, 2) [m] circles: cylinders and poles
    radii: Array  # (c,) [m]
    pole: NDArray[np.int64]  # (c,) the index of each circle's pole in the world, -1: a cylinder
    rect_centres: Array  # (r, 2) [m] rectangles: walls and boxes
    rect_half: Array  # (r, 2) [m]
    rect_yaw: Array  # (r,) [rad]


def _shapes(world: World, height: float) -> _Shapes:
    """The world's footprint as the rays at ``height`` [m] see it: what is taller than that."""
    circles = [(c.center, c.radius, -1) for c in world.cylinders if c.height > height]
    circles += [(m.position, m.radius, i) for i, m in enumerate(world.landmarks)
                if m.height > height]
    solids: tuple[Wall | Box, ...] = (*world.walls, *world.boxes)
    rects = [rectangle_of(item) for item in solids if item.height > height]
    return _Shapes(np.array([c[0] for c in circles], dtype=float).reshape(-1, 2),
                   np.array([c[1] for c in circles], dtype=float),
                   np.array([c[2] for c in circles], dtype=np.int64),
                   np.array([r.center for r in rects], dtype=float).reshape(-1, 2),
                   np.array([r.half_extents for r in rects], dtype=float).reshape(-1, 2),
                   np.array([r.yaw for r in rects], dtype=float))


def _circle_hits(origin: Array, directions: Array, centres: Array, radii: Array) -> Array:
    """Distance [m] along each ray (m,) from ``origin`` to each circle (m, c); inf: a miss."""
    f = origin - centres  # (c, 2)
    b = directions @ f.T  # (m, c)
    c = np.sum(f * f, axis=1) - radii**2  # (c,)
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    far = -b + root
    near = np.maximum(-b - root, 0.0)
    return np.where((disc >= 0.0) & (far >= 0.0), near, np.inf)


def _rectangle_hits(origin: Array, directions: Array, centres: Array, half: Array,
                    yaw: Array) -> Array:
    """Distance [m] along each ray (m,) from ``origin`` to each rectangle (m, r); inf: a
    miss (the slab test in each rectangle's own frame)."""
    c, s = np.cos(yaw), np.sin(yaw)  # (r,)
    d = origin - centres  # (r, 2)
    local = np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)  # (r, 2)
    dx = directions[:, :1] * c + directions[:, 1:] * s  # (m, r)
    dy = -directions[:, :1] * s + directions[:, 1:] * c
    enter = np.full(dx.shape, -np.inf)
    leave = np.full(dx.shape, np.inf)
    for k, along in enumerate((dx, dy)):
        safe = np.where(np.abs(along) < _PARALLEL, _PARALLEL, along)
        t1 = (-half[:, k] - local[:, k]) / safe
        t2 = (half[:, k] - local[:, k]) / safe
        enter = np.maximum(enter, np.minimum(t1, t2))
        leave = np.minimum(leave, np.maximum(t1, t2))
    return np.where(leave >= np.maximum(enter, 0.0), np.maximum(enter, 0.0), np.inf)


def poles_in_view(world: World, lidar: LidarConfig, origins: ArrayLike, headings: ArrayLike,
                  height: float = 0.0) -> NDArray[np.bool_]:
    """Which of the world's poles (in its order) the lidar would observe (n, poles) from each
    of ``origins`` (n, 2) [m], facing ``headings`` (n,) [rad], its rays ``height`` [m] above
    the floor: the lidar's fan cast in 2-D against the world's footprint (module
    docstring)."""
    xy = np.asarray(origins, dtype=float).reshape(-1, 2)
    yaw = np.asarray(headings, dtype=float).reshape(-1)
    shapes = _shapes(world, height)
    seen = np.zeros((len(xy), len(world.landmarks)), dtype=bool)
    if len(shapes.pole) == 0 or not (shapes.pole >= 0).any():
        return seen
    reach = lidar.max_range
    angles = np.linspace(-lidar.fov / 2, lidar.fov / 2, lidar.rays)
    for i in range(len(xy)):
        origin = xy[i]
        circles = np.flatnonzero(np.linalg.norm(shapes.centres - origin, axis=1)
                                 - shapes.radii <= reach)
        if not (shapes.pole[circles] >= 0).any():
            continue
        a = yaw[i] + angles
        directions = np.column_stack([np.cos(a), np.sin(a)])
        ranges = np.full(len(a), np.inf)
        pole = np.full(len(a), -1, dtype=np.int64)
        if len(circles):
            t = _circle_hits(origin, directions, shapes.centres[circles], shapes.radii[circles])
            nearest = np.argmin(t, axis=1)
            ranges = t[np.arange(len(a)), nearest]
            pole = np.where(np.isfinite(ranges), shapes.pole[circles][nearest], -1)
        rects = _near_rectangles(shapes, origin, reach)
        if len(rects):
            t = _rectangle_hits(origin, directions, shapes.rect_centres[rects],
                                shapes.rect_half[rects], shapes.rect_yaw[rects]).min(axis=1)
            pole = np.where(t < ranges, -1, pole)
            ranges = np.minimum(ranges, t)
        hit = ranges <= reach
        pole = np.where(hit, pole, -1)
        seen[i, poles_reported(pole, hit, np.where(hit, ranges, reach), lidar.min_hits)] = True
    return seen


def _near_rectangles(shapes: _Shapes, origin: Array, reach: float) -> NDArray[np.int64]:
    """The rectangles within ``reach`` [m] of ``origin``."""
    if len(shapes.rect_yaw) == 0:
        return np.zeros(0, dtype=np.int64)
    c, s = np.cos(shapes.rect_yaw), np.sin(shapes.rect_yaw)
    d = origin - shapes.rect_centres
    local = np.abs(np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1))
    outside = np.linalg.norm(np.maximum(local - shapes.rect_half, 0.0), axis=1)
    return np.flatnonzero(outside <= reach)


def window_coverage(times: ArrayLike, end_s: float, window_s: float = WINDOW_S,
                    step_s: float = WINDOW_STEP_S) -> Windows:
    """The statistics of the times [s] at which a pole was seen, over ``[0, end_s]``: the share
    of windows ``window_s`` long, one beginning every ``step_s`` from 0 (those beginning before
    ``end_s - window_s``; one window, the whole span, if it is shorter than that), that hold a
    sighting; and the longest stretch without one, counting from 0 to the first sighting and
    from the last to ``end_s``. The shipped scenarios' test reads real runs' scans with it."""
    seen = np.sort(np.asarray(times, dtype=float).reshape(-1))
    seen = seen[(seen >= 0.0) & (seen <= end_s)]
    starts = np.arange(0.0, end_s - window_s, step_s)
    if len(starts) == 0:
        starts = np.zeros(1)
    covered = np.zeros(len(starts), dtype=bool)
    if len(seen):
        first = np.searchsorted(seen, starts, side="left")  # the first sighting from a start on
        covered = (first < len(seen)) & (seen[np.minimum(first, len(seen) - 1)]
                                         < starts + window_s)
    bounds = np.concatenate([[0.0], seen, [end_s]])
    gaps = np.diff(bounds)
    at = int(np.argmax(gaps))
    return Windows(float(np.mean(covered)), len(starts), float(gaps[at]), float(bounds[at]),
                   float(bounds[at + 1]))


def point_along(route: ArrayLike, along: float) -> tuple[float, float]:
    """The point [m] ``along`` [m] from the start of a polyline (k, 2), clamped to its ends."""
    points = np.asarray(route, dtype=float).reshape(-1, 2)
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    done = 0.0
    for (a, b), length in zip(pairwise(points), lengths.tolist(), strict=True):
        if along <= done + length and length > 0:
            share = min(max((along - done) / length, 0.0), 1.0)
            return float(a[0] + share * (b[0] - a[0])), float(a[1] + share * (b[1] - a[1]))
        done += length
    return float(points[-1, 0]), float(points[-1, 1])


def near_poles(route: ArrayLike, landmarks: Sequence[Landmark], within: float) -> tuple[NearPole,
                                                                                       ...]:
    """The poles whose surface lies nearer than ``within`` [m] to a route's polyline (k, 2)
    [m], nearest first, each with where along the route it comes nearest."""
    points = np.asarray(route, dtype=float).reshape(-1, 2)
    if not landmarks:
        return ()
    centres = np.array([m.position for m in landmarks], dtype=float)
    if len(points) == 1:
        points = np.vstack([points, points])
    a, b = points[:-1], points[1:]  # (s, 2)
    along_x, along_y = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    length = np.hypot(along_x, along_y)
    rx = centres[:, None, 0] - a[None, :, 0]  # (poles, s)
    ry = centres[:, None, 1] - a[None, :, 1]
    share = np.clip((rx * along_x + ry * along_y) / np.maximum(length**2, 1e-12), 0.0, 1.0)
    distance = np.hypot(rx - share * along_x, ry - share * along_y)
    nearest = np.argmin(distance, axis=1)
    rows = np.arange(len(centres))
    surface = distance[rows, nearest] - np.array([m.radius for m in landmarks])
    start_of = np.concatenate([[0.0], np.cumsum(length)])[:-1]
    where = start_of[nearest] + share[rows, nearest] * length[nearest]
    found = [NearPole(m.id, (float(m.position[0]), float(m.position[1])), float(surface[i]),
                      float(where[i]))
             for i, m in enumerate(landmarks) if surface[i] < within]
    return tuple(sorted(found, key=lambda p: (p.distance_m, p.id)))


def route_coverage(route: ArrayLike, world: World, lidar: LidarConfig, mount: LidarMount,
                   robot_radius: float, speed_m_s: float, start_heading: float | None = None,
                   turn_rate: float | None = None, spacing: float = SPACING_M,
                   brush_tolerance: float = BRUSH_TOLERANCE_M) -> Coverage:
    """The landmark coverage of a route (k, 2) [m] through ``world``, driven at ``speed_m_s``
    [m/s] and turning at ``turn_rate`` [rad/s] (None: turns take no time) by a robot of
    ``robot_radius`` [m] whose lidar is ``lidar`` on ``mount``, from the heading
    ``start_heading`` [rad] (None: already along the first segment), posed every ``spacing``
    [m] (module docstring); the poles whose surface comes nearer the route than
    ``robot_radius + brush_tolerance`` [m] are the ones it may brush."""
    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise ValueError(f"the cruise speed must be positive, not {speed_m_s}")
    if turn_rate is not None and not (math.isfinite(turn_rate) and turn_rate > 0):
        raise ValueError(f"the turn rate must be positive, not {turn_rate}")
    points = np.asarray(route, dtype=float).reshape(-1, 2)
    poses, along = route_poses(points, spacing, start_heading)
    times = pose_times(poses, along, speed_m_s, turn_rate)
    lidar_xy = lidar_positions(poses, mount)
    seen = poles_in_view(world, lidar, lidar_xy, poses[:, 2], mount.height)
    windows = window_coverage(times[seen.any(axis=1)], float(times[-1]))
    gap_from, gap_to = (float(np.interp(t, times, along))
                        for t in (windows.gap_from_s, windows.gap_to_s))
    within = robot_radius + brush_tolerance
    return Coverage(points, path_length(points), speed_m_s, turn_rate, poses, along, times,
                    lidar_xy, tuple(m.id for m in world.landmarks),
                    np.array([m.position for m in world.landmarks], dtype=float).reshape(-1, 2),
                    seen, windows, gap_from, gap_to, point_along(points, gap_from),
                    point_along(points, gap_to), near_poles(points, world.landmarks, within),
                    within)


def coverage_problems(coverage: Coverage, limits: CoverageLimits = CoverageLimits()) -> list[str]:
    """What is wrong with a route's coverage, a line each: too few windows with a pole in view,
    too long a stretch without one, a pole the robot may brush; empty if nothing is, and in a
    world without poles (localised on its map, not on landmarks: AMCL)."""
    problems: list[str] = []
    if not len(coverage.landmark_ids):
        return problems
    if coverage.share < limits.min_share:
        problems.append(f"a pole is in view in {coverage.share:.0%} of the "
                        f"{WINDOW_S:g} s windows, fewer than {limits.min_share:.0%}")
    if coverage.longest_gap_s > limits.max_gap_s:
        problems.append(f"no pole is in view for {coverage.longest_gap_s:.2f} s, "
                        f"{_stretch(coverage)}, longer than {limits.max_gap_s:g} s")
    for pole in coverage.near:
        problems.append(f"the robot may brush pole {pole.id} at {_xy(pole.position)}, "
                        f"{pole.along_m:.2f} m along the route: "
                        + ("the route runs through it" if pole.distance_m < 0 else
                           f"its surface is {pole.distance_m:.3f} m from the route, less than "
                           f"{coverage.brush_within_m:.3f} m"))
    return problems


def _xy(point: Sequence[float]) -> str:
    return f"({point[0]:.2f}, {point[1]:.2f})"


def _stretch(coverage: Coverage) -> str:
    """Where the longest stretch without a pole in view lies, in words."""
    if coverage.longest_gap_m < 0.005:
        return f"turning on the spot at {_xy(coverage.gap_from_xy)}"
    return (f"{coverage.longest_gap_m:.2f} m from {_xy(coverage.gap_from_xy)} to "
            f"{_xy(coverage.gap_to_xy)}")


def coverage_lines(coverage: Coverage, limits: CoverageLimits = CoverageLimits()) -> list[str]:
    """The coverage of a route as a few lines of text (``testbed worlds check``), the verdict
    last: ``ok: ...`` or ``poor: ...``."""
    w = coverage.windows
    near = ", ".join(f"{p.id} at {_xy(p.position)} "
                     f"({'on the route' if p.distance_m < 0 else f'{p.distance_m:.3f} m'})"
                     for p in coverage.near) or "none"
    lines = [
        f"route: {coverage.length_m:.2f} m, {coverage.duration_s:.1f} s at "
        f"{coverage.speed_m_s:g} m/s" + ("" if coverage.turn_rate is None else
                                         f", turning at {math.degrees(coverage.turn_rate):g} "
                                         "deg/s"),
        f"a pole in view: in {w.share:.0%} of {w.windows} windows of {WINDOW_S:g} s "
        f"(needs >= {limits.min_share:.0%})",
        f"longest stretch without a pole: {w.longest_gap_s:.2f} s, {_stretch(coverage)} "
        f"(needs <= {limits.max_gap_s:g} s)",
        f"poles seen: {len(coverage.poles_seen)} of {len(coverage.landmark_ids)}",
        f"poles the robot may brush (surface within {coverage.brush_within_m:.3f} m of the "
        f"route): {near}",
    ]
    if not len(coverage.landmark_ids):
        lines.append("no poles: the world has none, so the filters on landmarks are dead "
                     "reckoning here; AMCL localises on its map")
        return lines
    faults = []
    if w.share < limits.min_share:
        faults.append("a pole is in view too seldom")
    if w.longest_gap_s > limits.max_gap_s:
        faults.append("too long a stretch without one")
    if coverage.near:
        faults.append(f"the robot may brush {len(coverage.near)} "
                      f"pole{'s' if len(coverage.near) > 1 else ''}")
    lines.append(f"poor: {'; '.join(faults)}" if faults else
                 "ok: a pole is in view often enough, and the route passes clear of every pole")
    return lines
