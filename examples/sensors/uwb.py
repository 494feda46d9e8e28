"""UWB ranging to fixed anchors: a sensor a user might add, and an estimator that uses it.

The robot carries an ultra-wideband tag on its axle, 5 cm above the floor. A few times a
second it ranges to every anchor within reach, anchors fixed high on the walls: the distance in
3-D, plus Gaussian noise, and, when a wall or an obstacle stands between tag and anchor (the
signal goes through or around it: non-line-of-sight), a positive bias and more noise. Ray casts
on the run's PyBullet client decide the line of sight; the landmark poles, 2 cm thin, are too
thin to matter to a radio and are let through. Typical figures for a DW1000-class radio: about
5 cm of noise in line of sight, tens of centimetres of excess range through an obstacle.

- :class:`UwbRanging` is the sensor (``[[sensors]] class = "uwb:UwbRanging"``); its
  measurement is one range per anchor heard, with :data:`UWB_RANGE`, the model that predicts
  it. The shipped EKF, UKF and adaptive UKFs update on it without a change, as on the lidar.
- :class:`UwbOnly` is an estimator that uses nothing but it: an EKF on the wheel odometry and
  the UWB ranges, deaf to the lidar (``[estimators.uwb_only] class = "uwb:UwbOnly"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from testbed.plugins import (
    Array,
    EstimatorBase,
    EstimatorSetup,
    Measurement,
    MeasurementModel,
    Reading,
    SensorSetup,
    param,
    pybullet,
)

TAG_HEIGHT_M = 0.05  # [m] the tag above the floor, on the axle

# -- the measurement model: a range from the tag to each anchor ---------------------------------


def ranges(x: Array, anchors: Array) -> Array:
    """The distance [m] from the tag on pose(s) ``x`` (3,) or (k, 3) to each anchor, given as
    (m, 3) rows ``[x, y, height above the tag]``: (..., m, 1)."""
    a = np.asarray(anchors, dtype=float).reshape(-1, 3)
    d = a[:, :2] - np.asarray(x)[..., None, :2]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2 + a[:, 2] ** 2)[..., None]


def ranges_jacobian(x: Array, anchors: Array) -> Array:
    """d ranges / d x at one pose: (m, 3)."""
    a = np.asarray(anchors, dtype=float).reshape(-1, 3)
    d = a[:, :2] - x[:2]
    r = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + a[:, 2] ** 2)
    return np.column_stack([-d[:, 0] / r, -d[:, 1] / r, np.zeros(len(d))])


def difference(a: Array, b: Array) -> Array:
    return np.asarray(a, dtype=float) - b


def weighted_mean(Z: Array, weights: Array) -> Array:
    return np.tensordot(weights, Z, axes=1)


UWB_RANGE = MeasurementModel("uwb_range", 1, ranges, ranges_jacobian, difference,
                             weighted_mean)


# -- the sensor ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class UwbParams:
    anchors: tuple[tuple[float, float], ...] = param(
        ((0.05, 0.05), (3.95, 0.05), (3.95, 3.95), (0.05, 3.95)),
        doc="[m] where the anchors stand (paper_room's corners)")
    anchor_height_m: float = param(2.0, positive=True, maximum=100.0,
                                   doc="[m] the anchors' height above the floor")
    rate_hz: float = param(10.0, positive=True, maximum=1000.0,
                           doc="ranging rounds a second; must divide the control rate")
    sigma_m: float = param(0.05, positive=True, maximum=10.0,
                           doc="[m] the range noise in line of sight")
    max_range_m: float = param(30.0, positive=True, maximum=1e4,
                               doc="[m] anchors farther than this are not heard")
    nlos_bias_m: float = param(0.3, minimum=0.0, maximum=10.0,
                               doc="[m] the excess range through an obstacle")
    nlos_sigma_m: float = param(0.15, minimum=0.0, maximum=10.0,
                                doc="[m] and the extra noise it brings")

    def __post_init__(self) -> None:
        if not self.anchors:
            raise ValueError("anchors: give at least one")


class UwbRanging:
    """A UWB tag on the robot, ranging to fixed anchors every ``period`` control ticks."""

    def __init__(self, setup: SensorSetup, params: UwbParams) -> None:
        control_hz = setup.scenario.rates.control_hz
        ticks = control_hz / params.rate_hz
        if abs(ticks - round(ticks)) > 1e-9:
            raise ValueError(f"rate_hz: {params.rate_hz:g} must divide the control rate "
                             f"({control_hz} Hz)")
        self.name = setup.name
        self.period = round(ticks)
        self.params = params
        self.client = setup.client
        self.robot = setup.robot
        self.rng = setup.rng
        self.obstacles = frozenset(setup.scene.obstacles)  # walls, boxes, pillars: not poles
        self.anchors = np.array(params.anchors, dtype=float)
        rise = params.anchor_height_m - TAG_HEIGHT_M
        self.args = np.column_stack([self.anchors, np.full(len(self.anchors), rise)])
        self.R = np.array([[params.sigma_m**2]])
        self.blocked_share = 0.0  # of the ranges so far, those through an obstacle
        self._ranges = 0
        self._blocked = 0

    @property
    def noise(self) -> dict[str, Array]:
        """What the estimators are told of each range: the line-of-sight noise."""
        return {UWB_RANGE.name: self.R}

    def read(self, t: float) -> Reading:
        pose = self.robot.pose()  # the truth: this is the sensor that measures it
        true = ranges(pose, self.args)[:, 0]
        heard = np.flatnonzero(true <= self.params.max_range_m)
        tag = [pose[0], pose[1], TAG_HEIGHT_M]
        ends = [[x, y, self.params.anchor_height_m] for x, y in self.anchors[heard]]
        hits = pybullet().rayTestBatch([tag] * len(heard), ends, physicsClientId=self.client)
        blocked = np.array([hit[0] in self.obstacles for hit in hits], dtype=bool)
        noise = self.rng.standard_normal(len(heard))  # one draw a range, whatever happens
        sigma = np.where(blocked, np.hypot(self.params.sigma_m, self.params.nlos_sigma_m),
                         self.params.sigma_m)
        z = true[heard] + np.where(blocked, self.params.nlos_bias_m, 0.0) + sigma * noise
        self._ranges += len(heard)
        self._blocked += int(blocked.sum())
        self.blocked_share = self._blocked / max(self._ranges, 1)
        measurement = Measurement(UWB_RANGE, z[:, None], self.args[heard], self.R,
                                  heard.astype(np.int64), t)
        return Reading(self.name, t, measurement=measurement, raw=blocked)


# -- an estimator that uses it ------------------------------------------------------------------


class UwbOnly(EstimatorBase):
    """An EKF on the wheel odometry and the UWB ranges alone; it ignores every other sensor.
    Each range is gated on its own (the run's ``gate_probability``): a range through an
    obstacle, biased long, is turned away when it disagrees with the estimate."""

    colour = (40, 200, 220)

    def __init__(self, setup: EstimatorSetup) -> None:
        super().__init__(setup.x0, setup.P0)
        self.setup = setup
        p = setup.gate_probability
        self.gate = np.inf if p is None else float(chi2.ppf(p, 1))

    def predict(self, u: Array) -> None:
        s = self.setup
        F, _ = s.motion_jacobians(self.x, u, s.wheel_base)
        self.P = F @ self.P @ F.T + s.process_cov(self.x, u, self.u_previous)
        self.remember_input(u)
        self.x = s.motion(self.x, u, s.wheel_base)

    def update(self, measurement: Measurement) -> None:
        self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
        if measurement.model.name != UWB_RANGE.name or len(measurement) == 0:
            return  # not a UWB reading: this filter does not use it
        model = measurement.model
        y = model.residual(measurement.z, model.h(self.x, measurement.args)).ravel()
        H = model.jacobian(self.x, measurement.args)
        r = float(measurement.R[0, 0])
        kept = y**2 / (np.einsum("ij,jk,ik->i", H, self.P, H) + r) <= self.gate
        self.rejected += int((~kept).sum())
        if not kept.any():
            return
        y, H = y[kept], H[kept]
        R = r * np.eye(len(y))
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ y
        self.x[2] = (self.x[2] + np.pi) % (2 * np.pi) - np.pi
        I_KH = np.eye(3) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric
        self.P = 0.5 * (self.P + self.P.T)
        self.innovation, self.innovation_cov = y, S
        self.updates += len(y)
