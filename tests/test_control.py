"""The route follower on its own, without physics: the point it steers for, its corner
speeds, its limits on acceleration and turn rate, turning on the spot, arrival, and a
kinematic robot driven round corners."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed import models
from testbed.config.types import FollowerParams
from testbed.control.base import ControllerSetup
from testbed.control.follower import WaypointFollower
from testbed.core.geometry import distance_to_polyline

DT = 0.02  # [s]
L = 0.05  # [m]


def follower(route, start=(0.0, 0.0), **params) -> WaypointFollower:
    f = WaypointFollower(ControllerSetup(L, DT, tuple(route[-1]), 0.05),
                         dataclasses.replace(FollowerParams(), **params))
    f.follow(np.array(route, dtype=float), np.array(start, dtype=float))
    return f


def test_it_steers_for_a_point_the_look_ahead_beyond_its_projection_on_the_route():
    f = follower([(1.0, 0.0)])
    np.testing.assert_allclose(f.carrot(np.array([0.2, 0.05])), [0.45, 0.0])
    np.testing.assert_allclose(f.carrot(np.array([-0.3, 0.0])), [0.25, 0.0])  # from the start
    np.testing.assert_allclose(f.carrot(np.array([0.9, -0.1])), [1.0, 0.0])  # never beyond
    g = follower([(1.0, 0.0)], lookahead_m=0.1)
    np.testing.assert_allclose(g.carrot(np.array([0.2, 0.05])), [0.3, 0.0])


def test_corner_speed_keeps_the_swing_within_its_bound():
    # a 20 degree corner: on an arc of radius v / w_max the robot swings r (1 - cos 20) wide,
    # so v = w_max * 0.02 / (1 - cos 20) = 1.3875 * 0.3317 = 0.4602 m/s
    f = follower([(1.0, 0.0), (2.0, math.tan(math.radians(20.0)))])
    assert f._corner_speed() == pytest.approx(0.46023, abs=1e-4)
    # a gentler corner allows the cruise speed, a sharp one (above turn_in_place) a stop
    assert follower([(1.0, 0.0), (2.0, 0.02)])._corner_speed() == 1.0
    assert follower([(1.0, 0.0), (1.0, 1.0)])._corner_speed() == 0.0
    assert follower([(1.0, 0.0)])._corner_speed() == 0.0  # the goal


def test_it_passes_a_waypoint_no_faster_than_it_can_brake_for_the_turns_after_it():
    # a gentle bend (cruise speed on its own), then 0.2 m on to a right angle (a stop): the
    # bend is passed at the speed that still stops in 0.2 m less the waypoint tolerance
    f = follower([(1.0, 0.0), (1.2, 0.0), (1.2, 1.0)])
    room = 0.2 - f.params.waypoint_tolerance_m
    assert f._corner_speed() == pytest.approx(math.sqrt(2.0 * 0.8 * room))
    # a bend of 40 degrees drawn as four short segments of 1 cm is driven as the curve it is:
    # each 10 degree kink must fit an arc of its half segments, r = 0.005 / tan(5 degrees)
    bend = [(1.0, 0.0)]
    for k in range(1, 5):
        heading = math.radians(10.0 * k)
        bend.append((bend[-1][0] + 0.01 * math.cos(heading),
                     bend[-1][1] + 0.01 * math.sin(heading)))
    bend.append((bend[-1][0] + math.cos(math.radians(40.0)),
                 bend[-1][1] + math.sin(math.radians(40.0))))
    g = follower(bend)
    radius = 0.005 / math.tan(math.radians(5.0))
    assert g._corner_speed() <= math.radians(79.5) * radius + 1e-9


def test_from_rest_it_accelerates_at_its_limit():
    f = follower([(5.0, 0.0)])
    wheels = [f.step(np.zeros(3)) for _ in range(3)]
    # 0.8 m/s^2 for 20 ms a tick: 0.016, 0.032, 0.048 m/s on both wheels
    np.testing.assert_allclose(wheels, [[0.016, 0.016], [0.032, 0.032], [0.048, 0.048]])
    slower = follower([(5.0, 0.0)], max_accel_m_s2=0.5)
    assert slower.step(np.zeros(3)) == pytest.approx((0.01, 0.01))


def test_a_target_behind_makes_it_turn_on_the_spot_at_its_turn_acceleration():
    f = follower([(-1.0, 0.0)])
    v_left, v_right = f.step(np.zeros(3))
    # no forward speed; the turn rate ramps at 720 deg/s^2: 0.2513 rad/s after one tick,
    # the wheels +/- w L / 2
    w = math.radians(720.0) * DT
    assert (v_left, v_right) == pytest.approx((-w * L / 2, w * L / 2))
    assert f.turning and f.v == 0.0
    for _ in range(20):
        f.step(np.zeros(3))
    assert f.w == pytest.approx(math.radians(79.5))  # capped at the largest turn rate


def test_it_keeps_turning_until_the_heading_is_within_its_exit_share():
    f = follower([(1.0, 0.0)])
    heading = math.radians(60.0)  # 60 degrees off: turn on the spot
    f.step(np.array([0.0, 0.0, heading]))
    assert f.turning
    f.step(np.array([0.0, 0.0, math.radians(20.0)]))  # within 45, not yet within 11.25
    assert f.turning
    f.step(np.array([0.0, 0.0, math.radians(10.0)]))
    assert not f.turning


def test_it_passes_waypoints_and_reports_the_route_still_ahead():
    f = follower([(1.0, 0.0), (1.0, 1.0), (2.0, 1.0)])
    np.testing.assert_allclose(f.remaining(), [[0, 0], [1, 0], [1, 1], [2, 1]])
    f.step(np.array([0.97, 0.0, 0.0]))  # within the waypoint tolerance of the first
    np.testing.assert_allclose(f.remaining(), [[1, 0], [1, 1], [2, 1]])
    f.step(np.array([1.0, 1.15, math.pi / 2]))  # past the second, within 4 tolerances
    np.testing.assert_allclose(f.remaining(), [[1, 1], [2, 1]])


def test_it_arrives_within_its_share_of_the_goal_tolerance_and_comes_to_rest():
    f = follower([(1.0, 0.0)])
    f.v = 0.3
    f.step(np.array([0.97, 0.0, 0.0]))  # 3 cm away: more than half the 5 cm tolerance
    assert not f.arrived
    f.step(np.array([0.98, 0.0, 0.0]))  # 2 cm: arrived
    assert f.arrived and not f.stopped
    for _ in range(19):  # 0.3 m/s braked at 0.8 m/s^2: 0.375 s
        f.step(np.array([0.98, 0.0, 0.0]))
    assert f.stopped and f.v == 0.0 and f.w == 0.0


def drive(route, start=(0.0, 0.0, 0.0), seconds=20.0):
    """A robot whose wheels do exactly what they are told, under the follower."""
    f = follower(route, start[:2])
    x = np.array(start, dtype=float)
    path = [x.copy()]
    for _ in range(int(seconds / DT)):
        if f.stopped:
            break
        v_left, v_right = f.step(x)
        x = models.motion(x, np.array([v_left, v_right]) * DT, L)
        path.append(x.copy())
    return f, np.array(path)


@pytest.mark.parametrize("route, widest", [
    ([(1.0, 0.0), (2.0, 0.2)], 0.0249),  # an 11 degree corner
    ([(1.0, 0.0), (2.0, 0.35)], 0.0248),  # 19 degrees
    ([(1.0, 0.0), (2.0, 0.3), (3.0, 0.2), (4.0, 0.6)], 0.0281),  # 17 to 38 degrees
])
def test_a_kinematic_robot_swings_a_few_centimetres_wide_of_gentle_corners(route, widest):
    # The corner speed aims at a 2 cm swing on a turning circle begun at the waypoint; the
    # follower swings wider, up to 2.8 cm, as its turn rate takes 0.1 s to build up (720
    # deg/s^2) and it heads for the next waypoint from 5 cm before this one (measured here,
    # recorded so that a change shows)
    f, path = drive(route)
    assert f.stopped
    assert np.hypot(*(path[-1, :2] - route[-1])) < 0.05
    polyline = np.array([(0.0, 0.0), *route])
    off = max(distance_to_polyline(p[:2], polyline) for p in path)
    assert off == pytest.approx(widest, abs=5e-4)


def test_a_kinematic_robot_turns_on_the_spot_at_right_angles():
    route = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    f, path = drive(route)
    assert f.stopped
    assert np.hypot(*(path[-1, :2] - route[-1])) < 0.05
    polyline = np.array([(0.0, 0.0), *route])
    # it stops within the waypoint tolerance short of each corner and turns there, so it
    # cuts the corner by up to 4 cm
    assert max(distance_to_polyline(p[:2], polyline) for p in path) == pytest.approx(0.0393,
                                                                                    abs=5e-4)
