"""Dead reckoning: the midpoint motion model integrated alone (the worst baseline), with its
covariance carried along as an EKF's would be."""

from __future__ import annotations

from testbed.core import palette
from testbed.estimators import kernels
from testbed.estimators.base import EstimatorBase
from testbed.estimators.common import (
    Array,
    InputProcessCovariance,
    MotionJacobians,
    MotionModel,
    ProcessCovariance,
    sound_covariance,
)
from testbed.models import Measurement


class Odometry(EstimatorBase):
    """Integrates wheel encoder increments; measurements are ignored."""

    colour = palette.ODOMETRY

    def __init__(self, x0: Array, P0: Array, wheel_base: float, motion: MotionModel,
                 jacobians: MotionJacobians, process_cov: ProcessCovariance) -> None:
        super().__init__(x0, P0)
        self.wheel_base = wheel_base
        self.motion = motion
        self.jacobians = jacobians
        self.process_cov = process_cov
        # the plain-float kernel for the shipped models; False: the generic numpy code
        self.fused = kernels.fused(motion, process_cov, jacobians)

    def predict(self, u: Array) -> None:
        if self.fused and isinstance(self.process_cov, InputProcessCovariance):
            self.x, self.P = kernels.midpoint_predict(self.x, self.P, u, self.u_previous,
                                                      self.wheel_base, self.process_cov)
            self.remember_input(u)
            return
        F, _ = self.jacobians(self.x, u, self.wheel_base)
        Q = self.process_cov(self.x, u, self.u_previous)
        self.remember_input(u)
        self.x = self.motion(self.x, u, self.wheel_base)
        self.P = sound_covariance(F @ self.P @ F.T + Q)

    def update(self, measurement: Measurement) -> None:
        """Dead reckoning uses no measurements."""
