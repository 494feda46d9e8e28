"""``testbed calibrate``: its fits recover what made the data, the calibration file sets the
estimators (explicit keys still win), bad files are one line, and the shipped calibrations are
what the documented command makes."""

from __future__ import annotations

import dataclasses
import math
import textwrap

import numpy as np
import pytest

from testbed import models
from testbed.cli.main import main
from testbed.config.resources import data_dir, shipped_names
from testbed.estimators.common import WheelNoise
from testbed.experiments import calibrate
from testbed.scenario.calibration_file import read_calibration
from testbed.scenario.loading import calibration_named, find_scenario, load_scenario

NOMINAL_RADIUS, NOMINAL_BASE = 0.015, 0.05


def _synthetic_drives(scales, base, noise: WheelNoise, lidar_bias, lidar_sigma, seed=0):
    """Drives of a robot whose wheels roll ``scales`` times what the nominal radius says, on a
    wheel base ``base``, slipping by ``noise``; every 10 ticks a scan of three poles ahead, by a
    lidar with this bias and sigma."""
    rng = np.random.default_rng(seed)
    bias, sigma = np.asarray(lidar_bias), np.asarray(lidar_sigma)
    R = np.diag(sigma**2)
    drives = []
    for robot in range(4):
        ticks = 2000
        t = np.arange(ticks) * 0.02
        # [m/s] launches and stops: a square wave, each change over four ticks
        speed = np.convolve(0.55 + 0.45 * np.sign(np.sin(0.9 * t + robot)), np.ones(4) / 4,
                            mode="same")
        turn = 2.0 * np.sin(0.3 * t + 2 * robot)  # [rad/s]
        counted = np.column_stack([speed - turn * NOMINAL_BASE / 2,
                                   speed + turn * NOMINAL_BASE / 2]) * 0.02
        counted[:25] *= np.linspace(0, 1, 25)[:, None]  # from rest
        rolled = counted * scales
        previous = np.vstack([np.zeros((1, 2)), rolled[:-1]])
        sd = np.sqrt(noise.floor**2 + noise.k**2 * np.abs(rolled)
                     + (noise.c * (rolled - previous)) ** 2)
        rolled = rolled + sd * rng.standard_normal(rolled.shape)
        truth = np.zeros((ticks + 1, 3))
        for k in range(ticks):
            truth[k + 1] = models.motion(truth[k], rolled[k], base)
        arrived, errors, ranges = [], [], []
        for k in range(10, ticks + 1, 10):
            r, b = rng.uniform(0.15, 0.5, 3), rng.uniform(-0.7, 0.7, 3)
            heading = truth[k, 2] + b
            poles = truth[k, :2] + r[:, None] * np.column_stack([np.cos(heading),
                                                                 np.sin(heading)])
            error = bias + sigma * rng.standard_normal((3, 2))
            z = models.measure(truth[k], poles) + error
            arrived.append((k, models.Measurement(models.RANGE_BEARING, z, poles, R,
                                                  np.arange(3), k * 0.02)))
            errors.append(error)
            ranges.append(r)
        drives.append(calibrate.Drive("synthetic", robot, truth,
                                      np.vstack([np.zeros((1, 2)), counted]),
                                      np.ones(ticks + 1), np.concatenate(errors),
                                      np.concatenate(ranges), tuple(arrived)))
    return drives


@pytest.mark.slow
def test_the_fit_recovers_the_kinematics_the_slip_and_the_lidar_that_made_the_data():
    scenario = load_scenario(find_scenario("paper"), calibrated=False)
    noise = WheelNoise(k=1e-3, floor=4e-5, c=0.15)
    scales, base = np.array([0.996, 1.003]), 0.0493
    found = calibrate.fit(scenario, _synthetic_drives(scales, base, noise, [0.003, 0.001],
                                                      [0.05, 0.004]),
                          NOMINAL_RADIUS, NOMINAL_BASE)
    k = found.kinematics
    assert k["wheel_radius_l_m"] == pytest.approx(scales[0] * NOMINAL_RADIUS, rel=3e-4)
    assert k["wheel_radius_r_m"] == pytest.approx(scales[1] * NOMINAL_RADIUS, rel=3e-4)
    assert k["wheel_base_m"] == pytest.approx(base, rel=5e-3)
    floor, k, c = found.process_noise_fit["likelihood_fit_floor_k_c"]
    assert c == pytest.approx(noise.c, rel=0.15)
    assert k == pytest.approx(noise.k, rel=0.25)
    assert floor == pytest.approx(noise.floor, rel=0.3)
    assert found.process_noise_fit["window_nees_mean"] == pytest.approx(2.0, abs=0.1)
    # the data are exactly the model, robots all alike: the filter replayed on them needs the
    # slip terms about as fitted, and nothing of a common error (the robots' radii agree)
    slip, _ = found.process_noise_fit["variance_scales_slip_common"]
    assert 0.6 < slip < 1.6
    assert found.process_noise["wheel_common"] < 1e-3
    lidar = found.lidar
    assert lidar["range_bias_m"] == pytest.approx(0.003, abs=0.004)
    assert lidar["range_sigma_m"] == pytest.approx(0.05, rel=0.05)
    assert lidar["bearing_sigma_deg"] == pytest.approx(math.degrees(0.004), rel=0.05)
    assert lidar["bearing_bias_deg"] == pytest.approx(math.degrees(0.001), abs=0.01)


