"""The unscented Kalman filter, with scaled sigma points and angle-aware means and residuals.

One implementation serves three estimators: the plain ``ukf``, and the adaptive ``faukf`` and
``aukf``, which hand it an adaptation of the measurement noise R (``testbed.estimators.adapt``).
Measurements of any model (:class:`~testbed.models.MeasurementModel`) are averaged and
subtracted with the model's own mean and residual, so bearings use circular means.

Each update draws its sigma points afresh from the predicted mean and covariance (process
noise included), as filterpy's ``UnscentedKalmanFilter`` does, so the two agree.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from testbed.core import palette
from testbed.core.linalg import mahalanobis2
from testbed.estimators import kernels
from testbed.estimators.base import EstimatorBase
from testbed.estimators.common import (
    Array,
    InputProcessCovariance,
    MotionModel,
    ProcessCovariance,
    block_diagonal,
    blocks,
    flat_indices,
    gate_threshold,
    sound_covariance,
)
from testbed.models import RANGE_BEARING, Measurement, circular_mean, wrap_angle


@dataclass(frozen=True)
class SigmaPoints:
    """Van der Merwe's scaled sigma points for an n-dimensional state.

    ``lambda = alpha^2 (n + kappa) - n``; points ``x`` and ``x +/- columns of
    sqrt((n + lambda) P)``; mean weights ``lambda / (n + lambda)`` and ``1 / (2 (n + lambda))``,
    covariance weights the same but the first, ``+ 1 - alpha^2 + beta``. The paper's scheme
    (``w_0 = 1 - 1/a^2``, ``w_i = 1/(2 n a^2)``) is ``alpha = a, kappa = 0``.
    """

    n: int = 3
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    Wm: Array = field(init=False, repr=False)
    Wc: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lam = self.alpha**2 * (self.n + self.kappa) - self.n
        if self.n + lam <= 0:
            raise ValueError("sigma points need alpha^2 (n + kappa) > 0")
        wm = np.full(2 * self.n + 1, 0.5 / (self.n + lam))
        wm[0] = lam / (self.n + lam)
        wc = wm.copy()
        wc[0] += 1.0 - self.alpha**2 + self.beta
        object.__setattr__(self, "Wm", wm)
        object.__setattr__(self, "Wc", wc)

    @property
    def scale(self) -> float:
        """``n + lambda``."""
        return self.alpha**2 * (self.n + self.kappa)

    def points(self, x: Array, P: Array) -> Array:
        """The 2n + 1 sigma points, rows of a (2n + 1, n) array."""
        if self.n == 3:
            factor = kernels.cholesky3(self.scale, P)
            if factor is None:
                raise np.linalg.LinAlgError("the sigma points' covariance is not positive "
                                            "definite")
            root = np.array(factor).T  # rows: columns of the lower factor
        else:
            root = np.linalg.cholesky(self.scale * P).T
        return np.concatenate([x[None, :], x + root, x - root])


def state_mean(points: Array, weights: Array) -> Array:
    """Weighted mean of states (k, 3); the heading is a circular mean."""
    mean = weights @ points
    mean[2] = circular_mean(points[:, 2], weights)
    return mean


def state_residual(a: Array, b: Array) -> Array:
    """``a - b`` for states (..., 3), the heading wrapped."""
    d = a - b
    d[..., 2] = wrap_angle(d[..., 2])
    return d


Mean = Callable[[Array, Array], Array]  # (points, weights) -> mean
Residual = Callable[[Array, Array], Array]  # (a, b) -> a - b


class Adaptation(Protocol):
    """Re-estimates the per-item R of one measurement model from the innovations of an update."""

    def adapt(self, R: Array, innovations: Array, S: Array, P_pred: Array) -> Array:
        """New R (d, d) from innovations (m, d), their covariances S (m, d, d) under the current
        R, and the predicted-measurement covariances without R, P_pred (m, d, d)."""
        ...

    def diagnostics(self) -> dict[str, float]:
        """What the adaptation last found (a degree of match, a tuning factor), by name."""
        ...


class UKF(EstimatorBase):
    """Unscented Kalman filter. With an ``adaptation``, an adaptive one: it adapts its own R
    for the measurements of the model ``adapts`` (starting from ``R0``) and uses the R each
    other measurement comes with."""

    colour = palette.UKF

    def __init__(self, x0: Array, P0: Array, wheel_base: float, motion: MotionModel,
                 process_cov: ProcessCovariance, sigma_points: SigmaPoints | None = None,
                 gate_probability: float | None = 0.999, adaptation: Adaptation | None = None,
                 adapts: str = RANGE_BEARING.name, R0: Array | None = None,
                 x_mean: Mean = state_mean, x_residual: Residual = state_residual) -> None:
        super().__init__(x0, P0)
        if adaptation is not None and R0 is None:
            raise ValueError("an adaptive UKF needs the R0 it starts from")
        self.wheel_base = wheel_base
        self.motion = motion
        self.process_cov = process_cov
        self.sigma = sigma_points or SigmaPoints()
        self.gate_probability = gate_probability
        self.adaptation = adaptation
        self.adapts = adapts
        self.R = None if R0 is None else np.array(R0, dtype=float)  # the adapted R
        self.R0 = None if R0 is None else np.array(R0, dtype=float)
        self.x_mean, self.x_residual = x_mean, x_residual
        # the plain-float kernel for the shipped models; False: the generic numpy code
        self.fused = (kernels.fused(motion, process_cov) and x_mean is state_mean
                      and x_residual is state_residual)
        self._weights = (self.sigma.scale, self.sigma.Wm.tolist(), self.sigma.Wc.tolist())

    def _points(self) -> Array:
        try:
            return self.sigma.points(self.x, self.P)
        except np.linalg.LinAlgError:
            self.P = sound_covariance(self.P)
            return self.sigma.points(self.x, self.P)

    def reset(self, x: Array, P: Array) -> None:
        """Start again from ``x`` and ``P``; an adaptive filter's R starts again from R0 and
        its adaptation forgets the innovations it has seen (those of the estimate that was
        lost say nothing about the sensor)."""
        super().reset(x, P)
        if self.R0 is not None:
            self.R = self.R0.copy()
        restart = getattr(self.adaptation, "restart", None)
        if callable(restart):
            restart()

    def predict(self, u: Array) -> None:
        if self.fused and isinstance(self.process_cov, InputProcessCovariance):
            moved = kernels.unscented_midpoint_predict(self.x, self.P, u, self.u_previous,
                                                       self.wheel_base, self.process_cov,
                                                       *self._weights)
            if moved is not None:
                self.x, self.P = moved
                self.remember_input(u)
                return
        Q = self.process_cov(self.x, u, self.u_previous)
        self.remember_input(u)
        X = self.motion(self._points(), u, self.wheel_base)
        x = self.x_mean(X, self.sigma.Wm)
        d = self.x_residual(X, x)
        self.x = x
        self.P = sound_covariance((d.T * self.sigma.Wc) @ d + Q)

    def update(self, measurement: Measurement) -> None:
        model, m, dim = measurement.model, len(measurement), measurement.model.dim
        self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
        if m == 0:
            return
        X = self._points()
        Z = model.h(X, measurement.args)  # (2n + 1, m, dim)
        zbar = model.mean(Z, self.sigma.Wm)
        dZ = model.residual(Z, zbar).reshape(len(X), dim * m)
        dX = self.x_residual(X, self.x)
        weighted = dZ.T * self.sigma.Wc
        P_pred = weighted @ dZ  # predicted-measurement covariance, without R
        P_xz = (dX.T * self.sigma.Wc) @ dZ
        e = model.residual(measurement.z, zbar)
        R = measurement.R
        if self.adaptation is not None and self.R is not None and model.name == self.adapts:
            S_before = P_pred + block_diagonal(self.R, m)
            self.R = self.adaptation.adapt(self.R, e, blocks(S_before, m, dim),
                                           blocks(P_pred, m, dim))
            R = self.R
        S = P_pred + block_diagonal(R, m)
        gate = gate_threshold(self.gate_probability, dim)
        accepted = mahalanobis2(e, blocks(S, m, dim)) <= gate
        self.rejected += int(m - accepted.sum())
        self.updates += int(accepted.sum())
        if not accepted.any():
            return
        y = e.ravel()
        if not accepted.all():
            rows = flat_indices(accepted, dim)
            S, P_xz, y = S[np.ix_(rows, rows)], P_xz[:, rows], y[rows]
        K = np.linalg.solve(S, P_xz.T).T  # S is symmetric
        self.x = self.x_residual(self.x + K @ y, np.zeros(3))  # heading back in (-pi, pi]
        self.P = sound_covariance(self.P - K @ S @ K.T)
        self.innovation, self.innovation_cov = y, S

    def diagnostics(self) -> dict[str, float]:
        """The adaptation's own diagnostics and ``r_trace``, tr(R) of the adapted R."""
        if self.adaptation is None or self.R is None:
            return {}
        return {**self.adaptation.diagnostics(), "r_trace": float(np.trace(self.R))}


class FAUKF(UKF):
    """The UKF with the paper's fuzzy adaptation of R (:class:`~testbed.estimators.adapt.
    FuzzyAdaptation`, docs/model/index.md)."""

    colour = palette.FAUKF


class AUKF(UKF):
    """The UKF with Sage-Husa covariance matching of R (:class:`~testbed.estimators.adapt.
    SageHusaAdaptation`, docs/model/index.md): the adaptive baseline the paper lacks."""

    colour = palette.AUKF
