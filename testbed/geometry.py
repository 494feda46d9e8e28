"""Small pieces of planar geometry that several parts of the testbed share: headings and
quaternions, polyline lengths, the distance from a point to a polyline. Pure functions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def yaw_from_quaternion(quaternion: ArrayLike) -> Any:
    """Heading [rad] about the world's z axis of orientation quaternions (x, y, z, w).

    One quaternion (4,) gives a float, computed in plain Python (the truth pose and the lidar
    heading of every tick come through here); a stack (k, 4) gives an array (k,).
    """
    # PyBullet's tuples (every tick) skip the array conversion
    q = quaternion if isinstance(quaternion, tuple) else np.asarray(quaternion, dtype=float)
    if isinstance(q, tuple) or q.ndim == 1:
        x, y, z, w = (float(v) for v in q)
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaws: ArrayLike) -> Array:
    """Quaternions (x, y, z, w), shape (k, 4), of rotations by ``yaws`` (k,) [rad] about z."""
    half = 0.5 * np.asarray(yaws, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


def path_length(points: ArrayLike) -> float:
    """Length [m] of a polyline (k, 2) or (k, 3+) through its first two coordinates."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))


def distance_to_polyline(point: ArrayLike, polyline: ArrayLike) -> float:
    """Distance [m] from ``point`` (2,) to the nearest point of a polyline (k >= 2, 2).

    Plain floats, segment by segment: the replanning policy asks this every control tick of a
    route of a few waypoints, where numpy's calls cost more than the arithmetic."""
    x, y = float(point[0]), float(point[1])  # type: ignore[index]
    vertices = np.asarray(polyline, dtype=float).tolist()
    nearest = math.inf
    (ax, ay) = vertices[0]
    for bx, by in vertices[1:]:
        along_x, along_y = bx - ax, by - ay
        length2 = max(along_x * along_x + along_y * along_y, 1e-12)
        t = min(max(((x - ax) * along_x + (y - ay) * along_y) / length2, 0.0), 1.0)
        nearest = min(nearest, math.hypot(ax + t * along_x - x, ay + t * along_y - y))
        ax, ay = bx, by
    return nearest
