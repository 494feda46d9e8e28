"""Physics that is right: contact converged in the time step, a slightly different robot in
every run (the filters keep the nominal one), motors with a lag and a torque-speed line, a
lidar whose errors come from its rays, and control within its configured limits."""

from __future__ import annotations

import dataclasses
import math
import statistics

import numpy as np
import pytest

from testbed.config.types import DEFAULT_PHYSICS_HZ
from testbed.experiments.manoeuvres import odometry_in_loop, route_error, with_physics_rate
from testbed.loop.run import run_scenario
from testbed.scenario.loading import load_scenario
from testbed.sensors.lidar import Lidar
from testbed.sim.simulation import Simulation

from .conftest import DATA
from .test_sensors import WALL_AHEAD

NO_VARIATION = '[robot]\nvariation = "none"\n'


def _mean_errors(scenario, seeds) -> tuple[float, float]:
    errors = [route_error(scenario, seed) for seed in seeds]
    return (statistics.fmean(e.drift_pct for e in errors),
            statistics.fmean(abs(e.heading_error_deg) for e in errors))


@pytest.mark.slow
def test_the_default_physics_rate_agrees_with_its_double_on_a_short_route():
    """benchmarks/convergence.py chose the default; this holds it on one short route: the
    odometry drift and heading error at f and 2f within 10% or 0.02 (points, degrees)."""
    scenario = odometry_in_loop(load_scenario(DATA / "short.toml"))
    assert scenario.rates.physics_hz == DEFAULT_PHYSICS_HZ
    seeds = range(4)
    at_f = _mean_errors(scenario, seeds)
    at_2f = _mean_errors(with_physics_rate(scenario, 2 * DEFAULT_PHYSICS_HZ), seeds)
    for a, b in zip(at_f, at_2f, strict=True):
        assert abs(a - b) <= max(0.1 * abs(b), 0.02), (at_f, at_2f)


def test_every_seed_drives_its_own_robot_from_a_stream_of_its_own():
    scenario = odometry_in_loop(load_scenario(DATA / "short.toml"))
    noisier = dataclasses.replace(scenario, lidar=dataclasses.replace(
        scenario.lidar, ray_range_sigma=0.02, ray_dropout=0.1))
    first, second = run_scenario(scenario, seed=0), run_scenario(scenario, seed=1)
    assert first.summary.robot.actual != second.summary.robot.actual
    assert first.summary.robot.nominal == second.summary.robot.nominal
    assert not np.allclose(first.truth[-1], second.truth[-1], atol=1e-4)  # odometry in the loop
    # the lidar's noise comes from another stream: changing it leaves the robot as it was
    assert run_scenario(noisier, seed=0).summary.robot.actual == first.summary.robot.actual
    nominal = first.summary.robot.nominal
    assert (nominal.wheel_radius_l_m, nominal.wheel_base_m) == pytest.approx((0.015, 0.05))


def test_variation_none_drives_the_nominal_robot(make_scenario):
    scenario = make_scenario(extra=NO_VARIATION)
    with Simulation(scenario, seed=3) as sim:
        assert sim.robot.deviation.nominal
        assert sim.robot.actual == sim.robot.nominal


def _wheel_speeds_after_a_step(scenario, command: float, seconds: float) -> np.ndarray:
    with Simulation(scenario) as sim:
        sim.robot.command(command, command)
        samples = []
        for _ in range(round(seconds * scenario.rates.physics_hz)):
            sim.step()
            samples.append(sim.robot.wheel_speeds().mean())
    return np.array(samples)


def test_a_motor_follows_a_new_set_speed_with_its_first_order_lag(make_scenario):
    scenario = make_scenario(extra=NO_VARIATION)
    tau = scenario.robot.motor_time_constant
    assert tau == pytest.approx(0.03)
    speeds = _wheel_speeds_after_a_step(scenario, 0.1, 6 * tau)  # gentle: within traction
    hz = scenario.rates.physics_hz
    assert speeds[round(tau * hz) - 1] == pytest.approx(0.1 * (1 - math.exp(-1)), rel=0.05)
    assert speeds[round(5 * tau * hz) - 1] == pytest.approx(0.1, rel=0.02)


def test_a_motor_s_torque_falls_to_nothing_at_its_no_load_speed(make_scenario):
    scenario = make_scenario(extra=NO_VARIATION + "no_load_speed_rpm = 300\n")
    top = 300 * 2 * math.pi / 60 * 0.015  # [m/s] rim speed at no load
    speeds = _wheel_speeds_after_a_step(scenario, 1.0, 1.5)
    assert speeds.max() < top * 1.001
    assert speeds[-1] > 0.8 * top


