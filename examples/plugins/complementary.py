"""A complementary filter: an estimator a user might write, run beside ours by name.

Dead reckoning between scans; at each scan, every landmark observation gives a fix of the
pose (the heading from the bearings' residuals, the position from the landmark's known place
back along the measured ray), and a fixed share of the fix is blended in. Its covariance is
that of a fixed-gain update, ``P <- (I - K) P (I - K)^T + K R_fix K^T``, so its NEES means
what it means for the Kalman filters.

The scenario names it ``[estimators.complementary] class = "complementary:ComplementaryFilter"``
and fills :class:`ComplementaryParams` from the rest of that table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.plugins import Array, EstimatorBase, EstimatorSetup, Measurement, param, wrap_angle


@dataclass(frozen=True)
class ComplementaryParams:
    position_gain: float = param(0.05, positive=True, maximum=1.0,
                                 doc="share of a scan's position fix blended in")
    heading_gain: float = param(0.2, positive=True, maximum=1.0,
                                doc="share of a scan's heading fix blended in")
    gate_m: float = param(0.1, positive=True,
                          doc="a fix farther than this from the estimate is ignored [m]")


class ComplementaryFilter(EstimatorBase):
    """Dead reckoning, pulled towards the pose each scan's landmarks imply."""

    colour = (255, 150, 40)

    def __init__(self, setup: EstimatorSetup, params: ComplementaryParams) -> None:
        super().__init__(setup.x0, setup.P0)
        self.setup = setup
        self.params = params
        self.offset = float("nan")  # [m] the last fix's distance from the estimate

    def predict(self, u: Array) -> None:
        s = self.setup
        F, _ = s.motion_jacobians(self.x, u, s.wheel_base)
        self.P = F @ self.P @ F.T + s.process_cov(self.x, u, self.u_previous)
        self.remember_input(u)
        self.x = s.motion(self.x, u, s.wheel_base)

    def update(self, measurement: Measurement) -> None:
        if measurement.model.name != "range_bearing" or len(measurement) == 0:
            return  # a sensor this filter does not use
        m, R = len(measurement), measurement.R
        ranges, bearings = measurement.z[:, 0], measurement.z[:, 1]
        predicted = measurement.model.h(self.x, measurement.args)
        # with the position right, a heading error shows as the same offset in every bearing
        heading = self.x[2] + float(np.mean(wrap_angle(predicted[:, 1] - bearings)))
        along = heading + bearings
        fixes = measurement.args - ranges[:, None] * np.column_stack([np.cos(along),
                                                                      np.sin(along)])
        fix = np.array([*fixes.mean(axis=0), heading])
        self.offset = float(np.hypot(*(fix[:2] - self.x[:2])))
        if self.offset > self.params.gate_m:
            self.rejected += m
            return
        k, k_theta = self.params.position_gain, self.params.heading_gain
        K = np.diag([k, k, k_theta])
        # the fix's own noise, averaged over the m landmarks: the heading's from the bearing
        # noise and the position's uncertainty seen from the landmark; the position's from a
        # range error along the ray and a heading and bearing error across it
        position_var = 0.5 * (self.P[0, 0] + self.P[1, 1])
        heading_var = float(np.mean(R[1, 1] + position_var / ranges**2)) / m
        across = float(np.mean(R[0, 0] + ranges**2 * (R[1, 1] + heading_var))) / m
        R_fix = np.diag([across, across, heading_var])
        step = fix - self.x
        step[2] = wrap_angle(step[2])
        self.x = self.x + K @ step
        self.x[2] = wrap_angle(self.x[2])
        I_K = np.eye(3) - K
        self.P = I_K @ self.P @ I_K.T + K @ R_fix @ K.T
        self.updates += m

    def diagnostics(self) -> dict[str, float]:
        return {"fix_offset_m": self.offset}
