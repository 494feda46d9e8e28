"""The 2-D footprint of a world's obstacles: oriented rectangles and circles.

Pure geometry, no physics: the planner, the start/goal checks and the world validator all
ask it "how far is this point from the nearest obstacle" (a signed distance: negative inside).
:func:`placement_problem` words every check of where a robot may stand.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.config.types import Box, Cylinder, Landmark, Wall, World


@dataclass(frozen=True)
class Rectangle:
    """An oriented rectangle: centre [m], half extents along its own axes [m], yaw [rad]."""

    center: tuple[float, float]
    half_extents: tuple[float, float]
    yaw: float

    def corners(self) -> NDArray[np.float64]:
        """The four corners, counter-clockwise, shape (4, 2) [m]."""
        hx, hy = self.half_extents
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)


@dataclass(frozen=True)
class Circle:
    """A circle: centre [m], radius [m]."""

    center: tuple[float, float]
    radius: float


def rectangle_distance(rect: Rectangle, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance [m] from each of ``points`` (n, 2) to ``rect``: negative inside."""
    c, s = np.cos(rect.yaw), np.sin(rect.yaw)
    d = points - np.asarray(rect.center)
    local = np.abs(np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1))
    q = local - np.asarray(rect.half_extents)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def circle_distance(circle: Circle, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance [m] from each of ``points`` (n, 2) to ``circle``: negative inside."""
    return np.linalg.norm(points - np.asarray(circle.center), axis=1) - circle.radius


@dataclass(frozen=True)
class Footprint:
    """The obstacles of a world seen from above, inside its rectangular bounds."""

    bounds_min: tuple[float, float]
    bounds_max: tuple[float, float]
    rectangles: tuple[Rectangle, ...]
    circles: tuple[Circle, ...]

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Signed distance [m] from each point (n, 2) to the nearest obstacle; +inf if none."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        best = np.full(len(pts), np.inf)
        for rect in self.rectangles:
            best = np.minimum(best, rectangle_distance(rect, pts))
        for circle in self.circles:
            best = np.minimum(best, circle_distance(circle, pts))
        return best

    def clearance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Distance [m] from each point (n, 2) to the nearest obstacle or edge of the bounds
        (negative inside an obstacle or outside the bounds)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        edge = np.minimum(np.min(pts - np.asarray(self.bounds_min), axis=1),
                          np.min(np.asarray(self.bounds_max) - pts, axis=1))
        return np.minimum(self.distance(pts), edge)

    def inside_bounds(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether each point lies inside the bounds shrunk by ``margin`` [m]."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        lo = np.asarray(self.bounds_min) + margin
        hi = np.asarray(self.bounds_max) - margin
        return np.all((pts >= lo) & (pts <= hi), axis=1)

    def is_free(self, points: ArrayLike, clearance: float = 0.0) -> NDArray[np.bool_]:
        """Whether a disc of radius ``clearance`` [m] at each point is inside the bounds and
        touches no obstacle."""
        return self.inside_bounds(points, clearance) & (self.distance(points) > clearance)


def rectangle_of(item: Wall | Box) -> Rectangle:
    """The footprint of a wall or a box."""
    return Rectangle(item.center, item.half_extents, item.yaw)


def obstacle_footprint(bounds_min: tuple[float, float], bounds_max: tuple[float, float],
                       walls: Iterable[Wall], boxes: Iterable[Box],
                       cylinders: Iterable[Cylinder]) -> Footprint:
    """Walls, boxes and cylinders inside the bounds."""
    rectangles = tuple(rectangle_of(w) for w in walls) + tuple(rectangle_of(b) for b in boxes)
    return Footprint(bounds_min, bounds_max, rectangles,
                     tuple(Circle(c.center, c.radius) for c in cylinders))


def world_footprint(world: World, poles: bool = True) -> Footprint:
    """Everything the robot can run into: the obstacles and (unless ``poles`` is False) the
    landmark poles."""
    obstacles = obstacle_footprint(world.bounds_min, world.bounds_max, world.walls, world.boxes,
                                   world.cylinders)
    return with_poles(obstacles, world.landmarks) if poles else obstacles


def with_poles(obstacles: Footprint, landmarks: Iterable[Landmark]) -> Footprint:
    """The ``obstacles`` and the landmark poles together."""
    return Footprint(obstacles.bounds_min, obstacles.bounds_max, obstacles.rectangles,
                     obstacles.circles + tuple(Circle(m.position, m.radius) for m in landmarks))


def placement_problem(footprint: Footprint, xy: ArrayLike, clearance: float, needed: float,
                      reason: str) -> str | None:
    """Why a robot may not stand at ``xy``, or None if it may: outside the bounds, inside an
    obstacle, or ``clearance`` [m] (to the nearest obstacle or edge, as the caller measures it)
    not more than ``needed`` (because of ``reason``). One wording for every such check."""
    point = np.asarray(xy, dtype=float)[:2]
    at = [round(float(v), 4) for v in point]
    if not footprint.inside_bounds([point])[0]:
        return (f"{at} lies outside the bounds {list(footprint.bounds_min)}-"
                f"{list(footprint.bounds_max)}")
    if footprint.distance([point])[0] <= 0:
        return f"{at} lies inside an obstacle"
    if clearance <= needed:
        return (f"{at} is too close to an obstacle or the edge: clearance {clearance:.3f} m, "
                f"needs more than {needed:.3f} m ({reason})")
    return None
