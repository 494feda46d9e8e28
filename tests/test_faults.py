"""Faults, the watchdog and the relocalisation: each fault does what it says, a lost filter is
told from a consistent one, and the shipped ``faults`` scenario is survived by the in-loop
filter at seeds 0-4."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed import models
from testbed.config.types import WHEELS, Fault, WatchdogConfig
from testbed.evaluation.metrics import recovery_time
from testbed.evaluation.summary import RunSummary
from testbed.loop.run import run_scenario
from testbed.loop.watchdog import Relocaliser, Watchdog, best_prior_nis, compose
from testbed.models import RANGE_BEARING, Measurement
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sim.faults import kidnapped_pose, lidar_bias, spurious_returns, stalled_wheels

from .conftest import DATA, shipped_run

SEEDS = (0, 1, 2, 3, 4)


@pytest.fixture(scope="module")
def faults_runs():
    """The faults scenario at seed 0: the session's shipped run."""
    scenario = load_scenario(find_scenario("faults"))
    return scenario, {0: shipped_run("faults", 0)}


def test_the_faults_scenario_has_one_fault_of_each_kind():
    scenario = load_scenario(find_scenario("faults"))
    kinds = sorted(f.kind for f in scenario.faults)
    assert kinds == sorted({"lidar_blackout", "spurious_landmarks", "lidar_bias",
                            "encoder_freeze", "wheel_stall", "kidnap"})
    kidnap = next(f for f in scenario.faults if f.kind == "kidnap")
    assert kidnap.from_s == kidnap.to_s
    assert kidnap.offset[2] == pytest.approx(math.radians(45.0))  # degrees in the file


@pytest.mark.slow
def test_the_in_loop_filter_survives_every_fault_at_seeds_0_to_4():
    runs = {seed: shipped_run("faults", seed) for seed in SEEDS}
    # one pole brushed in the five runs at most: seed 1's, after a frozen encoder the watchdog
    # does not call lost (scenarios/faults.toml)
    assert sum(result.summary.collisions for result in runs.values()) <= 1
    for seed, result in runs.items():
        summary = result.summary
        assert summary.goal_reached, seed
        assert len(summary.faults) == 6
        for fault in summary.faults:
            assert fault.recovery_s[summary.estimator_in_loop] is not None, (seed, fault)
        assert summary.relocalisations, seed  # the kidnap at least was noticed
        assert summary.estimators["faukf"].rmse_pos < 0.1, seed


def test_the_filters_that_are_not_relocalised_stay_lost_and_say_so(faults_runs):
    _, runs = faults_runs
    for result in runs.values():
        for name in ("ekf", "ukf", "aukf"):
            row = result.summary.estimators[name]
            assert row.diverged and row.diverged_at_s is not None
        # the AUKF's moving R lets it find its way back on some seeds (6.5 cm at seed 0)
        for name in ("ekf", "ukf"):
            assert result.summary.estimators[name].final_error_m > 0.1


def test_each_fault_acts_on_the_run(faults_runs):
    scenario, runs = faults_runs
    result = runs[0]
    faults = {f.kind: f for f in scenario.faults}
    scans = result.scans
    blackout = faults["lidar_blackout"]
    dark = [s for s in scans if blackout.active(s.t)]
    assert dark and all(len(s.observations) == 0 and not s.scan.hit.any() for s in dark)
    spurious = faults["spurious_landmarks"]
    false = [s for s in scans if spurious.active(s.t) and s.spurious is not None]
    assert sum(int(s.spurious.sum()) for s in false) >= 2  # 3 Hz for 2 s
    assert all(s.spurious is None for s in scans if not spurious.active(s.t))
    for record in false:  # a false return names a landmark the scan did not see
        real = set(record.observations.ids[~record.spurious].tolist())
        assert not real & set(record.observations.ids[record.spurious].tolist())
    freeze = faults["encoder_freeze"]
    window = (result.times >= freeze.from_s + 0.02) & (result.times < freeze.to_s)
    assert np.all(result.encoders[window, freeze.wheel] == 0.0)
    assert np.all(np.abs(result.wheel_speeds[window, freeze.wheel]) > 0.01)  # still turning
    kidnap = faults["kidnap"]
    assert len(result.kidnaps) == 1
    k = int(np.searchsorted(result.times, kidnap.from_s))
    jump = result.truth[k + 1, :2] - result.truth[k, :2]
    assert jump == pytest.approx(np.array(kidnap.offset[:2]), abs=0.01)


def test_a_stalled_motor_lets_its_wheel_fall_behind_its_command_in_a_turn():
    """On a straight at steady speed a free wheel rolls along (nothing resists it); round the
    corner of the short route the stalled wheel no longer follows what it is told."""
    scenario = load_scenario(DATA / "short.toml")
    stalled = dataclasses.replace(scenario, faults=(Fault("wheel_stall", 0.5, 3.0, wheel=1),))

    def tracking_error(result) -> float:
        rows = (result.times >= 0.5) & (result.times < 3.0)
        return float(np.max(np.abs(result.wheel_commands[rows, 1]
                                   - result.wheel_speeds[rows, 1])))

    plain, faulty = tracking_error(run_scenario(scenario)), tracking_error(run_scenario(stalled))
    assert faulty > 0.1 and faulty > 3 * plain