def test_lidar_rays_carry_range_noise_and_dropouts(make_scenario):
    scenario = make_scenario(world=WALL_AHEAD, goal=(0.0, 0.5),
                             extra="[lidar]\nray_range_sigma_m = 0.01\nray_dropout = 0.2\n")
    rng = np.random.default_rng(4)
    with Simulation(scenario) as sim:
        lidar = Lidar(sim.client, sim.robot, sim.scene, scenario.lidar)
        clean, _ = lidar.scan()
        scans = [lidar.scan(rng)[0] for _ in range(200)]
    reach = clean.hit
    returned = np.array([s.hit[reach] for s in scans])
    assert returned.mean() == pytest.approx(0.8, abs=0.02)
    errors = np.concatenate([s.ranges[reach][r] - clean.ranges[reach][r]
                             for s, r in zip(scans, returned, strict=True)])
    assert np.std(errors) == pytest.approx(0.01, rel=0.1)
    assert abs(np.mean(errors)) < 0.001


def test_a_scan_taken_over_time_spreads_its_rays_along_the_motion():
    scenario = load_scenario(DATA / "short.toml")
    # the filters do not model a scan taken over time: at 1 m/s most of its observations are
    # gated out and the watchdog would stop the robot to relocalise; here only the rays count
    scenario = dataclasses.replace(scenario, estimators=dataclasses.replace(
        scenario.estimators, watchdog=dataclasses.replace(scenario.estimators.watchdog,
                                                          relocalise=False)))
    spread = dataclasses.replace(scenario, lidar=dataclasses.replace(scenario.lidar,
                                                                     scan_time=0.1))
    still = run_scenario(scenario).scans
    moving = run_scenario(spread).scans

    def travel(records) -> np.ndarray:
        return np.array([np.linalg.norm(r.scan.origins[-1, :2] - r.scan.origins[0, :2])
                         for r in records])

    assert travel(still).max() == 0.0
    # at up to 1 m/s the lidar moves up to 0.1 m while it takes one 0.1 s scan
    assert 0.06 < travel(moving).max() <= 0.105
    # stamped when each scan began; the last may still be under way when the run ends
    assert [r.t for r in moving] == pytest.approx([r.t for r in still][:len(moving)])


def test_latency_delivers_observations_late_stamped_when_they_were_taken():
    scenario = load_scenario(DATA / "short.toml")
    late = dataclasses.replace(scenario, lidar=dataclasses.replace(scenario.lidar,
                                                                   latency=0.1))

    def update_ticks(result) -> np.ndarray:
        """Ticks at which the EKF's covariance shrank: when a measurement reached it."""
        trace = np.trace(result.covariances["ekf"][:, :2, :2], axis1=1, axis2=2)
        return np.flatnonzero(np.diff(trace) < 0) + 1

    on_time, delayed = run_scenario(scenario), run_scenario(late)
    assert [r.t for r in delayed.scans][:5] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])
    first = update_ticks(on_time)[0]
    assert update_ticks(delayed)[0] == first + 5  # 0.1 s at 50 Hz


@pytest.mark.parametrize("friction", [0.4, pytest.param(0.2, marks=pytest.mark.slow)])
def test_on_a_slippery_floor_it_cannot_see_the_robot_drives_at_its_limit_and_does_not_spin(
        friction):
    scenario = odometry_in_loop(load_scenario(DATA / "straight.toml"))
    world = dataclasses.replace(scenario.world, floor_friction=friction, zones=())
    result = run_scenario(dataclasses.replace(scenario, world=world))
    s = result.summary
    assert s.collisions == 0
    assert result.truth[-1, 0] > 6.2  # at the end of the aisle
    assert np.degrees(np.max(np.abs(np.unwrap(result.truth[:, 2])))) < 10.0
    # the follower asks for its configured acceleration, which the floor can give
    speeds = np.linalg.norm(np.diff(result.truth[:, :2], axis=0), axis=1) / np.diff(
        result.times)
    accel = np.diff(speeds) / np.diff(result.times)[1:]
    limit = scenario.controller.spec.params.max_accel_m_s2
    assert limit < 0.5 * friction * 9.81
    assert np.percentile(np.abs(accel), 99) < 1.2 * limit
