"""The filters' plain-float kernels compute what the generic numpy code computes.

One run of a short scenario records the sensor stream; every shipped estimator then replays it
twice, once with its kernels and once with the generic code (``fused = False``), and the
estimates and covariances must agree to 1e-12 at every tick. Both process noise models are
replayed, the per-friction one on a floor of two frictions.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed.config.types import DEFAULT_PROCESS_NOISE, ProcessNoiseConfig
from testbed.loop.estimation import build_estimators
from testbed.loop.run import run_scenario
from testbed.models import wrap_angle
from testbed.scenario.loading import load_scenario
from testbed.sensors.lidar import lidar_noise

from .conftest import DATA

TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def recorded():
    scenario = load_scenario(DATA / "short.toml")
    result = run_scenario(scenario, seed=3)
    scans = {round(r.t * scenario.rates.control_hz): r.measurement
             for r in result.readings["lidar"]}
    stream = [(u, scans.get(k)) for k, u in enumerate(result.encoders)]
    assert sum(m is not None and len(m) > 0 for _, m in stream) > 10
    return scenario, result, stream


def replay(estimators, stream):
    rows = {name: [] for name in estimators}
    for k, (u, measurement) in enumerate(stream):
        for name, estimator in estimators.items():
            if k > 0:
                estimator.predict(u)
            if measurement is not None:
                estimator.update(measurement)
            rows[name].append((estimator.x.copy(), estimator.P.copy()))
    return rows


def two_floors(x: float, y: float) -> float:
    return 0.4 if x > 0.5 else 1.0


@pytest.mark.parametrize("noise", [
    DEFAULT_PROCESS_NOISE,
    ProcessNoiseConfig("wheel", sigma_v=0.0, sigma_gamma=0.0, wheel_k=3e-3, wheel_floor=2e-5,
                       wheel_c=0.3, wheel_common=2e-3, per_friction=True),
], ids=["speed_turn", "wheel_per_friction"])
def test_kernels_agree_with_the_numpy_code(recorded, noise):
    scenario, result, stream = recorded
    config = dataclasses.replace(scenario.estimators, process_noise=noise, run=tuple(
        spec for spec in scenario.estimators.run if spec.name != "amcl"))  # the Kalman ones
    x0 = result.estimates[config.in_loop][0]

    def build(fused: bool):
        estimators = build_estimators(config, x0, result.summary.robot.nominal.wheel_base_m,
                                      1.0 / scenario.rates.control_hz,
                                      {"range_bearing": lidar_noise(scenario)}, 0, scenario.path,
                                      two_floors)
        for estimator in estimators.values():
            assert estimator.fused
            estimator.fused = fused
        return estimators

    fast, reference = replay(build(True), stream), replay(build(False), stream)
    assert set(fast) == {"odometry", "ekf", "ukf", "faukf", "aukf"}
    for name, rows in reference.items():
        for k, ((x, P), (x_fast, P_fast)) in enumerate(zip(rows, fast[name], strict=True)):
            difference = x_fast - x
            difference[2] = wrap_angle(difference[2])
            assert np.abs(difference).max() <= TOLERANCE, (name, k)
            assert np.abs(P_fast - P).max() <= TOLERANCE, (name, k)