def test_a_run_without_faults_is_the_run_it_always_was():
    """No fault, no relocalisation, nothing judged lost in the quiet paper scenario."""
    result = shipped_run("paper", 0)
    assert result.summary.faults == [] and result.summary.relocalisations == []
    assert not any(e.diverged for e in result.summary.estimators.values())


def test_the_results_json_reads_back_with_its_faults(faults_runs):
    _, runs = faults_runs
    summary = runs[0].summary
    again = RunSummary.from_json(summary.to_json())
    assert again == summary
    assert {f.wheel for f in again.faults} == {None, *WHEELS}


# -- the pieces ---------------------------------------------------------------------------


def test_false_returns_never_name_a_landmark_in_view_and_follow_the_rate():
    rng = np.random.default_rng(1)
    ids = np.arange(10)
    counts = []
    for _ in range(2000):
        chosen, ranges, bearings = spurious_returns(rng, 5.0, 0.2, math.pi / 2, 0.5, ids,
                                                    np.array([2, 3]))
        assert not set(chosen.tolist()) & {2, 3}
        assert np.all((ranges > 0) & (ranges <= 0.5))
        assert np.all(np.abs(bearings) <= math.pi / 4)
        counts.append(len(chosen))
    assert np.mean(counts) == pytest.approx(1.0, abs=0.08)  # 5 Hz x 0.2 s


def test_fault_helpers():
    stall = Fault("wheel_stall", 1.0, 2.0, wheel=1)
    assert stalled_wheels((stall,), 1.5) == (False, True)
    assert stalled_wheels((stall,), 2.0) == (False, False)  # the window is [from_s, to_s)
    bias = Fault("lidar_bias", 0.0, 1.0, range_bias=0.02, bearing_bias=0.01)
    assert lidar_bias((bias, bias), 0.5) == pytest.approx((0.04, 0.02))
    x, y, heading = kidnapped_pose((1.0, 2.0, 3.0), (0.1, -0.2, 0.5))
    assert (x, y) == pytest.approx((1.1, 1.8))
    assert heading == pytest.approx(3.5 - 2 * math.pi)


def test_recovery_time():
    times = np.arange(0.0, 10.0, 0.1)
    quiet = np.full(len(times), 0.005)
    assert recovery_time(times, quiet, 4.0, 5.0) == 0.0  # never left
    bumped = quiet.copy()
    bumped[(times >= 5.0) & (times < 6.0)] = 0.3
    assert recovery_time(times, bumped, 4.0, 5.0) == pytest.approx(1.0)
    flicker = bumped.copy()
    flicker[np.isclose(times, 6.5)] = 0.3  # back for half a second only: not yet recovered
    assert recovery_time(times, flicker, 4.0, 5.0) == pytest.approx(1.6)
    lost = bumped.copy()
    lost[times >= 5.0] = 0.3
    assert recovery_time(times, lost, 4.0, 5.0) is None
    late = bumped.copy()
    late[(times >= 5.0) & (times < 9.5)] = 0.3
    assert recovery_time(times, late, 4.0, 5.0) is None  # too little run left to tell
    # a recovery after the next fault began is that fault's: bumped is back at 6 s, held to 7
    assert recovery_time(times, bumped, 4.0, 5.0, until=7.05) == pytest.approx(1.0)
    assert recovery_time(times, bumped, 4.0, 5.0, until=6.8) is None  # not held before it
    assert recovery_time(times, quiet, 4.0, 5.0, until=5.0) is None  # nothing seen between


class _Innovations:
    """What the watchdog reads of an estimator."""

    def __init__(self, y, S) -> None:
        self.innovation, self.innovation_cov = np.asarray(y), np.asarray(S)


def test_the_watchdog_tells_a_diverged_filter_from_a_consistent_one():
    rng = np.random.default_rng(0)
    S = np.diag([0.05**2, 0.004**2])
    calm = Watchdog(WatchdogConfig())
    for k in range(300):  # consistent innovations: a false alarm once in 10^4 windows
        calm.observe(k * 0.2, _Innovations(rng.multivariate_normal(np.zeros(2), S), S), 1, 0)
    assert calm.diverged_at is None
    noisy = Watchdog(WatchdogConfig())  # twice the range noise it is told
    for k in range(50):
        y = rng.multivariate_normal(np.zeros(2), np.diag([0.1**2, 0.004**2]))
        noisy.observe(k * 0.2, _Innovations(y, S), 1, 0)
    assert noisy.diverged_at is not None
    gated = Watchdog(WatchdogConfig())  # its gate turning every observation away
    for k in range(3):
        gated.observe(k * 0.2, _Innovations(np.zeros(0), np.zeros((0, 0))), 1, 1)
    assert gated.diverged_at == pytest.approx(0.4)  # on the third: min_gated


