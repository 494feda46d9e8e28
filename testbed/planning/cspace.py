"""The configuration space of a disc-shaped robot: the world's footprint inflated by a radius.

A :class:`ConfigurationSpace` holds the exact signed clearance (distance to the nearest
obstacle or to the edge of the bounds) sampled on a grid, and answers "is this point free" and
"how far is the nearest obstacle" by bilinear interpolation, with a margin for the
interpolation's error: clearance is 1-Lipschitz, so on a grid of spacing h the interpolated
value is within ``h / sqrt(2)`` of the true one, and a point counts as free only when the
interpolated clearance exceeds the inflation by that much. Segments are checked by stepping
along them by the clearance to spare (sphere tracing: nothing lies closer than that), never by
less than MIN_STEP, so a segment that grazes an obstacle is sampled every millimetre, far finer
than the thinnest wall, and one in open space in a few steps.
Validity is never checked by stepping the physics.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from testbed.worlds.footprint import (
    Circle,
    Footprint,
    Rectangle,
    circle_distance,
    rectangle_distance,
)

Array = NDArray[np.float64]
REACH = 0.5  # [m] clearances are exact up to this distance from the obstacles, capped beyond
MIN_STEP = 0.001  # [m] the finest step along a segment


class ConfigurationSpace:
    """Free space for a disc of radius ``inflation`` [m] (the robot's radius plus a margin)."""

    def __init__(self, footprint: Footprint, inflation: float,
                 resolution: float = 0.01) -> None:
        self.footprint = footprint
        self.inflation = inflation
        self.resolution = resolution
        self.margin = resolution / math.sqrt(2.0)
        (x0, y0), (x1, y1) = footprint.bounds_min, footprint.bounds_max
        self.origin = np.array([x0, y0])
        nx = math.ceil((x1 - x0) / resolution) + 1
        ny = math.ceil((y1 - y0) / resolution) + 1
        xs = x0 + resolution * np.arange(nx)
        ys = y0 + resolution * np.arange(ny)
        edge = np.minimum.outer(np.minimum(xs - x0, x1 - xs), np.minimum(ys - y0, y1 - ys))
        self.grid = np.minimum(edge, REACH)
        shapes: tuple[Rectangle | Circle, ...] = (*footprint.rectangles, *footprint.circles)
        for shape in shapes:
            self._carve(shape, xs, ys)
        self.grid.flags.writeable = False
        # the same values as plain floats, row after row, for the point queries below: a
        # planner makes about a million of them a plan, and a list's items are read about ten
        # times faster than an array's
        self._values: list[float] = self.grid.ravel().tolist()
        self._x0, self._y0 = float(x0), float(y0)

    def _carve(self, shape: Rectangle | Circle, xs: Array, ys: Array) -> None:
        """Lower the grid to the shape's signed distance within REACH of it."""
        if isinstance(shape, Rectangle):
            corners = shape.corners()
            lo, hi = corners.min(axis=0) - REACH, corners.max(axis=0) + REACH
        else:
            c, r = np.asarray(shape.center), shape.radius
            lo, hi = c - r - REACH, c + r + REACH
        i0, i1 = np.searchsorted(xs, [lo[0], hi[0]])
        j0, j1 = np.searchsorted(ys, [lo[1], hi[1]])
        if i0 >= i1 or j0 >= j1:
            return
        gx, gy = np.meshgrid(xs[i0:i1], ys[j0:j1], indexing="ij")
        points = np.column_stack([gx.ravel(), gy.ravel()])
        d = (rectangle_distance(shape, points) if isinstance(shape, Rectangle)
             else circle_distance(shape, points))
        block = self.grid[i0:i1, j0:j1]
        np.minimum(block, d.reshape(block.shape), out=block)

    def clearance(self, points: ArrayLike) -> Array:
        """Interpolated distance [m] from each point (n, 2) to the nearest obstacle or edge of
        the bounds (negative inside; capped at REACH)."""
        p = (np.atleast_2d(np.asarray(points, dtype=float)) - self.origin) / self.resolution
        return ndimage.map_coordinates(self.grid, p.T, order=1, mode="nearest")

    def clearance_at(self, x: float, y: float) -> float:
        """:meth:`clearance` of one point, in plain Python (a planner calls it very often)."""
        nx, ny = self.grid.shape
        gx = (x - self._x0) / self.resolution
        gy = (y - self._y0) / self.resolution
        if not (0.0 <= gx <= nx - 1 and 0.0 <= gy <= ny - 1):
            return -1.0
        i, j = min(int(gx), nx - 2), min(int(gy), ny - 2)
        fx, fy = gx - i, gy - j
        v = self._values
        k = i * ny + j
        return ((1 - fx) * ((1 - fy) * v[k] + fy * v[k + 1])
                + fx * ((1 - fy) * v[k + ny] + fy * v[k + ny + 1]))

    def is_free(self, x: float, y: float) -> bool:
        return self.clearance_at(x, y) > self.inflation + self.margin

    def segment_free(self, a: tuple[float, float], b: tuple[float, float],
                     slack: float = 0.0) -> bool:
        """Whether the whole segment from ``a`` to ``b`` is free, with ``slack`` [m] to spare
        besides. (:meth:`clearance_at` written out in the loop: a planner checks about a
        hundred thousand motions a plan.)"""
        ax, ay = a
        dx, dy = b[0] - ax, b[1] - ay
        length = math.hypot(dx, dy)
        need = self.inflation + self.margin + slack
        nx, ny = self.grid.shape
        x0, y0, h, v = self._x0, self._y0, self.resolution, self._values
        last_i, last_j = nx - 2, ny - 2
        s = 0.0
        while True:  # min() and max() written as conditions: a third of the time otherwise
            t = s / length if length > 0 else 1.0
            if t > 1.0:
                t = 1.0
            gx = (ax + t * dx - x0) / h
            gy = (ay + t * dy - y0) / h
            if not (0.0 <= gx <= nx - 1 and 0.0 <= gy <= ny - 1):
                return False  # outside the bounds: clearance -1
            i, j = int(gx), int(gy)
            if i > last_i:
                i = last_i
            if j > last_j:
                j = last_j
            fx, fy = gx - i, gy - j
            k = i * ny + j
            spare = ((1 - fx) * ((1 - fy) * v[k] + fy * v[k + 1])
                     + fx * ((1 - fy) * v[k + ny] + fy * v[k + ny + 1])) - need
            if spare <= 0.0:
                return False
            if t >= 1.0:
                return True
            s += spare if spare > MIN_STEP else MIN_STEP

    def free_mask(self) -> NDArray[np.bool_]:
        """Grid cells whose centre is free."""
        return self.grid > self.inflation + self.margin

    def connected(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether two free points lie in the same connected region of free space."""
        labels, _ = ndimage.label(self.free_mask())
        la, lb = self._region(labels, a), self._region(labels, b)
        return bool(la != 0 and la == lb)

    def _region(self, labels: NDArray[np.int32], xy: tuple[float, float]) -> int:
        """The free region a point belongs to (0: none): that of the clearest free node of
        the grid cell it lies in. A free point's interpolated clearance is a mean of its
        cell's four nodes, so one of them is free, though the nearest may not be."""
        g = (np.asarray(xy, dtype=float) - self.origin) / self.resolution
        nx, ny = self.grid.shape
        i0 = min(max(int(np.floor(g[0])), 0), nx - 1)
        j0 = min(max(int(np.floor(g[1])), 0), ny - 1)
        corners = {(min(i0 + di, nx - 1), min(j0 + dj, ny - 1)) for di in (0, 1) for dj in (0, 1)}
        free = [c for c in corners if labels[c] != 0]
        if not free:
            return 0
        return int(labels[max(free, key=lambda c: (self.grid[c], c))])


def inflated_outlines(cspace: ConfigurationSpace, points_per_arc: int = 8) -> list[Array]:
    """Outlines (closed polylines) of the obstacles grown by the inflation: rounded rectangles
    and larger circles, for drawing the configuration space."""
    r = cspace.inflation
    outlines = []
    for rect in cspace.footprint.rectangles:
        hx, hy = rect.half_extents
        pts = []
        for cx, cy, start_angle in ((hx, hy, 0.0), (-hx, hy, 0.5 * math.pi),
                                    (-hx, -hy, math.pi), (hx, -hy, 1.5 * math.pi)):
            for a in np.linspace(start_angle, start_angle + 0.5 * math.pi, points_per_arc):
                pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
        local = np.array(pts + pts[:1])
        c, s = math.cos(rect.yaw), math.sin(rect.yaw)
        outlines.append(local @ np.array([[c, s], [-s, c]]) + np.asarray(rect.center))
    for circle in cspace.footprint.circles:
        a = np.linspace(0, 2 * math.pi, 4 * points_per_arc + 1)
        radius = circle.radius + r
        outlines.append(np.column_stack([circle.center[0] + radius * np.cos(a),
                                         circle.center[1] + radius * np.sin(a)]))
    return outlines
