"""Motion and measurement models of the differential-drive robot: pure, typed functions.

States are ``x = [x, y, theta]`` [m, m, rad]; odometry inputs ``u = [ds_l, ds_r]`` [m] are the
distances rolled by the left and right wheel over one control tick.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles [rad] to (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    wrapped = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def motion(x: NDArray[np.float64], u: NDArray[np.float64],
           wheel_base: float) -> NDArray[np.float64]:
    """The midpoint odometry model (METHOD.md eq. 10): the pose after rolling ``u``.

    ``ds = (ds_r + ds_l) / 2``, ``dtheta = (ds_r - ds_l) / L``; the robot moves ``ds`` along
    the heading halfway through the turn, ``theta + dtheta / 2``.
    """
    ds = 0.5 * (u[0] + u[1])
    dtheta = (u[1] - u[0]) / wheel_base
    mid = x[2] + 0.5 * dtheta
    return np.array([x[0] + ds * np.cos(mid), x[1] + ds * np.sin(mid),
                     float(wrap_angle(x[2] + dtheta))])


def measure(x: NDArray[np.float64], landmarks: NDArray[np.float64]) -> NDArray[np.float64]:
    """Range [m] and bearing [rad] from pose ``x`` to each landmark (m, 2): shape (m, 2).

    ``r = hypot(dx, dy)``, ``b = atan2(dy, dx) - theta`` wrapped to (-pi, pi] (METHOD.md 2; the
    paper's swapped ``atan2`` arguments are an erratum).
    """
    d = np.asarray(landmarks, dtype=float).reshape(-1, 2) - x[:2]
    return np.stack([np.hypot(d[:, 0], d[:, 1]),
                     wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - x[2])], axis=1)
