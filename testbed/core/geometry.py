"""Small pieces of planar geometry that several parts of the testbed share: headings and
quaternions, polyline lengths, the distance from a point to a polyline. Pure functions."""

from __future__ import annotations

import math
from collections.abc import Sequence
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
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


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


POLYLINE_PLAIN_MAX = 20  # segments: up to about this many, plain floats beat numpy's calls


def distance_to_polyline(point: Sequence[float] | Array, polyline: ArrayLike) -> float:
    """Distance [m] from ``point`` (2,) to the nearest point of a polyline (k >= 2, 2).

    The replanning policy asks this every control tick. A route of a few waypoints is measured
    in plain floats, segment by segment, where numpy's calls would cost more than the
    arithmetic; a longer one (a path pulled taut has dozens of vertices) in one numpy pass,
    with the same arithmetic."""
    x, y = float(point[0]), float(point[1])
    vertices = np.asarray(polyline, dtype=float)
    if len(vertices) - 1 > POLYLINE_PLAIN_MAX:
        ax, ay = vertices[:-1, 0], vertices[:-1, 1]
        along_x, along_y = vertices[1:, 0] - ax, vertices[1:, 1] - ay
        length2 = np.maximum(along_x * along_x + along_y * along_y, 1e-12)
        t = np.minimum(np.maximum(((x - ax) * along_x + (y - ay) * along_y) / length2, 0.0), 1.0)
        return float(np.min(np.hypot(ax + t * along_x - x, ay + t * along_y - y)))
    nearest = math.inf
    (px, py), *rest = vertices.tolist()
    for bx, by in rest:
        along_x, along_y = bx - px, by - py
        length2 = max(along_x * along_x + along_y * along_y, 1e-12)
        t = min(max(((x - px) * along_x + (y - py) * along_y) / length2, 0.0), 1.0)
        nearest = min(nearest, math.hypot(px + t * along_x - x, py + t * along_y - y))
        px, py = bx, by
    return nearest
