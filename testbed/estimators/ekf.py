"""The extended Kalman filter: the motion and measurement models linearised at the estimate."""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from testbed.estimators.common import (
    Array,
    MeasurementJacobian,
    MeasurementModel,
    MotionJacobians,
    MotionModel,
    ProcessCovariance,
    blocks,
    flat_indices,
    gate_threshold,
    mahalanobis2,
    residual,
    sound_covariance,
)
from testbed.estimators.odometry import Odometry
from testbed.models import wrap_angle


class EKF(Odometry):
    """Dead reckoning's linearised prediction, plus landmark updates."""

    name = "ekf"

    def __init__(self, x0: Array, P0: Array, R: Array, wheel_base: float, motion: MotionModel,
                 jacobians: MotionJacobians, measure: MeasurementModel,
                 measure_jacobian: MeasurementJacobian, process_cov: ProcessCovariance,
                 gate_probability: float | None = 0.999) -> None:
        super().__init__(x0, P0, wheel_base, motion, jacobians, process_cov)
        self.R = np.array(R, dtype=float)
        self.measure = measure
        self.measure_jacobian = measure_jacobian
        self.gate = gate_threshold(gate_probability)

    @property
    def measurement_noise(self) -> Array:
        return self.R

    def update(self, z: Array, landmarks: Array) -> None:
        m = len(z)
        if m == 0:
            self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
            return
        e = residual(z, self.measure(self.x, landmarks))
        H = self.measure_jacobian(self.x, landmarks)
        S = H @ self.P @ H.T + np.kron(np.eye(m), self.R)
        accepted = mahalanobis2(e, blocks(S, m)) <= self.gate
        self.rejected += int(m - accepted.sum())
        self.updates += int(accepted.sum())
        rows = flat_indices(accepted)
        if len(rows) == 0:
            self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
            return
        H, S, y = H[rows], S[np.ix_(rows, rows)], e.ravel()[rows]
        K = cho_solve(cho_factor(S), H @ self.P).T
        self.x = self.x + K @ y
        self.x[2] = float(wrap_angle(self.x[2]))
        I_KH = np.eye(3) - K @ H
        R_a = np.kron(np.eye(len(rows) // 2), self.R)
        self.P = sound_covariance(I_KH @ self.P @ I_KH.T + K @ R_a @ K.T)  # Joseph form
        self.innovation, self.innovation_cov = y, S
