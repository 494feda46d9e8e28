"""The 2-D footprint of a world's obstacles: oriented rectangles and circles.

Pure geometry, no physics: the planner, the start/goal checks and the world validator all
ask it "how far is this point from the nearest obstacle" (a signed distance: negative inside).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
