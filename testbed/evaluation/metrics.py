"""Errors of an estimated trajectory against the truth, over the same time stamps."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from testbed.core.linalg import mahalanobis2
from testbed.core.stats import chi2_quantile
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


def error_before(times: NDArray[np.float64], errors: NDArray[np.float64], began: float,
                 before_s: float = 3.0) -> float:
    """The RMSE of the position error ``errors`` (k,) [m] over the ``before_s`` before
    ``began`` (sim time [s]); 0 if no sample falls there."""
    before = errors[(times >= began - before_s) & (times < began)]
    return float(np.sqrt(np.mean(before**2))) if len(before) else 0.0


def recovery_time(times: NDArray[np.float64], errors: NDArray[np.float64], began: float,
                  ended: float, before_s: float = 3.0, floor_m: float = 0.02,
                  hold_s: float = 1.0, until: float | None = None) -> float | None:
    """Seconds from a fault's end (``ended``, sim time [s]) until the position error
    ``errors`` (k,) [m] at ``times`` (k,) is back within ``max(2 rmse, floor_m)``, ``rmse``
    that over the ``before_s`` before the fault ``began``, and stays there ``hold_s``; 0 if it
    never left; None if it never came back (or the run ended before it could be seen to
    stay). ``until`` [s], the next fault's start: what comes after it is that fault's to
    answer for, so a recovery must be seen, held, before it."""
    bound = max(2.0 * error_before(times, errors, began, before_s), floor_m)
    after = (times >= ended - 1e-9) & (times < (math.inf if until is None else until) - 1e-9)
    t, e = times[after], errors[after]
    if len(t) == 0:
        return None  # nothing of it seen: the run, or the next fault, came first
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


def rpe_pairs(positions: NDArray[np.float64], delta_m: float = 1.0) -> list[tuple[int, int]]:
    """The pose pairs a relative pose error over ``delta_m`` of travel compares, chosen as
    evo (1.38) chooses them for ``--delta_unit m``: along ``positions`` (k, 2+), the
    estimate's, from pose 0, the next pose at which the path walked since the last one
    reaches ``delta_m`` (what it overshoots is dropped), back to back."""
    steps = np.hypot(*np.diff(np.asarray(positions, dtype=float)[:, :2], axis=0).T)
    ids, walked = [0], 0.0
    for i, step in enumerate(steps, start=1):
        walked += float(step)
        if walked >= delta_m:
            ids.append(i)
            walked = 0.0
    return list(pairwise(ids))


def relative_pose_errors(truth: NDArray[np.float64], estimate: NDArray[np.float64],
                         delta_m: float = 1.0) -> tuple[NDArray[np.float64],
                                                        NDArray[np.float64]]:
    """The relative pose error over each of :func:`rpe_pairs` (on the estimate), as evo
    defines it for the reference Q (``truth``) and the estimate P, both (k, 3) planar poses:
    ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``; returns its translation's length [m] and its
    rotation's angle [rad] per pair."""
    q, p = np.asarray(truth, dtype=float), np.asarray(estimate, dtype=float)
    pairs = np.array(rpe_pairs(p, delta_m), dtype=int).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]

    def relative(poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c, s = np.cos(poses[i, 2]), np.sin(poses[i, 2])
        d = poses[j, :2] - poses[i, :2]
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]), \
            poses[j, 2] - poses[i, 2]

    (tq, aq), (tp, ap) = relative(q), relative(p)
    # E's translation is R(-aq) (tp - tq): its length is that of tp - tq
    return np.hypot(*(tp - tq).T), np.abs(wrap_angle(ap - aq))


def rpe_rmse(truth: NDArray[np.float64], estimate: NDArray[np.float64],
             delta_m: float = 1.0) -> tuple[float | None, float | None]:
    """The RMSE over the pairs of :func:`relative_pose_errors`: translation [m], rotation
    [rad] (what ``evo_rpe --delta 1 --delta_unit m`` prints as rmse with ``-r trans_part`` and
    ``-r angle_rad``); None, None if the estimate did not travel ``delta_m``."""
    trans, rot = relative_pose_errors(truth, estimate, delta_m)
    if len(trans) == 0:
        return None, None
    return float(np.sqrt(np.mean(trans**2))), float(np.sqrt(np.mean(rot**2)))


