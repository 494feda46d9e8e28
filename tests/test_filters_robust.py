"""Every estimator stays finite and sound through blackouts and outliers, and on the paper
scenario the filters beat dead reckoning with errors the size their covariance claims."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed import models
from testbed.loop.estimation import build_estimators
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sensors.lidar import lidar_noise

from .conftest import shipped_run
from .test_estimators import DT, LANDMARKS, L, landmark_measurement


def paper_estimators(x0: np.ndarray) -> dict:
    """The paper scenario's estimators on landmarks, as a run builds them, outside a run (AMCL,
    which weighs scans, ignores landmarks: tests/test_amcl.py)."""
    scenario = load_scenario(find_scenario("paper"))
    config = dataclasses.replace(scenario.estimators, run=tuple(
        spec for spec in scenario.estimators.run if spec.name != "amcl"))
    return build_estimators(config, x0, L, DT,
                            {models.RANGE_BEARING.name: lidar_noise(scenario)}, 0, scenario.path)


def test_every_estimator_survives_blackouts_and_outliers():
    x = np.array([0.0, 0.0, 0.0])
    named = paper_estimators(x)
    assert list(named) == ["odometry", "ekf", "ukf", "faukf", "aukf"]
    estimators = list(named.values())
    R = lidar_noise(load_scenario(find_scenario("paper")))
    rng = np.random.default_rng(5)
    outliers = 0
    for k in range(15000):  # 300 s at 50 Hz
        turn = 2.0 * np.sin(0.002 * k)
        u = np.array([0.01 - turn * L / 2 * DT, 0.01 + turn * L / 2 * DT])
        x = models.motion(x, u, L)
        u_measured = u * (1 + rng.normal(0, 0.0015, 2))  # slip of about the size Q expects
        for e in estimators:
            e.predict(u_measured)
        blackout = (k // 1000) % 3 == 1  # 20 s of every 60 without a landmark
        if k % 10 == 0:
            if blackout:
                z, at = np.zeros((0, 2)), np.zeros((0, 2))
            else:
                near = np.argsort(np.linalg.norm(LANDMARKS - x[:2], axis=1))[:3]
                at = LANDMARKS[near]
                z = models.measure(x, at) + rng.normal(0, [0.05, 0.001], (3, 2))
                if rng.random() < 0.1:  # a wild reading: a reflection, a person walking by
                    z[0] += [rng.uniform(0.5, 2.0), rng.uniform(-3.0, 3.0)]
                    outliers += 1
            for e in estimators:
                e.update(landmark_measurement(z, at, R))
        if k % 100 == 0:
            for e in estimators:
                assert np.all(np.isfinite(e.x)) and np.all(np.isfinite(e.P)), e.name
                assert np.allclose(e.P, e.P.T), e.name
                assert np.all(np.linalg.eigvalsh(e.P) > 0)
                assert -np.pi < e.x[2] <= np.pi
    assert outliers > 50
    for name, e in list(named.items())[1:]:
        assert e.rejected >= outliers // 2, name
        assert e.updates > 2500, name  # of 3000 observations, a tenth of the scans wild
    for name in ("faukf", "aukf"):  # the adapted R stays a covariance
        adapted = named[name].R
        assert np.all(np.isfinite(adapted)) and np.all(np.linalg.eigvalsh(adapted) > 0), name


def test_updates_with_no_landmarks_change_nothing():
    for e in paper_estimators(np.array([1.0, 2.0, 0.5])).values():
        x, P = e.x.copy(), e.P.copy()
        e.update(landmark_measurement(np.zeros((0, 2)), np.zeros((0, 2)), np.eye(2)))
        np.testing.assert_array_equal(e.x, x)
        np.testing.assert_array_equal(e.P, P)
        assert e.innovation.shape == (0,)


@pytest.fixture(params=[0, pytest.param(1, marks=pytest.mark.slow)])
def paper_run(request):
    return shipped_run("paper", request.param)


def test_filters_beat_dead_reckoning_on_the_paper_scenario(paper_run):
    s = paper_run.summary
    assert s.goal_reached and s.collisions == 0 and s.estimator_in_loop == "faukf"
    odometry = s.estimators["odometry"].rmse_pos
    for name in ("ekf", "ukf", "faukf", "aukf"):
        e = s.estimators[name]
        assert e.rmse_pos < 0.5 * odometry, name
        assert e.updates > 20, name


def test_errors_are_the_size_the_covariances_claim(paper_run):
    for name, e in paper_run.summary.estimators.items():
        for key, value in dataclasses.asdict(e).items():
            if isinstance(value, float):
                assert np.isfinite(value), (name, key)
        # mean NEES of the position is 2 for a consistent estimator, of the pose 3: errors
        # the size of the covariance within a factor of three (in NEES) for the filters, and
        # loosely for dead reckoning, whose Q is set for the filters' short horizons between
        # scans and so overstates its slow drift. The pose's NEES is let up to five times its
        # expected 3: the filters know only the nominal robot, and its wheel-base error turns
        # the heading on every turn by more than Q allows (until it is calibrated)
        low, high = (0.02, 20) if name == "odometry" else (2 / 3, 6)
        assert low < e.nees_mean < high, name
        assert 1.5 * low < e.nees3_mean < (1.5 * high if name == "odometry" else 15), name
