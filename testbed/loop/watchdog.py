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
- **lost** (watched for the in-loop estimator): in each of the last ``lost_scans`` of those
  scans, even the best observation's NIS per degree of freedom against the estimate before
  its update (:func:`best_prior_nis`: from ``x``, ``P``, the model and the sensor's stated R
  alone, the gate playing no part; for detections that name no pole, those the estimator
  paired, and none paired counts as beyond) is beyond ``lost_nis``:
  errors of ten standard deviations, by default. The estimate is then wrong, not merely
  overconfident: after a kidnap or a frozen encoder the landmarks are hundreds or thousands
  beyond; in a five-fold burst of range noise (``noise_burst``) the best observation averages
  about 14. A false return among true ones changes nothing, and a scan that saw nothing but
  clutter (a chair's legs, 500 beyond) is outvoted by the scans beside it. Only scans between
  which the robot moved count (``testbed.loop.estimation``): standing still, waiting for a
  person to pass, it sees the same pole half hidden by the same leg scan after scan.

The in-loop estimator, once lost, is set again from the landmarks (:class:`Relocaliser`,
with ``relocalise``). Meanwhile the robot turns on the spot instead of driving on a pose it
no longer knows: by ``look_every_deg`` at ``spin_deg_s``, then standing still for ``look_s``
to look (only the scans taken at rest are used), the wheel encoders carrying the turn from
one look to the next. As soon as ``fix_observations`` observations since it stopped, of two
landmarks or more, agree on a pose (within the gate, with the R the estimator now believes:
an adaptive filter's own), the estimate and its covariance are reset to that fix; the robot
turns on until the estimate's position and heading standard deviations are within
``resume_sigma_m`` and ``resume_sigma_deg``, then drives on (``testbed.loop.estimation``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import models
from testbed.config.types import WatchdogConfig
from testbed.estimators.common import gate_threshold
from testbed.loop.global_match import match_points
from testbed.models import Measurement

Array = NDArray[np.float64]

def best_prior_nis(estimator: Any, measurement: Measurement) -> float:
    """How well the best of a measurement's items agrees with an estimate before it is
    updated with them: the smallest, over the items, of the NIS per degree of freedom of
    ``e = z - h(x)`` with covariance ``H P H^T + R`` (``H`` the model's Jacobian at ``x``,
    ``R`` the sensor's stated one: an adaptive filter that has raised its own R to swallow
    the innovations of a lost estimate must not hide it). It needs nothing of the estimator
    but ``x`` and ``P``, so it judges a plug-in as it judges ours, and its gate plays no
    part; a false return among true ones does not raise it."""
    model, dim = measurement.model, measurement.model.dim
    x = np.asarray(estimator.x, dtype=float)
    P = np.asarray(estimator.P, dtype=float)
    R = measurement.R
    e = model.residual(measurement.z, model.h(x, measurement.args)).reshape(-1, dim)
    H = model.jacobian(x, measurement.args).reshape(-1, dim, 3)
    best = math.inf
    for e_i, H_i in zip(e, H, strict=True):
        try:
            nis = float(e_i @ np.linalg.solve(H_i @ P @ H_i.T + R, e_i)) / dim
        except np.linalg.LinAlgError:
            continue
        if math.isfinite(nis):
            best = min(best, nis)
    return best


class Watchdog:
    """The consistency watch on one estimator (module docstring)."""

    def __init__(self, config: WatchdogConfig) -> None:
        self.config = config
        # per scan that brought landmarks: (summed NIS of the items used, its dof, items gated,
        # items), and the best item's NIS per dof against the estimate before the update
        self._window: deque[tuple[float, int, int, int]] = deque(maxlen=config.window_scans)
        self._priors: deque[float] = deque(maxlen=config.lost_scans)
        self.lost = False
        self.diverged_at: float | None = None  # [s] the first time it was inconsistent
        # every update's NIS and its degrees of freedom, the whole run (reset keeps them)
        self.innovations: list[tuple[float, int]] = []

    def observe(self, t: float, estimator: Any, items: int, gated: int) -> None:
        """Judge the estimator after an update at ``t`` [s] with ``items`` observations, of
        which its gate turned ``gated`` away (its ``innovation`` and ``innovation_cov``: the
        ones it used): diverged or not."""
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
            self.innovations.append((nis, len(y)))
        self._window.append((nis, len(y), gated, items))
        if self.diverged_at is not None:
            return
        total = sum(entry[0] for entry in self._window)
        dof = sum(entry[1] for entry in self._window)
        gated_total = sum(entry[2] for entry in self._window)
        items_total = sum(entry[3] for entry in self._window)
        config = self.config
        if ((dof > 0 and total > gate_threshold(config.probability, dof))
                or (gated_total >= config.min_gated
                    and gated_total > config.gated_share * items_total)):
            self.diverged_at = t

    def judge_lost(self, best_nis: float) -> bool:
        """Judge the estimate lost or not from a scan's :func:`best_prior_nis`: lost when in
        every one of the last ``lost_scans`` scans even the best observation's NIS per degree
        of freedom is beyond ``lost_nis`` (one scan of nothing but clutter, a chair's legs,
        must not make a good estimate lost). True when it is now lost and was not before."""
        self._priors.append(best_nis)
        if self.lost or len(self._priors) < self.config.lost_scans:
            return False
        self.lost = min(self._priors) > self.config.lost_nis
        return self.lost

    def reset(self) -> None:
        """Start watching afresh (after the estimator was set again)."""
        self._window.clear()
        self._priors.clear()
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
    from tick to tick by the wheel distances through the midpoint model. Observations that
    name no landmark (the scan detector's) are first matched to the map ``landmarks`` (n, 2)
    [m] all together (:func:`testbed.loop.global_match.match_points`): which pole each is,
    and which are false, found from the pattern they make; where a map's symmetry leaves
    several poses, the one nearest where the lost estimate was, if one is clearly nearest."""

    def __init__(self, wheel_base: float, R: Array, gate_probability: float | None,
                 min_observations: int = 6, max_observations: int = 30,
                 landmarks: Array | None = None) -> None:
        self.landmarks = (np.zeros((0, 2)) if landmarks is None
                          else np.asarray(landmarks, dtype=float).reshape(-1, 2))
        self.wheel_base = wheel_base
        self.min_observations = min_observations
        # the newest this many: each fix tries leaving out the worst one at a time, so its
        # cost grows with the square of their number (the shipped runs' fixes use at most 12)
        self.max_observations = max_observations
        self.R = np.asarray(R, dtype=float)
        self.gate = gate_threshold(0.999 if gate_probability is None else gate_probability)
        self.active = False
        self.began_at = 0.0  # [s]
        self._moved = np.zeros(3)  # where the robot is now, in the frame it began in
        self._items: deque[tuple[Array, Array, Array]] = deque(maxlen=max_observations)
        self._still_since = 0.0  # [s] the robot has not moved since
        self._added = 0  # observations kept since it began
        self._failed: tuple[int, bytes] | None = None  # what the last fix found nothing in
        self._near: tuple[float, float] | None = None  # [m] where it believed it was, lost

    def begin(self, t: float, estimate: Array | None = None) -> None:
        """Start looking at ``t`` [s], the robot believed to be at ``estimate`` (the lost
        estimate: where, of the poses a symmetric map allows, it looks first)."""
        self.active = True
        self.began_at = t
        self._near = (None if estimate is None
                      else (float(estimate[0]), float(estimate[1])))
        self._moved = np.zeros(3)
        self._items.clear()
        self._still_since = t
        self._added = 0
        self._failed = None

    def move(self, u: Array, t: float) -> None:
        """The robot rolled the wheel distances ``u`` (2,) [m] up to sim time ``t`` [s]."""
        u = np.asarray(u, dtype=float)
        if np.any(u != 0.0):
            self._still_since = t
        self._moved = models.motion(self._moved, u, self.wheel_base)

    def observe(self, measurement: Measurement) -> None:
        """Keep a scan's range-bearing observations, from where the robot is now, if it has
        not moved since the scan began (a scan taken over time while turning would put each
        landmark where the turn had carried the lidar)."""
        if (measurement.model.name != models.RANGE_BEARING.name
                or measurement.t < self._still_since - 1e-9):
            return
        for at, z in zip(measurement.args, measurement.z, strict=True):
            self._items.append((self._moved.copy(), np.asarray(at, dtype=float)[:2],
                                np.asarray(z, dtype=float)))
            self._added += 1

    def fix(self, R: Array | None = None) -> tuple[Array, Array] | None:
        """The pose now and its covariance, if the observations so far fix it: at least
        ``min_observations`` of two different landmarks or more, every one used within the
        gate of the fix (the worst left out, one at a time, while enough remain); None
        otherwise. ``R`` (2, 2) is the noise of one observation as the estimator now believes
        it (an adaptive filter's own); by default the sensor's stated one.

        The fix: the rigid motion that best maps the observed points onto the landmarks
        (:func:`landmark_fix`), refined by Gauss-Newton on the range-bearing residuals
        weighted by R^-1; its covariance is the inverse of their information, carried to the
        pose now through the motion since, and doubled (the encoders' error over the turn is
        not in it)."""
        noise = self.R if R is None or np.shape(R) != (2, 2) else np.asarray(R, dtype=float)
        tried = (self._added, noise.tobytes())
        if tried == self._failed:  # the same observations and noise: the same answer
            return None
        found = self._fix(noise)
        self._failed = tried if found is None else None
        return found

    def _fix(self, noise: Array) -> tuple[Array, Array] | None:
        weight = np.asarray(np.linalg.inv(noise), dtype=np.float64)
        items = list(self._items)
        if any(not np.isfinite(item[1]).all() for item in items):
            items = self._identified(items, noise)
        while (len(items) >= self.min_observations
               and len({tuple(item[1]) for item in items}) >= 2):
            began, information, residuals = self._solve(items, weight)
            nis = [float(e @ weight @ e) for e in residuals]
            worst = int(np.argmax(nis))
            if nis[worst] <= self.gate:
                try:
                    began_cov = np.linalg.inv(information)
                except np.linalg.LinAlgError:
                    return None
                now = compose(began, self._moved)
                carry = _numeric_jacobian(lambda pose: compose(pose, self._moved), began,
                                          angles=(2,))
                return now, 2.0 * (carry @ began_cov @ carry.T)
            del items[worst]
        return None

    def _identified(self, items: list[tuple[Array, Array, Array]],
                    noise: Array) -> list[tuple[Array, Array, Array]]:
        """The items with each observation that named no landmark given the one the pattern
        of them all matches on the map (:func:`~testbed.loop.global_match.match_points`),
        those it matches to none left out; none if the match is not unique. A point counts
        as on a pole within three of its range's standard deviations (2 cm at least)."""
        points = np.array([compose(pose, np.array([z[0] * math.cos(z[1]),
                                                   z[0] * math.sin(z[1]), 0.0]))[:2]
                           for pose, _, z in items])
        tolerance = max(0.02, 3.0 * math.sqrt(float(noise[0, 0])))
        found = match_points(points, self.landmarks, tolerance,
                             min_inliers=self.min_observations, near=self._near)
        if found is None:
            return []
        return [(pose, self.landmarks[index], z)
                for (pose, _, z), index in zip(items, found.landmark.tolist(), strict=True)
                if index >= 0]

    @staticmethod
    def _solve(items: list[tuple[Array, Array, Array]], weight: Array,
               iterations: int = 5) -> tuple[Array, Array, list[Array]]:
        """The pose where the robot began, its information matrix, and each item's residual."""
        points = np.array([compose(pose, np.array([z[0] * math.cos(z[1]),
                                                   z[0] * math.sin(z[1]), 0.0]))[:2]
                           for pose, _, z in items])
        landmarks = np.array([item[1] for item in items])
        began = np.array(landmark_fix(points, landmarks))

        def residuals(pose: Array) -> list[Array]:
            return [models.range_bearing_residual(
                z, models.measure(compose(pose, relative), landmark[None])[0])
                for relative, landmark, z in items]

        information = np.eye(3)
        for _ in range(iterations):
            r = residuals(began)
            J = [-_numeric_jacobian(lambda pose, relative=relative, landmark=landmark:
                                    models.measure(compose(pose, relative), landmark[None])[0],
                                    began, angles=(1,))
                 for relative, landmark, _ in items]
            information = sum((j.T @ weight @ j for j in J), np.zeros((3, 3)))
            gradient = sum((j.T @ weight @ e for j, e in zip(J, r, strict=True)), np.zeros(3))
            try:
                step = np.linalg.solve(information, gradient)
            except np.linalg.LinAlgError:
                break
            began = began - step
            began[2] = models.wrap_angle(began[2])
            if float(np.max(np.abs(step))) < 1e-10:
                break
        return began, information, residuals(began)


def _numeric_jacobian(f: Any, x: Array, angles: tuple[int, ...], step: float = 1e-6) -> Array:
    """d f / d x (len f(x), len x) by central differences, the differences of the outputs
    at ``angles`` wrapped."""
    columns = []
    for i in range(len(x)):
        dx = np.zeros(len(x))
        dx[i] = step
        difference = np.asarray(f(x + dx), dtype=float) - np.asarray(f(x - dx), dtype=float)
        for k in angles:
            difference[k] = models.wrap_angle(difference[k])
        columns.append(difference / (2 * step))
    return np.column_stack(columns)
