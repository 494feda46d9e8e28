"""The filter code, judged on a stream whose noise is drawn from exactly the filters' own models:
every shipped estimator must then be consistent (ANEES inside its 95% interval on the steps), so
an inconsistency on the physics is the physics' or the noise models', never the code's.

50 Monte Carlo runs of a robot weaving among poles: the wheel distances the filters get carry
Gaussian noise of exactly the process model's input covariance, the range-bearing observations
noise of exactly R, and each run's filters start at a draw from P0 around the true start.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed import models
from testbed.config.registry import DEFAULT_ESTIMATORS
from testbed.config.types import ProcessNoiseConfig
from testbed.evaluation.metrics import nees
from testbed.experiments.sweep import anees_test
from testbed.loop.estimation import build_estimators, initial_estimate, input_noise
from testbed.scenario.loading import find_scenario, load_scenario

from .test_estimators import DT, L, landmark_measurement

# every shipped estimator but AMCL, which weighs scans, not landmarks (its own stream:
# tests/test_amcl.py)
LANDMARK_FILTERS = tuple(name for name in DEFAULT_ESTIMATORS if name != "amcl")
RUNS = 50
STEPS = 600  # 12 s at 50 Hz
SCAN_EVERY = 10  # 5 Hz
POLES = np.array([[x, y] for x in np.arange(-0.2, 2.6, 0.4) for y in (-0.35, 0.35)])
R = np.diag([0.01**2, np.radians(0.5) ** 2])
# per-wheel noise growing with the distance and the change of increment (the calibrated model)
PROCESS_NOISE = ProcessNoiseConfig("wheel", 0.05, 0.001, wheel_k=3e-4, wheel_floor=3e-5,
                                   wheel_c=0.3)


def _run(seed: int) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """One run: per estimator, the truth, its estimates and covariances at every step."""
    scenario = load_scenario(find_scenario("paper"))
    config = dataclasses.replace(scenario.estimators, process_noise=PROCESS_NOISE,
                                 run=tuple(s for s in scenario.estimators.run
                                           if s.name in LANDMARK_FILTERS))
    rng = np.random.default_rng(seed)
    truth = np.array([0.0, 0.0, 0.0])
    P0 = np.diag(np.square(config.initial_sigma))
    x0 = rng.multivariate_normal(truth, P0)
    estimators = build_estimators(config, x0, L, DT, {models.RANGE_BEARING.name: R}, seed,
                                  scenario.path)
    noise = input_noise(config.process_noise, L, DT)
    rows: dict[str, list] = {name: [] for name in estimators}
    truths = []
    u_previous = np.zeros(2)
    for k in range(STEPS):
        turn = 1.2 * np.sin(0.01 * k)
        launch = min(1.0, (k + 1) / 25)  # from rest, as a robot starts: half a second
        u = launch * np.array([0.012 - turn * L / 2 * DT, 0.012 + turn * L / 2 * DT])
        truth = models.motion(truth, u, L)
        cov = noise.input_covariance(u, u_previous, 1.0)
        measured = u + rng.multivariate_normal(np.zeros(2), cov)
        u_previous = u
        for e in estimators.values():
            e.predict(measured)
        if k % SCAN_EVERY == 0:
            near = POLES[np.linalg.norm(POLES - truth[:2], axis=1) < 0.6]
            z = models.measure(truth, near) + rng.multivariate_normal(np.zeros(2), R, len(near))
            for e in estimators.values():
                e.update(landmark_measurement(z, near, R))
        truths.append(truth.copy())
        for name, e in estimators.items():
            rows[name].append((np.array(e.x), np.array(e.P)))
    t = np.array(truths)
    return {name: (t, np.array([x for x, _ in r]), np.array([P for _, P in r]))
            for name, r in rows.items()}


@pytest.fixture(scope="module")
def runs():
    return [_run(seed) for seed in range(RUNS)]


ADAPTIVE = ("faukf", "aukf")  # they move R, so on a stream that never calls for it their
# per-step NEES wanders more than a fixed filter's: held to the mean, not to the share of steps


@pytest.mark.parametrize("name", LANDMARK_FILTERS)
@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.slow
def test_every_filter_is_consistent_on_a_stream_drawn_from_its_own_models(runs, name, dims):
    """The ANEES (the NEES averaged over the 50 runs, then over the steps) inside the two-sided
    95% interval of 50 runs; for the filters with a fixed R, also on 90% of the steps."""
    per_run = [nees(*run[name], dims) for run in runs]
    verdict = anees_test(per_run, dims)
    assert verdict["low"] < verdict["anees"] < verdict["high"], (name, dims, verdict["anees"])
    if name not in ADAPTIVE:
        assert verdict["consistent"], (name, dims, verdict["in_bounds"])



def test_a_run_s_estimators_start_at_one_draw_from_p0_around_the_true_start():
    config = load_scenario(find_scenario("paper")).estimators
    start = np.array([0.4, 0.4, 0.0])
    draws = np.array([initial_estimate(config, start, seed) for seed in range(400)])
    sigma = np.asarray(config.initial_sigma)
    np.testing.assert_allclose(draws.mean(axis=0), start, atol=3 * sigma.max() / 20)
    np.testing.assert_allclose(draws.std(axis=0), sigma, rtol=0.1)
    np.testing.assert_array_equal(initial_estimate(config, start, 7),
                                  initial_estimate(config, start, 7))