def test_wheel_noise_grows_with_the_change_of_a_wheel_s_increment_and_with_one_over_mu():
    noise = WheelNoise(k=1e-3, floor=1e-5, c=0.2, per_friction=True)
    steady = noise.input_covariance(np.array([0.02, 0.02]), np.array([0.02, 0.02]), 1.0)
    launch = noise.input_covariance(np.array([0.02, 0.02]), np.array([0.01, 0.02]), 1.0)
    assert launch[0, 0] == pytest.approx(steady[0, 0] + (0.2 * 0.01) ** 2)
    assert launch[1, 1] == pytest.approx(steady[1, 1])
    wet = noise.input_covariance(np.array([0.02, 0.02]), np.array([0.01, 0.02]), 0.4)
    assert wet[0, 0] - 1e-10 == pytest.approx((launch[0, 0] - 1e-10) / 0.4)


CALIBRATION = """
[lidar]
range_sigma_m = 0.04
bearing_sigma_deg = 0.2
range_bias_m = 0.002
bearing_bias_deg = -0.01
[kinematics]
wheel_radius_l_m = 0.0149
wheel_radius_r_m = 0.0151
wheel_base_m = 0.0497
[process_noise]
model = "wheel"
wheel_floor_m = 4e-5
wheel_k = 0.001
wheel_c = 0.13
wheel_common = 0.01
per_friction = true
[fit]
anything = "for people"
"""


def _scenario_with(tmp_path, estimators: str):
    (tmp_path / "cal.toml").write_text(textwrap.dedent(CALIBRATION))
    (tmp_path / "s.toml").write_text(f'extends = "paper"\n[estimators]\n{estimators}')
    return load_scenario(tmp_path / "s.toml").estimators


def test_a_calibration_sets_r_kinematics_and_q_and_explicit_keys_override_it(tmp_path):
    config = _scenario_with(tmp_path, 'calibration = "cal.toml"\n')
    assert (config.range_sigma, math.degrees(config.bearing_sigma)) == pytest.approx((0.04, 0.2))
    assert (config.range_bias, math.degrees(config.bearing_bias)) == pytest.approx((0.002, -0.01))
    assert dataclasses.astuple(config.kinematics) == (0.0149, 0.0151, 0.0497)
    q = config.process_noise
    assert (q.model, q.wheel_floor, q.wheel_k, q.wheel_c, q.per_friction) == (
        "wheel", 4e-5, 0.001, 0.13, True)
    config = _scenario_with(tmp_path, 'calibration = "cal.toml"\nrange_sigma_m = 0.05\n'
                            '[estimators.kinematics]\nwheel_base_m = 0.05\n'
                            '[estimators.process_noise]\nmodel = "speed_turn"\n')
    assert config.range_sigma == 0.05 and math.degrees(config.bearing_sigma) == pytest.approx(0.2)
    assert dataclasses.astuple(config.kinematics) == (0.0149, 0.0151, 0.05)
    assert config.process_noise.model == "speed_turn"