def nis_consistency(nis: NDArray[np.float64], dof: NDArray[np.int64],
                    probability: float = 0.95) -> tuple[float | None, float | None]:
    """Of innovations with normalised squared values ``nis`` and ``dof`` degrees of freedom
    each: their mean NIS per degree of freedom (1 for a consistent filter), and the share
    inside the two-sided ``probability`` interval of their chi-square distribution; None, None
    without innovations."""
    nis, dof = np.asarray(nis, dtype=float), np.asarray(dof, dtype=int)
    keep = dof > 0
    nis, dof = nis[keep], dof[keep]
    if len(nis) == 0:
        return None, None
    tail = (1.0 - probability) / 2.0
    low, high = chi2_quantile(tail, dof), chi2_quantile(1.0 - tail, dof)
    return float(np.mean(nis / dof)), float(np.mean((nis >= low) & (nis <= high)))


def path_jerk(times: NDArray[np.float64], positions: NDArray[np.float64],
              window_s: float = 0.2) -> float:
    """The integrated squared jerk [m^2/s^5] of a path sampled at regular ``times``: the
    integral of |d^3 p / dt^3|^2, the jerk from a Savitzky-Golay fit (cubic, over
    ``window_s``), which keeps the physics' sub-millimetre rattle from swamping it."""
    p = np.asarray(positions, dtype=float)[:, :2]
    if len(p) < 5:
        return 0.0
    dt = float(times[1] - times[0])
    window = max(5, round(window_s / dt) | 1)
    if window > len(p):
        window = len(p) if len(p) % 2 else len(p) - 1
    if window < 5:
        return 0.0
    jerk = cubic_fit_third_derivative(p, window, dt)
    return float(np.sum(jerk**2) * dt)


def cubic_fit_third_derivative(samples: NDArray[np.float64], window: int, dt: float
                               ) -> NDArray[np.float64]:
    """The third derivative of ``samples`` (n, k), spaced ``dt`` apart, from a least-squares
    cubic over each odd ``window`` of them (the Savitzky-Golay filter of
    ``scipy.signal.savgol_filter(samples, window, 3, deriv=3, delta=dt, axis=0)``;
    ``scipy.signal`` would import ``scipy.stats`` with it). A cubic's third derivative is the
    same all along it, so the first and last half windows take the fit of the first and last
    whole window, as scipy's default ``mode="interp"`` gives."""
    half = window // 2
    offsets = dt * np.arange(-half, half + 1, dtype=float)
    # the cubic's t^3 coefficient is a fixed weighting of the window; its third derivative 6 a3
    weights = 6.0 * np.linalg.pinv(np.vander(offsets, 4, increasing=True))[3]
    windows = np.lib.stride_tricks.sliding_window_view(samples, window, axis=0)
    inner = windows @ weights  # (n - window + 1, k)
    return np.concatenate([np.repeat(inner[:1], half, axis=0), inner,
                           np.repeat(inner[-1:], half, axis=0)])


def path_curvature(positions: NDArray[np.float64], step_m: float = 0.01) -> float:
    """The mean absolute curvature [1/m] of a path: how far its direction of travel turns,
    in total, per metre driven (the path resampled every ``step_m``, so that standing or
    turning on the spot adds nothing but the turn); 0 for a path shorter than two steps."""
    p = np.asarray(positions, dtype=float)[:, :2]
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    length = float(along[-1])
    if length < 2 * step_m:
        return 0.0
    s = np.arange(0.0, length, step_m)
    x, y = np.interp(s, along, p[:, 0]), np.interp(s, along, p[:, 1])
    heading = np.arctan2(np.diff(y), np.diff(x))
    return float(np.sum(np.abs(wrap_angle(np.diff(heading)))) / length)
