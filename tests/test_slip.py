"""Odometry errors of realistic size from the physics: the robot drawn for each seed (its
wheels, wheel base, tyres) and the slip of its tyres, on fixed routes with dead reckoning in
the loop, over seeds 0-9 (docs/model/robot.md)."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from testbed.experiments.manoeuvres import odometry_in_loop, route_error, spin_error
from testbed.loop.run import run_scenario
from testbed.scenario.loading import load_scenario

from .conftest import DATA, shipped_run

SEEDS = range(10)
ROUTES = ("straight", "turns", "umbmark_ccw", "umbmark_cw", "wet_corner")


@pytest.fixture(scope="module", params=ROUTES)
def route_errors(request):
    scenario = odometry_in_loop(load_scenario(DATA / f"{request.param}.toml"))
    return request.param, [route_error(scenario, seed) for seed in SEEDS]


@pytest.mark.slow
def test_dead_reckoning_drifts_a_realistic_amount_that_differs_between_robots(route_errors):
    name, errors = route_errors
    drifts = [e.drift_pct for e in errors]
    assert all(e.distance_m > 5.0 for e in errors), name
    assert all(e.collisions == 0 for e in errors), name
    # on a closed square the errors of its sides partly cancel, so one robot may end nearer
    # than 0.1% of the way: the band holds for the mean, the upper bound for every robot
    assert 0.1 <= statistics.fmean(drifts) <= 5.0, (name, drifts)
    assert max(drifts) <= 5.0, (name, drifts)
    assert statistics.stdev(drifts) >= 0.1 * statistics.fmean(drifts), (name, drifts)


@pytest.mark.slow
def test_ten_turns_on_the_spot_leave_a_heading_error_that_differs_between_robots():
    """Borenstein and Feng's largest odometry error: the wheel base the software assumes is not
    the robot's, so every turn on the spot is off by the same share."""
    scenario = load_scenario(DATA / "spin.toml")
    errors = [spin_error(scenario, seed).heading_error_deg for seed in SEEDS]
    assert all(abs(e) > 1.0 for e in errors), errors
    assert statistics.stdev(errors) > 5.0, errors
    assert all(abs(e) < 150.0 for e in errors), errors  # 3 sd of a 1% wheel base: 108 degrees


def test_on_the_wet_patch_the_follower_asks_less_of_the_tyres():
    """The follower keeps within traction: its acceleration on the wet patch (friction 0.4) is
    at most half of 0.4 g, where on the dry floor it is 3.5 m/s^2."""
    scenario = load_scenario(DATA / "wet_corner.toml")
    result = run_scenario(odometry_in_loop(scenario), seed=0)
    zone = scenario.world.zones[0]
    wet = np.array([zone.contains(x, y) for x, y in result.estimates["odometry"][:, :2]])
    commanded = result.wheel_commands.mean(axis=1)
    accel = np.diff(commanded) * scenario.rates.control_hz
    on_patch = wet[:-1] & wet[1:]
    assert on_patch.sum() > 50
    assert np.abs(accel[on_patch]).max() <= 0.5 * 0.4 * 9.81 + 1e-6
    assert np.abs(accel[~on_patch]).max() > 3.0


def test_true_speed_follows_the_commanded_speed_through_the_motors_lag():
    r = shipped_run("paper", 0)
    dt = float(np.diff(r.times)[0])
    tau = r.scenario.robot.motor_time_constant
    true_speed = np.linalg.norm(np.diff(r.truth[:, :2], axis=0), axis=1) / dt
    commanded = r.wheel_commands[:-1].mean(axis=1)  # applied over each interval
    # the set speed the motors track over each interval: the first-order lag, exactly
    decay = np.exp(-dt / tau)
    expected, set_speed = [], 0.0
    for c in commanded:
        expected.append(c + (set_speed - c) * tau / dt * (1 - decay))
        set_speed = c + (set_speed - c) * decay
    expected = np.array(expected)
    moving = expected > 0.3
    assert moving.sum() > 200
    relative = np.abs(true_speed[moving] - expected[moving]) / expected[moving]
    assert np.median(relative) < 0.03  # the motors' gains differ by 2% (sd)
    assert np.percentile(relative, 95) < 0.08
