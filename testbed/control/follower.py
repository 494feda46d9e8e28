"""The route follower the testbed ships: a :class:`~testbed.control.base.Controller` that
turns a route and the in-loop pose estimate into wheel speeds."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import GRAVITY, FollowerParams
from testbed.control.base import ControllerSetup
from testbed.models import wrap

Array = NDArray[np.float64]


def _heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


class WaypointFollower:
    """Drives along a route of waypoints on the estimate it is given.

    It steers for a point ``lookahead_m`` ahead along the current segment, cruises at
    ``speed_m_s``, brakes so as to pass each corner at a speed whose turning circle (at the
    largest turn rate) swings at most ``corner_swing_m`` wide of the next segment and to stop on
    the goal, stops and turns on the spot when the heading is off by more than
    ``turn_in_place_deg`` (until it is within ``turn_exit_share`` of that), and limits its
    acceleration (less while it turns: asking the tyres for both at once makes them slip) and
    its turn rate. Its acceleration limit is ``max_accel_m_s2`` or ``traction_share`` of what
    the tyres can give on the floor it assumes (friction times g), whichever is less.
    """

    def __init__(self, setup: ControllerSetup, params: FollowerParams) -> None:
        self.params = params
        self.friction = setup.friction
        self.wheel_base = setup.wheel_base
        self.dt = setup.dt
        self.goal_tolerance = setup.goal_tolerance
        self.max_turn_rate = math.radians(params.max_turn_rate_deg_s)  # [rad/s]
        self.max_turn_accel = math.radians(params.max_turn_accel_deg_s2)  # [rad/s^2]
        self.turn_in_place = math.radians(params.turn_in_place_deg)  # [rad]
        self.route: tuple[tuple[float, float], ...] = (setup.goal,)
        self.index = 0
        self.previous: tuple[float, float] = setup.goal
        self.v = 0.0  # [m/s] commanded forward speed
        self.w = 0.0  # [rad/s] commanded turn rate
        self.arrived = False
        self.turning = False  # turning on the spot
        self.aim = np.asarray(setup.goal, dtype=float)  # [m] the point steered for last
        self._passing = [0.0]  # [m/s] the speed to pass each waypoint at

    def follow(self, route: Array, start: Array) -> None:
        """Follow ``route`` (the goal last) from ``start``, keeping the current speeds."""
        if len(route) == 0:
            raise ValueError("a route needs at least the goal")
        self.route = tuple((float(x), float(y)) for x, y in route)
        self.previous = (float(start[0]), float(start[1]))
        self.index = 0
        self.turning = False
        self._passing = self._passing_speeds()

    @property
    def target(self) -> Array:
        """The point [m] steered for at the last step."""
        return self.aim

    def _waypoint(self) -> tuple[float, float]:
        return self.route[self.index]

    def _turn_speed(self, index: int) -> float:
        """The speed [m/s] at which to pass waypoint ``index``, given the turn there."""
        if index == len(self.route) - 1:
            return 0.0
        before = self.previous if index == self.index else self.route[index - 1]
        here, after = self.route[index], self.route[index + 1]
        turn = abs(wrap(_heading(before, here) - _heading(here, after)))
        if turn >= self.turn_in_place:
            return 0.0
        # the robot starts turning at the waypoint, on an arc of radius v / max_turn_rate, and
        # swings r (1 - cos(turn)) wide of the next segment; keep that within corner_swing_m
        swing_per_radius = 1.0 - math.cos(turn)
        radius = (self.params.corner_swing_m / swing_per_radius if swing_per_radius > 0
                  else math.inf)
        # and the arc must fit the segments on either side, half of each at most, so that a
        # bend drawn as many short segments is driven as the curve it is
        half_tangent = math.tan(0.5 * turn)
        if half_tangent > 0.0:
            shorter = min(math.hypot(here[0] - before[0], here[1] - before[1]),
                          math.hypot(after[0] - here[0], after[1] - here[1]))
            radius = min(radius, 0.5 * shorter / half_tangent)
        return min(self.params.speed_m_s, self.max_turn_rate * radius)

    def _passing_speeds(self) -> list[float]:
        """The speed [m/s] at which to pass each waypoint of the route: its own turn's, and
        no faster than braking at the acceleration limit still makes every later one's (a
        backward pass over the route, so that a sharp turn just after a short segment is
        braked for in time)."""
        p = self.params
        speeds = [0.0] * len(self.route)
        for index in range(len(self.route) - 2, -1, -1):
            x, y = self.route[index]
            next_x, next_y = self.route[index + 1]
            accel = min(p.max_accel_m_s2, p.traction_share * self.friction(x, y) * GRAVITY)
            room = max(math.hypot(next_x - x, next_y - y) - p.waypoint_tolerance_m, 0.0)
            speeds[index] = min(self._turn_speed(index),
                                math.sqrt(speeds[index + 1] ** 2 + 2.0 * accel * room))
        return speeds

    def _corner_speed(self) -> float:
        """The speed [m/s] at which to pass the current waypoint."""
        return self._passing[self.index]

    def _advance(self, x: float, y: float) -> float:
        """Move on past reached waypoints from the position ``x, y``; returns the distance
        [m] to the current target."""
        p = self.params
        while True:
            target_x, target_y = self._waypoint()
            distance = math.hypot(target_x - x, target_y - y)
            if self.index == len(self.route) - 1:
                if distance < p.arrival_share * self.goal_tolerance:
                    self.arrived = True
                return distance
            previous_x, previous_y = self.previous
            behind = ((target_x - x) * (target_x - previous_x)
                      + (target_y - y) * (target_y - previous_y)) < 0
            if distance < p.waypoint_tolerance_m or (
                    behind and distance < p.pass_radius_factor * p.waypoint_tolerance_m):
                self.previous = self._waypoint()
                self.index += 1
                continue
            return distance

    def carrot(self, position: Array) -> Array:
        """The point [m] the robot steers for: ``lookahead_m`` beyond its projection onto the
        current segment, never past the segment's end; so it keeps to the route between
        waypoints instead of cutting across."""
        x, y = self._carrot(float(position[0]), float(position[1]))
        return np.array([x, y])

    def _carrot(self, x: float, y: float) -> tuple[float, float]:
        (ax, ay), (bx, by) = self.previous, self._waypoint()
        along_x, along_y = bx - ax, by - ay
        length = math.hypot(along_x, along_y)
        if length < 1e-9:
            return bx, by
        s = min(max(((x - ax) * along_x + (y - ay) * along_y) / length, 0.0), length)
        share = min(s + self.params.lookahead_m, length) / length
        return ax + along_x * share, ay + along_y * share

    def step(self, pose: Array) -> tuple[float, float]:
        """The wheel rim speeds ``(v_left, v_right)`` [m/s] for the next control tick."""
        p = self.params
        x, y, heading = (float(value) for value in pose[:3])
        accel = min(p.max_accel_m_s2, p.traction_share * self.friction(x, y) * GRAVITY)
        distance = 0.0 if self.arrived else self._advance(x, y)
        if self.arrived:
            v_goal, w_goal = 0.0, 0.0
        else:
            aim_x, aim_y = self._carrot(x, y)
            self.aim = np.array([aim_x, aim_y])
            error = wrap(math.atan2(aim_y - y, aim_x - x) - heading)
            w_goal = min(max(p.heading_gain * error, -self.max_turn_rate), self.max_turn_rate)
            # turn on the spot once the heading is off by more than turn_in_place, and keep
            # turning until it is within a share of that (hysteresis, so it leaves straight)
            exit_at = self.turn_in_place * p.turn_exit_share
            self.turning = abs(error) > (exit_at if self.turning else self.turn_in_place)
            if self.turning:
                # stop first, then turn on the spot: braking while turning unloads the
                # wheels onto the front caster and makes the robot slew
                v_goal = 0.0
                if self.v > p.turn_on_spot_speed_m_s:
                    w_goal = 0.0
            else:
                # brake so as to pass the waypoint at the corner speed, or to stop on the goal;
                # less the tick's travel at the speed now, which the next command comes after
                last = self.index == len(self.route) - 1
                room = distance if last else max(distance - p.waypoint_tolerance_m, 0.0)
                room = max(room - self.v * self.dt, 0.0)
                braking = math.sqrt(self._corner_speed() ** 2 + 2.0 * accel * room)
                # the tightest circle the turn-rate limit allows must still reach the target
                reachable = self.max_turn_rate * distance / max(2.0 * abs(math.sin(error)), 1e-9)
                v_goal = min(p.speed_m_s * math.cos(error), braking, reachable)
        # speeding up while turning asks the tyres for both at once and makes them slip, so
        # the robot accelerates the less the faster it turns (braking is never limited so)
        speed_up = accel * max(p.min_accel_share, 1.0 - abs(self.w) / self.max_turn_rate)
        self.v += min(max(v_goal - self.v, -accel * self.dt), speed_up * self.dt)
        self.w += min(max(w_goal - self.w, -self.max_turn_accel * self.dt),
                      self.max_turn_accel * self.dt)
        half = 0.5 * self.w * self.wheel_base
        return self.v - half, self.v + half

    def brake(self) -> tuple[float, float]:
        """The wheel rim speeds for the next tick of stopping where it is, as hard as it
        may brake and stop turning (something stands in its way); its route stays."""
        step = self.params.max_accel_m_s2 * self.dt
        self.v -= min(max(self.v, -step), step)  # towards 0 by at most one tick's braking
        self.w -= min(max(self.w, -self.max_turn_accel * self.dt), self.max_turn_accel * self.dt)
        half = 0.5 * self.w * self.wheel_base
        return self.v - half, self.v + half

    def remaining(self) -> Array:
        """The rest of the route [m], from the last waypoint passed on: (k >= 2, 2)."""
        return np.array([self.previous, *self.route[self.index:]])

    @property
    def stopped(self) -> bool:
        """Arrived and at rest."""
        return self.arrived and self.v == 0.0 and self.w == 0.0