def test_lost_means_no_observation_near_the_estimate_for_four_scans():
    watchdog = Watchdog(WatchdogConfig())
    rng = np.random.default_rng(3)
    # a five-fold burst of range noise: the best item's NIS per dof, 25 chi2(1) / 2 and so on
    burst = (25 * rng.chisquare(1, 10_000) + rng.chisquare(1, 10_000)) / 2
    assert not any(watchdog.judge_lost(float(v)) for v in burst)
    watchdog = Watchdog(WatchdogConfig())
    assert [watchdog.judge_lost(v) for v in (900.0, 400.0, 150.0, 200.0)] == [
        False, False, False, True]  # every one of four scans beyond 100
    assert watchdog.lost and not watchdog.judge_lost(1e6)  # once
    watchdog = Watchdog(WatchdogConfig())  # one scan of nothing but a chair's legs
    assert not any(watchdog.judge_lost(v) for v in (0.5, 0.1, 0.6, 525.0, 0.4, 900.0, 0.2))
    watchdog.reset()
    assert not watchdog.lost


class _Estimate:
    def __init__(self, x, P) -> None:
        self.x, self.P = np.asarray(x, dtype=float), np.asarray(P, dtype=float)


def test_the_best_prior_nis_ignores_the_gate_and_a_false_return():
    R = np.diag([0.05**2, math.radians(0.2)**2])
    landmarks = np.array([[0.3, 0.1], [0.3, -0.1]])
    truth = np.zeros(3)
    z = np.array([_sighting(truth, lm) for lm in landmarks])
    at_truth = _Estimate(truth, np.diag([1e-6, 1e-6, 1e-6]))
    both = Measurement(RANGE_BEARING, z, landmarks, R, np.arange(2), 0.0)
    assert best_prior_nis(at_truth, both) < 1e-9
    wrong_id = Measurement(RANGE_BEARING, z, landmarks[::-1].copy(), R, np.arange(2), 0.0)
    assert best_prior_nis(at_truth, wrong_id) > 100  # both rows claim the other landmark
    one_false = Measurement(RANGE_BEARING, z, np.array([landmarks[0], [0.9, 0.9]]), R,
                            np.arange(2), 0.0)
    assert best_prior_nis(at_truth, one_false) < 1e-9
    kidnapped = _Estimate([0.0, 0.0, math.radians(20.0)], np.diag([1e-6, 1e-6, 1e-4]))
    assert best_prior_nis(kidnapped, both) > 100


def _sighting(pose, landmark):
    return models.measure(np.asarray(pose), np.asarray(landmark)[None])[0]


def test_the_relocaliser_finds_the_pose_from_a_turn_on_the_spot():
    truth = np.array([1.0, 2.0, 0.3])
    landmarks = np.array([[1.3, 2.1], [1.1, 2.4], [0.7, 2.2]])
    R = np.diag([0.01**2, math.radians(0.2)**2])
    relocaliser = Relocaliser(0.05, R, 0.999, min_observations=6)
    relocaliser.begin(0.0)
    rng = np.random.default_rng(2)
    pose = truth.copy()
    fix = None
    for step in range(12):
        in_view = [lm for lm in landmarks
                   if abs(_sighting(pose, lm)[1]) < math.pi / 4]
        if in_view:
            z = np.array([_sighting(pose, lm) for lm in in_view])
            z += rng.normal(0.0, [0.01, math.radians(0.2)], z.shape)
            relocaliser.observe(Measurement(RANGE_BEARING, z, np.array(in_view), R,
                                            np.arange(len(in_view)), step * 0.2))
            fix = relocaliser.fix()
            if fix is not None:
                break
        u = np.array([-0.005, 0.005])  # turning on the spot, anticlockwise
        relocaliser.move(u, step * 0.2 + 0.1)
        pose = models.motion(pose, u, 0.05)
    assert fix is not None
    x, P = fix
    assert x[:2] == pytest.approx(pose[:2], abs=0.01)
    assert abs(models.wrap_angle(x[2] - pose[2])) < math.radians(1.0)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_the_relocaliser_drops_a_false_return_and_needs_two_landmarks():
    truth = np.array([0.0, 0.0, 0.0])
    R = np.diag([0.01**2, math.radians(0.2)**2])
    a, b = np.array([0.3, 0.1]), np.array([0.3, -0.15])
    relocaliser = Relocaliser(0.05, R, 0.999, min_observations=4)
    relocaliser.begin(0.0)
    z = np.array([_sighting(truth, a)] * 3)
    relocaliser.observe(Measurement(RANGE_BEARING, z, np.array([a] * 3), R, np.zeros(3), 0.0))
    assert relocaliser.fix() is None  # one landmark alone does not fix the heading
    wrong = np.array([0.2, -0.3])  # claimed by a false return seen where b is
    z = np.array([_sighting(truth, b), _sighting(truth, b), _sighting(truth, b)])
    relocaliser.observe(Measurement(RANGE_BEARING, z, np.array([b, b, wrong]), R,
                                    np.arange(3), 0.2))
    x, _ = relocaliser.fix()
    assert x == pytest.approx(truth, abs=1e-6)
    assert compose(x, np.array([0.1, 0.0, 0.0]))[0] == pytest.approx(0.1)
