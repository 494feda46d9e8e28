"""The filters against references whose answers are known: filterpy's UKF, the linear Kalman
filter, finite differences, and the unscented transform's own identities."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from testbed import models
from testbed.estimators.common import SpeedTurnNoise, process_covariance
from testbed.estimators.ekf import EKF
from testbed.estimators.ukf import UKF, SigmaPoints, state_mean
from testbed.models import (
    RANGE_BEARING,
    Measurement,
    MeasurementModel,
    range_bearing_mean,
    range_bearing_residual,
)

L = 0.05  # [m] wheel base
DT = 0.02  # [s]
LANDMARKS = np.array([[0.5, 0.3], [0.9, -0.2], [1.4, 0.4], [0.2, -0.4], [1.8, -0.1]])


def landmark_measurement(z: np.ndarray, at: np.ndarray, R: np.ndarray) -> Measurement:
    """Range-bearing observations ``z`` of the landmarks at ``at``, as the lidar hands them."""
    return Measurement(RANGE_BEARING, z, at, R, np.arange(len(z)), 0.0)


def _stream(rng: np.random.Generator, steps: int):
    """Wheel increments and (noisy) observations of a robot weaving forward."""
    x = np.array([0.0, 0.0, 0.1])
    for k in range(steps):
        turn = 0.4 * math.sin(0.05 * k)
        u = np.array([0.015 - turn * L / 2 * DT, 0.015 + turn * L / 2 * DT]) * (1 + 0.01 * k % 3)
        x = models.motion(x, u, L)
        seen = rng.choice(len(LANDMARKS), size=1 + k % 3, replace=False)
        z = models.measure(x, LANDMARKS[seen]) + rng.normal(0, [0.02, 0.01], (len(seen), 2))
        yield u + rng.normal(0, 1e-4, 2), z, LANDMARKS[seen]


@pytest.mark.parametrize("alpha, beta, kappa", [(1.0, 2.0, 0.0), (0.5, 2.0, 0.0),
                                               (0.8, 0.0, 1.0)])
def test_ukf_agrees_with_filterpy(alpha, beta, kappa):
    q = process_covariance(SpeedTurnNoise(0.05, math.radians(0.5), DT, L),
                           models.motion_jacobians, L)
    R = np.diag([0.02**2, 0.01**2])
    x0, P0 = np.array([0.0, 0.0, 0.1]), np.diag([1e-4, 1e-4, 1e-3])
    ours = UKF(x0, P0, L, models.motion, q, SigmaPoints(3, alpha, beta, kappa),
               gate_probability=None)

    def x_residual(a, b):
        d = a - b
        d[2] = models.wrap_angle(d[2])
        return d

    def z_mean(sigmas, weights):
        return range_bearing_mean(sigmas.reshape(len(sigmas), -1, 2), weights).ravel()

    def z_residual(a, b):
        return range_bearing_residual(a.reshape(-1, 2), b.reshape(-1, 2)).ravel()

    theirs = UnscentedKalmanFilter(
        dim_x=3, dim_z=2, dt=DT, fx=lambda x, dt, u: models.motion(x, u, L),
        hx=lambda x, at: models.measure(x, at).ravel(),
        points=MerweScaledSigmaPoints(3, alpha, beta, kappa, subtract=x_residual),
        x_mean_fn=state_mean, z_mean_fn=z_mean, residual_x=x_residual, residual_z=z_residual)
    theirs.x, theirs.P = x0.copy(), P0.copy()
    rng = np.random.default_rng(7)
    for u, z, at in _stream(rng, 60):
        theirs.Q = q(theirs.x, u, u)  # speed_turn noise has no memory of the input before
        theirs.predict(u=u)
        ours.predict(u)
        theirs.update(z.ravel(), R=np.kron(np.eye(len(z)), R), at=at)
        ours.update(landmark_measurement(z, at, R))
        np.testing.assert_allclose(ours.x, theirs.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.P, theirs.P, rtol=1e-9, atol=1e-15)
    assert ours.updates == sum(1 + k % 3 for k in range(60))


# a linear system, and a sensor model of our own: one "item", a direct linear measurement
A = np.array([[1.0, 0.02, 0.0], [0.0, 1.0, 0.01], [0.01, 0.0, 0.98]])
B = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, -0.5]])
H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5]])
Q = np.diag([1e-4, 2e-4, 5e-5])
LINEAR_SENSOR = MeasurementModel(
    "linear", 2, h=lambda x, _: (x @ H.T)[..., None, :], jacobian=lambda x, _: H,
    residual=lambda a, b: a - b, mean=lambda Z, w: np.tensordot(w, Z, axes=1))


def _linear_filter(kind: str, x0: np.ndarray, P0: np.ndarray):
    if kind == "ukf":
        return UKF(x0, P0, L, lambda x, u, _: x @ A.T + B @ u, lambda x, u, _u: Q,
                   SigmaPoints(3, 0.7, 2.0, 0.0), gate_probability=None,
                   x_mean=lambda X, w: w @ X, x_residual=lambda a, b: a - b)
    return EKF(x0, P0, L, lambda x, u, _: A @ x + B @ u, lambda x, u, _: (A, B), lambda x, u, _u: Q,
               gate_probability=None)  # its Jacobians are the system's matrices


@pytest.mark.parametrize("kind", ["ukf", "ekf"])
def test_the_filters_equal_the_kalman_filter_on_a_linear_model(kind):
    R = np.diag([0.01, 0.02])
    x0, P0 = np.array([0.3, -0.2, 0.1]), np.diag([0.05, 0.04, 0.03])
    ours = _linear_filter(kind, x0, P0)
    x, P = x0.copy(), P0.copy()
    rng = np.random.default_rng(3)
    for _ in range(40):
        u = rng.normal(0, 0.1, 2)
        z = rng.normal(0, 1.0, (1, 2))
        ours.predict(u)
        x, P = A @ x + B @ u, A @ P @ A.T + Q
        ours.update(Measurement(LINEAR_SENSOR, z, np.zeros((1, 0)), R, np.zeros(1, int), 0.0))
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x, P = x + K @ (z[0] - H @ x), P - K @ S @ K.T
        np.testing.assert_allclose(ours.x, x, atol=1e-10)
        np.testing.assert_allclose(ours.P, P, atol=1e-12)
    assert ours.updates == 40 and ours.rejected == 0


def _numeric_jacobian(f, at, eps=1e-6):
    columns = []
    for i in range(len(at)):
        step = np.zeros(len(at))
        step[i] = eps
        columns.append((f(at + step) - f(at - step)) / (2 * eps))
    return np.stack(columns, axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_ekf_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    x = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)])
    u = rng.uniform(-0.03, 0.03, 2)
    F, G = models.motion_jacobians(x, u, L)
    np.testing.assert_allclose(F, _numeric_jacobian(lambda s: models.motion(s, u, L), x),
                               atol=1e-7)
    np.testing.assert_allclose(G, _numeric_jacobian(lambda v: models.motion(x, v, L), u),
                               atol=1e-7)
    H = models.measure_jacobian(x, LANDMARKS)
    numeric = _numeric_jacobian(lambda s: models.measure(s, LANDMARKS).ravel(), x)
    np.testing.assert_allclose(H, numeric, atol=1e-6)


@pytest.mark.parametrize("alpha, beta, kappa", [(1.0, 2.0, 0.0), (0.3, 2.0, 0.0),
                                               (1e-2, 2.0, 1.0), (1.2, 0.0, 3.0)])
def test_sigma_points_weights_sum_to_one_and_reproduce_mean_and_covariance(alpha, beta, kappa):
    sigma = SigmaPoints(3, alpha, beta, kappa)
    assert sigma.Wm.sum() == pytest.approx(1.0, abs=1e-9)  # centre weights reach -1e4
    assert sigma.Wc.sum() == pytest.approx(2.0 - alpha**2 + beta, abs=1e-9)
    x = np.array([0.4, -1.2, 0.3])
    M = np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.05], [0.02, 0.0, 0.1]])
    P = M @ M.T + 1e-3 * np.eye(3)
    X = sigma.points(x, P)
    assert X.shape == (7, 3)
    np.testing.assert_allclose(sigma.Wm @ X, x, atol=1e-12)
    d = X - x
    np.testing.assert_allclose((d.T * sigma.Wc) @ d, P, rtol=1e-9, atol=1e-12)


def test_paper_sigma_point_scheme_is_alpha_a_kappa_zero():
    a = 1.3
    sigma = SigmaPoints(3, a, 0.0, 0.0)
    assert sigma.Wm[0] == pytest.approx(1 - 1 / a**2)
    np.testing.assert_allclose(sigma.Wm[1:], 1 / (2 * 3 * a**2))


def test_circular_mean_across_the_wrap():
    mean = models.circular_mean(np.array([math.pi - 0.1, -math.pi + 0.1]), np.array([0.5, 0.5]))
    assert abs(float(models.wrap_angle(mean - math.pi))) < 1e-12
    weighted = models.circular_mean(np.array([0.0, 0.2]), np.array([0.75, 0.25]))
    assert float(weighted) == pytest.approx(math.atan2(0.25 * math.sin(0.2),
                                                       0.75 + 0.25 * math.cos(0.2)))