@pytest.mark.parametrize("edit, field, problem", [
    (lambda c: c.replace("bearing_sigma_deg = 0.2", "bearing_sigma_deg = -0.2"),
     "lidar.bearing_sigma_deg", "must be positive"),
    (lambda c: c.replace("wheel_base_m = 0.0497\n", ""), "kinematics.wheel_base_m",
     "is required but missing"),
    (lambda c: c.replace('model = "wheel"', 'model = "speed_turn"'), "process_noise.model",
     "must be one of wheel"),
    (lambda c: c.replace("wheel_c = 0.13", "wheel_c = nan"), "process_noise.wheel_c",
     "must be finite"),
    (lambda c: c + "[extra]\n", "extra", "unknown key"),
])
def test_a_bad_calibration_file_is_one_line_naming_it_and_the_field(tmp_path, capsys, edit,
                                                                    field, problem):
    (tmp_path / "cal.toml").write_text(edit(textwrap.dedent(CALIBRATION)))
    (tmp_path / "s.toml").write_text('extends = "paper"\n[estimators]\n'
                                     'calibration = "cal.toml"\n')
    assert main(["run", str(tmp_path / "s.toml"), "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"testbed: error: {tmp_path / 'cal.toml'}: {field}")
    assert problem in lines[0]


@pytest.mark.parametrize("argv, problem", [
    (["calibrate"], "name a scenario"),
    (["calibrate", "paper"], "--out FILE.toml is required"),
    (["calibrate", "paper", "--shipped"], "--shipped regenerates every shipped calibration; "
                                          "name no scenario with it"),
    (["calibrate", "paper", "--out", "x.toml", "--runs", "0"], "--runs: must be from 1"),
])
def test_calibrate_s_bad_arguments_are_one_line(capsys, argv, problem):
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0]


def test_calibrate_s_help_gives_its_default_number_of_robots(capsys):
    from testbed.experiments.calibrate import DEFAULT_RUNS

    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    assert f"robots drawn (default {DEFAULT_RUNS})" in " ".join(capsys.readouterr().out.split())


def _calibration_inputs(scenario):
    """What a calibration depends on: the world, the robot, the rates, the controller and the
    lidar as it usually is (its noise schedule aside)."""
    lidar = dataclasses.replace(scenario.lidar, landmark_noise=scenario.lidar.landmark_noise[:1])
    return (scenario.world, scenario.robot, scenario.rates, scenario.controller, lidar)


# scenarios that cannot calibrate themselves, the calibration each borrows and how many of the
# inputs (world, robot, rates, controller, lidar) must match it, from the robot on
BORROWED = {
    "sparse": ("clutter", slice(1, None)),  # a world too sparse to calibrate in: the robot and
    # lidar's calibration from a world with poles enough (scenarios/sparse.toml says why)
    "rooms": ("paper", slice(1, 4)),  # no poles at all: the robot's kinematics and Q, measured
    # with the paper's lidar (its R is of poles; scenarios/rooms.toml)
}


def test_each_shipped_scenario_uses_a_calibration_made_for_its_robot_lidar_and_world():
    sources = dict((s.stem, s) for s, _ in calibrate.shipped_calibrations())
    assert sorted(sources) == shipped_names("calibration")
    for name in shipped_names("scenario"):
        path = data_dir("scenario") / f"{name}.toml"
        named = calibration_named(path)
        assert named in sources, f"{name} names no shipped calibration"
        made_from = load_scenario(sources[named], calibrated=False)
        ours, theirs = _calibration_inputs(load_scenario(path)), _calibration_inputs(made_from)
        if name in BORROWED and BORROWED[name][0] == named:
            assert ours[BORROWED[name][1]] == theirs[BORROWED[name][1]], name
        else:
            assert ours == theirs, name


# Remade in the tests: paper's (the lab route through poles, every fit) and warehouse's (its
# floor of two frictions, so the straights and squares at each); the other three take the same
# code on other inputs, and the golden files of the scenarios that use them move if what
# feeds them does. Remaking all five (`testbed calibrate --shipped`, then `git diff
# scenarios/calibration`) took 225 s of the suite's 12 minutes.
REMADE_IN_THE_TESTS = ("paper", "warehouse")


@pytest.mark.slow
def test_the_shipped_calibrations_are_what_testbed_calibrate_shipped_makes():
    pairs = calibrate.shipped_calibrations()
    assert {target.stem for _, target in pairs} >= set(REMADE_IN_THE_TESTS)
    for source, target in pairs:
        read_calibration(target)  # every one reads back
        if target.stem not in REMADE_IN_THE_TESTS:
            continue
        found = calibrate.calibrate(source, calibrate.DEFAULT_RUNS, jobs=2)
        assert calibrate.calibration_file_text(found) == target.read_text(), (
            f"{target} is stale: regenerate with `testbed calibrate --shipped`")


@pytest.mark.slow
def test_the_calibration_s_radii_scale_the_encoders_and_its_bias_comes_off_the_lidar():
    from testbed.config.types import Kinematics
    from testbed.loop.run import run_scenario

    scenario = load_scenario(find_scenario("paper"), calibrated=False)
    scenario = dataclasses.replace(scenario, duration_s=1.0)
    told = dataclasses.replace(scenario, estimators=dataclasses.replace(
        scenario.estimators, kinematics=Kinematics(0.0149, 0.0152, None), range_bias=0.01,
        bearing_bias=math.radians(0.1)))
    # steered by the truth, as calibrate drives: what the estimators are told cannot move it
    plain = run_scenario(scenario, seed=3, steer_by_truth=True)
    calibrated = run_scenario(told, seed=3, steer_by_truth=True)
    np.testing.assert_array_equal(plain.truth, calibrated.truth)
    assert not np.array_equal(plain.estimates["faukf"], calibrated.estimates["faukf"])
    moved = plain.encoders[1:]
    np.testing.assert_allclose(calibrated.encoders[1:], moved * [0.0149 / 0.015, 0.0152 / 0.015],
                               rtol=1e-12)
    seen = [(a.measurement.z, b.measurement.z)
            for a, b in zip(plain.readings["lidar"], calibrated.readings["lidar"], strict=True)
            if len(a.measurement)]
    assert seen
    for z_plain, z_told in seen:
        np.testing.assert_allclose(z_plain - z_told, [[0.01, math.radians(0.1)]] * len(z_plain),
                                   atol=1e-12)
