"""The extended Kalman filter: the motion and measurement models linearised at the estimate."""

from __future__ import annotations

import numpy as np

from testbed.core import palette
from testbed.core.linalg import mahalanobis2
from testbed.estimators.common import (
    Array,
    MotionJacobians,
    MotionModel,
    ProcessCovariance,
    block_diagonal,
    blocks,
    flat_indices,
    gate_threshold,
    sound_covariance,
)
from testbed.estimators.odometry import Odometry
from testbed.models import Measurement, wrap


class EKF(Odometry):
    """Dead reckoning's linearised prediction, plus updates on any measurement whose model
    has a Jacobian; each item gated on its own, Joseph-form covariance update."""

    colour = palette.EKF

    def __init__(self, x0: Array, P0: Array, wheel_base: float, motion: MotionModel,
                 jacobians: MotionJacobians, process_cov: ProcessCovariance,
                 gate_probability: float | None = 0.999) -> None:
        super().__init__(x0, P0, wheel_base, motion, jacobians, process_cov)
        self.gate_probability = gate_probability

    def update(self, measurement: Measurement) -> None:
        model, m, d = measurement.model, len(measurement), measurement.model.dim
        self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
        if m == 0:
            return
        e = model.residual(measurement.z, model.h(self.x, measurement.args))
        H = model.jacobian(self.x, measurement.args)
        R = measurement.R
        S = H @ self.P @ H.T + block_diagonal(R, m)
        accepted = mahalanobis2(e, blocks(S, m, d)) <= gate_threshold(self.gate_probability, d)
        self.rejected += int(m - accepted.sum())
        self.updates += int(accepted.sum())
        if not accepted.any():
            return
        y = e.ravel()
        if not accepted.all():
            rows = flat_indices(accepted, d)
            H, S, y = H[rows], S[np.ix_(rows, rows)], y[rows]
        K = np.linalg.solve(S, H @ self.P).T  # S is symmetric
        self.x = self.x + K @ y
        self.x[2] = wrap(float(self.x[2]))
        I_KH = np.eye(3) - K @ H
        R_a = block_diagonal(R, len(y) // d)
        self.P = sound_covariance(I_KH @ self.P @ I_KH.T + K @ R_a @ K.T)  # Joseph form
        self.innovation, self.innovation_cov = y, S
