"""Errors of an estimated trajectory against the truth, over the same time stamps."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.linalg import mahalanobis2
from testbed.models import wrap_angle


def pose_errors(truth: NDArray[np.float64], estimate: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-step errors ``estimate - truth`` (k, 3): x [m], y [m], theta [rad] (wrapped)."""
    error = np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float)
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def error_summary(truth: NDArray[np.float64], estimate: NDArray[np.float64]) -> dict[str, float]:
    """RMSE and mean absolute error per axis, position RMSE and the final position error."""
    e = pose_errors(truth, estimate)
    rmse = np.sqrt(np.mean(e**2, axis=0))
    mae = np.mean(np.abs(e), axis=0)
    return {
        "rmse_x": float(rmse[0]), "rmse_y": float(rmse[1]), "rmse_theta": float(rmse[2]),
        "rmse_pos": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
        "mae_x": float(mae[0]), "mae_y": float(mae[1]), "mae_theta": float(mae[2]),
        "final_error_m": float(np.hypot(e[-1, 0], e[-1, 1])),
    }


def nees(truth: NDArray[np.float64], estimate: NDArray[np.float64],
         covariance: NDArray[np.float64], dims: int) -> NDArray[np.float64]:
    """Normalised estimation error squared per step, ``e^T P^-1 e``, over the first ``dims``
    state components (2: the position, 3: the full pose)."""
    e = pose_errors(truth, estimate)[:, :dims]
    return mahalanobis2(e, np.asarray(covariance)[:, :dims, :dims])


def recovery_time(times: NDArray[np.float64], errors: NDArray[np.float64], began: float,
                  ended: float, before_s: float = 3.0, floor_m: float = 0.02,
                  hold_s: float = 1.0) -> float | None:
    """Seconds from a fault's end (``ended``, sim time [s]) until the position error
    ``errors`` (k,) [m] at ``times`` (k,) is back within ``max(2 rmse, floor_m)``, ``rmse``
    that over the ``before_s`` before the fault ``began``, and stays there ``hold_s``; 0 if it
    never left; None if it never came back (or the run ended before it could be seen to
    stay)."""
    before = errors[(times >= began - before_s) & (times < began)]
    rmse = float(np.sqrt(np.mean(before**2))) if len(before) else 0.0
    bound = max(2.0 * rmse, floor_m)
    after = times >= ended - 1e-9
    t, e = times[after], errors[after]
    outside = np.flatnonzero(e > bound)
    if len(outside) == 0:
        return 0.0
    # candidate starts: the first sample, and each one just after the error was outside
    starts = ([0] if e[0] <= bound else []) + [int(o) + 1 for o in outside if o + 1 < len(t)]
    for start in starts:
        if e[start] > bound:
            continue
        if t[-1] < t[start] + hold_s - 1e-9:
            return None  # the run ended before it could be seen to stay there
        following = outside[outside > start]
        if len(following) == 0 or t[following[0]] > t[start] + hold_s + 1e-9:
            return float(t[start] - ended)
    return None
