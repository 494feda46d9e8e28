"""Watching the estimators for divergence, and setting the in-loop one again when it is lost.

A filter that has lost its pose says so in its innovations. :class:`Watchdog` judges each
estimator over the last ``window_scans`` scans that brought it a landmark
(``[estimators.watchdog]``), on two levels:
- **diverged**: the summed NIS of the innovations it used lies beyond the ``probability``
  quantile of the chi-square distribution of their summed degrees of freedom, or more than
  ``gated_share`` of the window's observations (and at least ``min_gated``) were turned away
  by its gate. Its uncertainty no longer covers its errors; a consistent filter is judged so
  with probability ``1 - probability`` per window. The results report ``diverged`` and the
  first time, ``diverged_at_s``, per estimator. A filter told too small an R during a burst
  of sensor noise is judged diverged although its estimate may stay good.
- **lost**: the NIS averages more than ``lost_nis`` per degree of freedom (errors of five
  standard deviations, by default), or more than ``lost_gated_share`` of the observations
  were gated out: the estimate is wrong, not merely overconfident. A five-fold burst of
  range noise stays below this; a kidnap or a frozen encoder does not.

The in-loop estimator, once lost, is set again from the landmarks (:class:`Relocaliser`,
with ``relocalise``): meanwhile the robot turns on the spot at ``spin_deg_s`` instead of
driving on a pose it no longer knows, the wheel encoders carry the turn from one scan to the
next, and as soon as the observations since it stopped name two different landmarks whose
fix agrees with all of them (within the gate, with the R the estimator now believes: an
adaptive filter's own), the estimate and its covariance are reset to the fix and the robot
drives on.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from testbed import models
from testbed.config import WatchdogConfig
from testbed.models import Measurement

Array = NDArray[np.float64]

_QUANTILES: dict[tuple[float, int], float] = {}


def chi2_quantile(probability: float, dof: int) -> float:
    """``chi2.ppf(probability, dof)``, remembered (scipy's costs tens of microseconds)."""
    key = (probability, dof)
    if key not in _QUANTILES:
        _QUANTILES[key] = float(chi2.ppf(probability, dof))
    return _QUANTILES[key]


class Watchdog:
    """The consistency watch on one estimator's innovations (module docstring)."""

    def __init__(self, config: WatchdogConfig) -> None:
        self.config = config
        # per scan that brought landmarks: (summed NIS, its dof, items gated, items)
        self._window: deque[tuple[float, int, int, int]] = deque(maxlen=config.window_scans)
        self.lost = False
        self.diverged_at: float | None = None  # [s] the first time it was inconsistent

    def observe(self, t: float, estimator: Any, items: int, gated: int) -> bool:
        """Judge the estimator after an update at ``t`` [s] with ``items`` observations, of
        which its gate turned ``gated`` away (its ``innovation`` and ``innovation_cov``: the
        ones it used). True when it is now lost and was not before."""
        y = np.asarray(getattr(estimator, "innovation", np.zeros(0)), dtype=float).ravel()
        nis = 0.0
        if len(y):
            S = np.asarray(getattr(estimator, "innovation_cov", np.zeros((0, 0))), dtype=float)
            try:
                nis = float(y @ np.linalg.solve(S, y))
            except (np.linalg.LinAlgError, ValueError):
                nis = math.inf
            if not math.isfinite(nis):
                nis = math.inf
        self._window.append((nis, len(y), gated, items))
        total = sum(entry[0] for entry in self._window)
        dof = sum(entry[1] for entry in self._window)
        gated_total = sum(entry[2] for entry in self._window)
        items_total = sum(entry[3] for entry in self._window)
        config = self.config
        piled_up = gated_total >= config.min_gated
        if self.diverged_at is None and (
                (dof > 0 and total > chi2_quantile(config.probability, dof))
                or (piled_up and gated_total > config.gated_share * items_total)):
            self.diverged_at = t
        if self.lost:
            return False
        self.lost = ((dof > 0 and total > config.lost_nis * dof)
                     or (piled_up and gated_total > config.lost_gated_share * items_total))
        return self.lost

    def reset(self) -> None:
        """Start watching afresh (after the estimator was set again)."""
        self._window.clear()
        self.lost = False


def landmark_fix(points: Array, landmarks: Array) -> tuple[float, float, float]:
    """The pose ``[x, y, theta]`` of a frame in which landmarks at ``landmarks`` (n, 2) world
    [m] were seen at ``points`` (n, 2) [m]: the rigid motion that best maps the points onto
    the landmarks in least squares (two-dimensional Procrustes), n >= 2 and not all one
    landmark."""
    pc, lc = points.mean(axis=0), landmarks.mean(axis=0)
    a, b = points - pc, landmarks - lc
    theta = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])),
                       float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    c, s = math.cos(theta), math.sin(theta)
    return (float(lc[0] - (c * pc[0] - s * pc[1])), float(lc[1] - (s * pc[0] + c * pc[1])),
            theta)


