"""Slip from real contact: dead-reckoning drift of realistic size on the ordinary floor, more
on a low-friction zone, and a true speed that follows the commanded one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed.run import run_scenario
from testbed.scenario import find_scenario, load_scenario

from .conftest import DATA


def _drift(result) -> float:
    """Final dead-reckoning position error per metre driven."""
    return result.summary.estimators["odometry"].final_error_m / result.summary.distance_m


@pytest.fixture(scope="module")
def paper_run():
    return run_scenario(load_scenario(find_scenario("paper")))


def test_dead_reckoning_drifts_a_realistic_amount_on_a_straight_line():
    result = run_scenario(load_scenario(DATA / "straight.toml"))
    assert result.summary.distance_m > 5.0
    assert abs(np.ptp(result.truth[:, 1])) < 0.05  # it really drove straight
    assert 0.002 <= _drift(result) <= 0.05


def test_dead_reckoning_drifts_a_realistic_amount_with_turns():
    result = run_scenario(load_scenario(DATA / "turns.toml"))
    assert result.summary.distance_m > 6.0
    assert np.ptp(np.unwrap(result.truth[:, 2])) > 1.5  # it turned through 90 degrees
    assert 0.002 <= _drift(result) <= 0.05


def test_a_low_friction_zone_makes_dead_reckoning_drift_more():
    wet = load_scenario(DATA / "wet_corner.toml")
    assert wet.world.zones and wet.world.zones[0].friction < wet.world.floor_friction
    dry = dataclasses.replace(wet, world=dataclasses.replace(wet.world, zones=()))
    wet_result, dry_result = run_scenario(wet), run_scenario(dry)
    # the same route, with and without the wet patch under its turns
    assert wet_result.summary.distance_m == pytest.approx(dry_result.summary.distance_m,
                                                             rel=0.05)
    assert _drift(wet_result) >= 1.5 * _drift(dry_result)
    assert _drift(dry_result) >= 0.002


def test_true_speed_follows_the_commanded_speed_on_the_ordinary_floor(paper_run):
    r = paper_run
    dt = np.diff(r.times)
    true_speed = np.linalg.norm(np.diff(r.truth[:, :2], axis=0), axis=1) / dt
    commanded = r.wheel_commands[:-1].mean(axis=1)  # applied over each interval
    cruising = commanded > 0.3
    assert cruising.sum() > 200
    relative = np.abs(true_speed[cruising] - commanded[cruising]) / commanded[cruising]
    assert np.median(relative) < 0.03
    assert np.percentile(relative, 95) < 0.10
