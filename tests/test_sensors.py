"""Wheel encoders and the ray-cast lidar against known geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed import models
from testbed.sensors.encoders import WheelEncoders
from testbed.sensors.lidar import Lidar
from testbed.sim.simulation import Simulation

LIDAR_X = 0.022  # [m] the lidar sits this far ahead of the axle (see assets/urdf/diffbot.urdf)


def lidar_of(sim: Simulation) -> Lidar:
    return Lidar(sim.client, sim.robot, sim.scene, sim.scenario.lidar)


def _rolled_and_travelled(sim: Simulation, ticks_per_rev: float = 0.0) -> tuple[float, float]:
    robot = sim.robot
    encoders = WheelEncoders(robot, ticks_per_rev)
    start = robot.pose()
    rolled = 0.0
    for k in range(150):  # 3 s at 50 Hz, ramping up to 0.6 m/s
        v = min(0.6, 0.04 * (k + 1))
        robot.command(v, v)
        sim.step(sim.scenario.rates.substeps)
        rolled += float(np.mean(encoders.distances()))
    return rolled, float(np.hypot(*(robot.pose()[:2] - start[:2])))


def test_encoder_distance_matches_true_distance_on_a_straight_line(make_scenario):
    scenario = make_scenario(start=(-4.0, 0.0, 0.0), extra='[robot]\nvariation = "none"\n')
    with Simulation(scenario) as sim:
        rolled, travelled = _rolled_and_travelled(sim)
    assert travelled > 1.5
    assert rolled == pytest.approx(travelled, rel=0.003)


def test_encoders_count_with_the_nominal_radius_so_a_larger_wheel_rolls_further(make_scenario):
    """The encoders' software knows the drawing: wheels built 1% large travel 1% further than
    their counts say."""
    scenario = make_scenario(start=(-4.0, 0.0, 0.0), extra="""
        [robot.variation]
        wheel_radius_pct = 1.0
        wheel_mismatch_pct = 0
        wheel_base_pct = 0
        tyre_friction_pct = 0
        mass_pct = 0
        com_offset_mm = 0
        motor_gain_pct = 0
        """)
    with Simulation(scenario, seed=2) as sim:
        factor = sim.robot.deviation.wheel_radius[0]
        assert abs(factor - 1.0) > 0.01  # seed 2 draws wheels 1.5 sd large
        rolled, travelled = _rolled_and_travelled(sim)
    assert travelled / rolled == pytest.approx(factor, rel=0.003)


def _increments_in_ticks(scenario, ticks_per_rev: float) -> np.ndarray:
    """A second of encoder increments while turning, in ticks of ``ticks_per_rev`` of the
    nominal 15 mm wheel."""
    tick = 2 * math.pi / ticks_per_rev * 0.015
    with Simulation(scenario) as sim:
        encoders = WheelEncoders(sim.robot, scenario.robot.encoder_ticks_per_rev)
        increments = []
        for _ in range(50):
            sim.robot.command(0.3, 0.5)
            sim.step(sim.scenario.rates.substeps)
            increments.append(encoders.distances())
    return np.array(increments) / tick


def test_encoders_are_quantised_by_default(make_scenario):
    scenario = make_scenario()
    assert scenario.robot.encoder_ticks_per_rev == pytest.approx(358.32)
    ticks = _increments_in_ticks(scenario, 358.32)
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)


def test_encoder_quantisation_reports_whole_ticks(make_scenario):
    scenario = make_scenario(extra="[robot]\nencoder_ticks_per_rev = 360\n")
    ticks = _increments_in_ticks(scenario, 360)
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)
    assert np.abs(ticks).max() > 5


WALL_AHEAD = """
[bounds]
min = [-1.0, -1.0]
max = [1.0, 1.0]
[[walls]]
from = [0.4, -1.0]
to = [0.4, 1.0]
thickness = 0.04
[[landmarks]]
id = 7
position = [-0.9, 0.9]
"""


def test_lidar_range_to_a_wall_at_a_known_distance(make_scenario):
    with Simulation(make_scenario(world=WALL_AHEAD, goal=(0.0, 0.5))) as sim:
        scan, _ = lidar_of(sim).scan()
        face = 0.4 - 0.02
        origin_x = float(scan.origin[0])
        assert origin_x == pytest.approx(LIDAR_X, abs=1e-3)
        expected = (face - origin_x) / np.cos(scan.angles + scan.heading)
        in_reach = expected <= sim.scenario.lidar.max_range
        assert in_reach.sum() > 40
        assert scan.hit[in_reach].all() and not scan.hit[~in_reach].any()
        np.testing.assert_allclose(scan.ranges[in_reach], expected[in_reach], atol=1e-3)
        assert len(scan.angles) == 91
        assert np.diff(scan.angles) == pytest.approx(math.radians(1.0))


def _world_with(landmarks: list[tuple[int, float, float]], walls: str = "") -> str:
    body = "[bounds]\nmin = [-2.0, -2.0]\nmax = [2.0, 2.0]\n" + walls
    for ident, x, y in landmarks:
        body += f"[[landmarks]]\nid = {ident}\nposition = [{x}, {y}]\n"
    return body


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.1, -0.2, 0.7), (-0.3, 0.2, -2.5)])
def test_landmark_observation_matches_the_true_range_and_bearing(make_scenario, pose):
    x, y, theta = pose
    # a pole 0.3 m away, 20 degrees to the left of the heading, as seen from the lidar
    lidar = np.array([x + LIDAR_X * math.cos(theta), y + LIDAR_X * math.sin(theta)])
    bearing = theta + math.radians(20)
    pole = lidar + 0.3 * np.array([math.cos(bearing), math.sin(bearing)])
    world = _world_with([(3, *pole.round(6))])
    start = (x, y, math.degrees(theta))  # the file gives the heading in degrees
    with Simulation(make_scenario(world=world, start=start, goal=(1.5, 1.5))) as sim:
        true_pose = sim.robot.pose()
        _, seen = lidar_of(sim).scan()
    assert list(seen.ids) == [3]
    expected = models.measure(true_pose, pole[None, :])[0]
    assert seen.ranges[0] == pytest.approx(expected[0], abs=0.005)
    assert abs(float(models.wrap_angle(seen.bearings[0] - expected[1]))) < math.radians(1.0)


def test_landmark_behind_a_wall_is_not_seen(make_scenario):
    walls = "[[walls]]\nfrom = [0.2, -0.5]\nto = [0.2, 0.5]\nthickness = 0.02\n"
    world = _world_with([(1, 0.35, 0.0), (2, 0.0, 0.3)], walls)
    with Simulation(make_scenario(world=world, goal=(-1.0, -1.0))) as sim:
        scan, seen = lidar_of(sim).scan()
    assert 1 not in seen.ids
    assert (scan.landmark < 0).all()
    assert scan.ranges[45] == pytest.approx(0.19 - LIDAR_X, abs=2e-3)


def test_landmark_outside_the_field_of_view_is_not_seen(make_scenario):
    # 0.3 m from the lidar at 30 degrees (inside the 45 degree half-angle) and at 60 degrees
    at = [(ident, LIDAR_X + 0.3 * math.cos(math.radians(a)), 0.3 * math.sin(math.radians(a)))
          for ident, a in ((1, 30.0), (2, -60.0), (3, 120.0))]
    with Simulation(make_scenario(world=_world_with(at), goal=(-1.0, -1.0))) as sim:
        _, seen = lidar_of(sim).scan()
    assert list(seen.ids) == [1]


def test_every_landmark_can_be_seen_beyond_sixteen_per_compound(make_scenario):
    poles = [(100 + i, -1.6 + 0.4 * (i % 9), -1.6 + 0.8 * (i // 9)) for i in range(40)]
    with Simulation(make_scenario(world=_world_with(poles), start=(-1.8, -1.8, 0.0),
                                  goal=(-1.8, -1.4))) as sim:
        assert len(sim.scene.landmarks) == 3
        for ident, px, py in poles:
            # stand 0.3 m west of the pole, facing it
            sim.robot.place((px - 0.3 - LIDAR_X, py, 0.0))
            _, seen = lidar_of(sim).scan()
            assert ident in seen.ids, f"landmark {ident} at ({px}, {py}) not seen"
