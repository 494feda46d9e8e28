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
    q = np.asarray(quaternion, dtype=float)
    if q.ndim == 1:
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
    """Distance [m] from ``point`` (2,) to the nearest point of a polyline (k >= 2, 2)."""
    points = np.asarray(polyline, dtype=float)
    position = np.asarray(point, dtype=float)
    a, b = points[:-1], points[1:]
    along = b - a
    lengths = np.maximum(np.sum(along**2, axis=1), 1e-12)
    t = np.clip(np.sum((position - a) * along, axis=1) / lengths, 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * along - position, axis=1)))