def compose(pose: Array, relative: Array) -> Array:
    """``pose`` followed by ``relative`` (both [x, y, theta], the second in the first's frame)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * relative[0] - s * relative[1],
                     pose[1] + s * relative[0] + c * relative[1],
                     models.wrap_angle(pose[2] + relative[2])])


class Relocaliser:
    """Finds the robot's pose again from range-bearing observations of known landmarks made
    since it began (module docstring). Poses are kept relative to where it began, carried
    from tick to tick by the wheel distances through the midpoint model."""

    def __init__(self, wheel_base: float, R: Array, gate_probability: float | None) -> None:
        self.wheel_base = wheel_base
        self.R = np.asarray(R, dtype=float)
        self.gate = chi2_quantile(0.999 if gate_probability is None else gate_probability, 2)
        self.active = False
        self.began_at = 0.0  # [s]
        self._moved = np.zeros(3)  # where the robot is now, in the frame it began in
        self._items: list[tuple[Array, Array, Array]] = []  # (pose then, landmark, z)

    def begin(self, t: float) -> None:
        self.active = True
        self.began_at = t
        self._moved = np.zeros(3)
        self._items = []

    def move(self, u: Array) -> None:
        """The robot rolled the wheel distances ``u`` (2,) [m]."""
        self._moved = models.motion(self._moved, np.asarray(u, dtype=float), self.wheel_base)

    def observe(self, measurement: Measurement) -> None:
        """Keep a scan's range-bearing observations, from where the robot is now."""
        if measurement.model.name != models.RANGE_BEARING.name:
            return
        for at, z in zip(measurement.args, measurement.z, strict=True):
            self._items.append((self._moved.copy(), np.asarray(at, dtype=float)[:2],
                                np.asarray(z, dtype=float)))

    def fix(self, R: Array | None = None) -> tuple[Array, Array] | None:
        """The pose now and its covariance, if the observations so far fix it: two different
        landmarks at least, and every observation used within the gate of the fix (the
        worst left out, one at a time, while that leaves two landmarks); None otherwise.
        ``R`` (2, 2) is the noise of one observation as the estimator now believes it (an
        adaptive filter's own); by default the sensor's stated one."""
        noise = self.R if R is None or np.shape(R) != (2, 2) else np.asarray(R, dtype=float)
        items = list(self._items)
        while len({tuple(item[1]) for item in items}) >= 2:
            points = np.array([compose(pose, np.array([z[0] * math.cos(z[1]),
                                                       z[0] * math.sin(z[1]), 0.0]))[:2]
                               for pose, _, z in items])
            landmarks = np.array([item[1] for item in items])
            began = np.array(landmark_fix(points, landmarks))
            worst, worst_nis = 0, -1.0
            R_inv = np.linalg.inv(noise)
            for i, (pose, landmark, z) in enumerate(items):
                seen_from = compose(began, pose)
                e = models.range_bearing_residual(z, models.measure(seen_from,
                                                                    landmark[None])[0])
                nis = float(e @ R_inv @ e)
                if nis > worst_nis:
                    worst, worst_nis = i, nis
            if worst_nis <= self.gate:
                ranges = np.array([item[2][0] for item in items])
                return compose(began, self._moved), self._covariance(landmarks, ranges, noise)
            del items[worst]
        return None

    def _covariance(self, landmarks: Array, ranges: Array, R: Array) -> Array:
        """A cautious covariance of a fix from these landmarks, seen at these ranges [m]: each
        coordinate as uncertain as one observation's position (its range noise, and its
        bearing noise at the longest range), the heading as that over the landmarks' spread,
        all standard deviations doubled."""
        distinct = np.unique(landmarks, axis=0)
        spread = max(float(np.max(np.linalg.norm(distinct - distinct.mean(axis=0), axis=1))),
                     1e-3)
        sigma_position = math.sqrt(float(R[0, 0]) + float(np.max(ranges))**2 * float(R[1, 1]))
        sigma_heading = math.sqrt(float(R[1, 1])) + sigma_position / spread
        return np.diag([4.0 * sigma_position**2, 4.0 * sigma_position**2,
                        4.0 * sigma_heading**2])
