"""Motion and measurement models of the differential-drive robot: pure, typed functions.

States are ``x = [x, y, theta]`` [m, m, rad]; odometry inputs ``u = [ds_l, ds_r]`` [m] are the
distances rolled by the left and right wheel over one control tick. The models accept one state
``(3,)`` or a stack of them ``(k, 3)`` (the sigma points of a UKF) and broadcast over it.
Measurements of ``m`` landmarks are ``(m, 2)`` arrays of ``[range, bearing]``; flattened, a
measurement vector is ``[r_1, b_1, r_2, b_2, ...]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles [rad] to (-pi, pi]."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    if wrapped.ndim == 0:
        return np.float64(np.pi) if wrapped == -np.pi else wrapped
    wrapped[wrapped == -np.pi] = np.pi
    return wrapped


def circular_mean(angles: ArrayLike, weights: ArrayLike) -> Array:
    """Weighted mean of angles [rad] over their first axis: the direction of the weighted sum
    of their unit vectors (weights may be negative, as a UKF's centre weight can be)."""
    a = np.asarray(angles, dtype=float)
    w = np.asarray(weights, dtype=float)
    if a.ndim > 2:
        return np.arctan2(np.tensordot(w, np.sin(a), axes=1), np.tensordot(w, np.cos(a), axes=1))
    return np.arctan2(w @ np.sin(a), w @ np.cos(a))


def motion(x: Array, u: Array, wheel_base: float) -> Array:
    """The midpoint odometry model (METHOD.md eq. 10): the pose after rolling ``u``.

    ``ds = (ds_r + ds_l) / 2``, ``dtheta = (ds_r - ds_l) / L``; the robot moves ``ds`` along
    the heading halfway through the turn, ``theta + dtheta / 2``. (The paper's eq. 15, with
    ``cos(dtheta)``, contradicts its eq. 10 and is wrong.)
    """
    ds = 0.5 * (u[0] + u[1])
    dtheta = (u[1] - u[0]) / wheel_base
    mid = x[..., 2] + 0.5 * dtheta
    moved = np.empty(np.shape(x))
    moved[..., 0] = x[..., 0] + ds * np.cos(mid)
    moved[..., 1] = x[..., 1] + ds * np.sin(mid)
    moved[..., 2] = wrap_angle(x[..., 2] + dtheta)
    return moved


def motion_jacobians(x: Array, u: Array, wheel_base: float) -> tuple[Array, Array]:
    """Jacobians of :func:`motion` at one state: ``F = df/dx`` (3, 3) and ``G = df/du`` (3, 2)."""
    ds = 0.5 * (u[0] + u[1])
    mid = x[2] + 0.5 * (u[1] - u[0]) / wheel_base
    c, s = np.cos(mid), np.sin(mid)
    turn = ds / (2.0 * wheel_base)
    F = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
    G = np.array([[0.5 * c + turn * s, 0.5 * c - turn * s],
                  [0.5 * s - turn * c, 0.5 * s + turn * c],
                  [-1.0 / wheel_base, 1.0 / wheel_base]])
    return F, G


def measure(x: Array, landmarks: Array) -> Array:
    """Range [m] and bearing [rad] from pose(s) ``x`` to each landmark (m, 2): shape (..., m, 2).

    ``r = hypot(dx, dy)``, ``b = atan2(dy, dx) - theta`` wrapped to (-pi, pi] (METHOD.md 2; the
    paper's swapped ``atan2`` arguments are an erratum).
    """
    points = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    d = points - x[..., None, :2]
    bearing = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - x[..., None, 2])
    return np.stack([np.hypot(d[..., 0], d[..., 1]), bearing], axis=-1)


def measure_jacobian(x: Array, landmarks: Array) -> Array:
    """Jacobian of the flattened :func:`measure` at one state: (2m, 3)."""
    d = np.asarray(landmarks, dtype=float).reshape(-1, 2) - x[:2]
    q = np.sum(d**2, axis=1)
    r = np.sqrt(q)
    H = np.zeros((len(d), 2, 3))
    H[:, 0, 0], H[:, 0, 1] = -d[:, 0] / r, -d[:, 1] / r
    H[:, 1, 0], H[:, 1, 1], H[:, 1, 2] = d[:, 1] / q, -d[:, 0] / q, -1.0
    return H.reshape(-1, 3)
