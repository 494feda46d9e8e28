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
