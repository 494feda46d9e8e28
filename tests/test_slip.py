"""Odometry errors of realistic size from the physics: the robot drawn for each seed (its
wheels, wheel base, tyres) and the slip of its tyres, on fixed routes with dead reckoning in
the loop, over seeds 0-9 (docs/model/robot.md)."""

from __future__ import annotations

import dataclasses
import statistics
import sys

import numpy as np
import pytest

from testbed.config.types import NO_VARIATION, World
from testbed.experiments.manoeuvres import (
    OdometryError,
    odometry_in_loop,
    route_error,
    spin_error,
    without_friction_zones,
)
from testbed.loop.run import run_scenario
from testbed.scenario.loading import find_scenario, load_scenario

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
    assert all(e.distance_m > 4.0 for e in errors), name
    assert all(e.collisions == 0 for e in errors), name
    # on a closed square the errors of its sides partly cancel, so one robot may end nearer
    # than 0.1% of the way: the band holds for the mean, the upper bound for every robot
    assert 0.1 <= statistics.fmean(drifts) <= 5.0, (name, drifts)
    assert max(drifts) <= 6.0, (name, drifts)  # the tread's scrub: 1.6% on the square alone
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


def test_nothing_on_the_robot_s_side_reads_the_world_s_floor(monkeypatch):
    """The world's friction map is the simulator's truth: only the tyre model reads it (the
    simulation, ``testbed.sim``). The follower, the estimators and the calibration take the
    friction the robot assumes, one number."""
    readers = set()
    world_friction = World.friction_at

    def watched(self, x, y):
        readers.add(sys._getframe(1).f_globals["__name__"])
        return world_friction(self, x, y)

    monkeypatch.setattr(World, "friction_at", watched)
    scenario = load_scenario(DATA / "wet_corner.toml")
    assert scenario.world.zones  # a world with a wet patch
    result = run_scenario(scenario, seed=0)
    assert result.summary.goal_reached
    assert readers == {"testbed.sim.robot"}
    assert scenario.assumed_friction_at(7.4, 1.0) == scenario.assumed_friction_at(1.0, 1.0)


def test_the_follower_keeps_its_configured_limit_on_the_wet_patch_as_off_it():
    """It cannot know the patch is there: its commanded acceleration reaches the configured
    limit on the patch as it does on the dry floor."""
    scenario = load_scenario(DATA / "wet_corner.toml")
    result = run_scenario(odometry_in_loop(scenario), seed=0)
    zone = scenario.world.zones[0]
    wet = np.array([zone.contains(x, y) for x, y in result.truth[:, :2]])
    commanded = result.wheel_commands.mean(axis=1)
    accel = np.abs(np.diff(commanded)) * scenario.rates.control_hz
    on_patch = wet[:-1] & wet[1:]
    limit = scenario.controller.spec.params.max_accel_m_s2
    assert on_patch.sum() > 50
    assert accel.max() <= limit + 1e-9
    assert accel[on_patch].max() == pytest.approx(limit, rel=1e-6)
    assert accel[~on_patch].max() == pytest.approx(limit, rel=1e-6)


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


def _slippery_drift(wet: bool, seed: int) -> OdometryError:
    """The shipped ``slippery``, its patch wet or dried, the nominal robot, dead reckoning with
    the calibrated kinematics in the loop."""
    scenario = load_scenario(find_scenario("slippery"))
    scenario = dataclasses.replace(scenario, robot=dataclasses.replace(
        scenario.robot, variation=NO_VARIATION))
    if not wet:
        scenario = without_friction_zones(scenario)
    return route_error(odometry_in_loop(scenario, calibrated=True), seed)


@pytest.mark.slow
def test_the_wet_corner_drifts_more_than_the_same_corner_dry_and_no_run_spins_out():
    """Measured: mean drift 0.380% wet against 0.332% dry, the worst run 1.76% against 0.40%
    (docs/model/tyre.md says why the mean moves so little)."""
    wet = [_slippery_drift(True, seed).drift_pct for seed in SEEDS]
    dry = [_slippery_drift(False, seed).drift_pct for seed in SEEDS]
    assert max(wet) < 10.0  # no run spins out
    assert statistics.fmean(wet) > statistics.fmean(dry)
    assert max(wet) > 3.0 * max(dry)


@pytest.mark.slow
def test_round_the_wet_corner_the_in_loop_faukf_reaches_the_goal():
    scenario = load_scenario(find_scenario("slippery"))
    scenario = dataclasses.replace(scenario, robot=dataclasses.replace(
        scenario.robot, variation=NO_VARIATION))
    assert scenario.estimators.in_loop == "faukf"
    reached = [run_scenario(scenario, seed=seed).summary.goal_reached for seed in SEEDS]
    assert sum(reached) >= 9, reached
