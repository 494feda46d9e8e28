"""The path follower: turns a route of waypoints and a pose estimate into wheel speeds.

It sees only the estimate it is given, never the ground truth. It cruises at the scenario's
speed, slows for sharp turns, corners and the goal, turns in place when the heading error is
large, and stops within the goal tolerance. Speed and turn rate are rate-limited, as a real
motor controller's would be.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed.models import wrap_angle
from testbed.scenario import ControllerConfig

PASS_RADIUS_FACTOR = 4.0  # a waypoint already behind the robot counts as passed this close
LOOKAHEAD = 0.25  # [m] the robot steers for a point this far ahead along the current segment
ARRIVAL_FRACTION = 0.5  # stop once this fraction of the goal tolerance away: braking takes the rest
CORNER_SWING = 0.02  # [m] how far the robot may swing wide of the route after a corner
TURN_ON_SPOT_SPEED = 0.05  # [m/s] below this forward speed a turn on the spot may begin


def _heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


class WaypointFollower:
    """Drives along ``route`` (waypoints ending at the goal) from ``start``."""

    def __init__(self, route: tuple[tuple[float, float], ...], start: tuple[float, float],
                 config: ControllerConfig, wheel_base: float, dt: float) -> None:
        if not route:
            raise ValueError("a route needs at least the goal")
        self.route = route
        self.config = config
        self.wheel_base = wheel_base
        self.dt = dt
        self.index = 0
        self.previous = start
        self.v = 0.0  # [m/s] commanded forward speed
        self.w = 0.0  # [rad/s] commanded turn rate
        self.arrived = False
        self.turning = False  # turning on the spot
        self.aim = np.asarray(route[0], dtype=float)  # [m] the point steered for last

    @property
    def target(self) -> tuple[float, float]:
        return self.route[self.index]

    def _corner_speed(self) -> float:
        """The speed [m/s] at which to pass the current waypoint, given the turn after it."""
        if self.index == len(self.route) - 1:
            return 0.0
        turn = abs(float(wrap_angle(_heading(self.previous, self.target)
                                    - _heading(self.target, self.route[self.index + 1]))))
        if turn >= self.config.turn_in_place:
            return 0.0
        # the robot starts turning at the waypoint, on an arc of radius v / max_turn_rate, and
        # swings r (1 - cos(turn)) wide of the next segment; keep that within CORNER_SWING
        swing_per_radius = 1.0 - math.cos(turn)
        radius = CORNER_SWING / swing_per_radius if swing_per_radius > 0 else math.inf
        return min(self.config.speed, self.config.max_turn_rate * radius)

    def _advance(self, position: NDArray[np.float64]) -> float:
        """Move on past reached waypoints; returns the distance [m] to the current target."""
        c = self.config
        while True:
            target = np.asarray(self.target)
            distance = float(np.linalg.norm(target - position))
            if self.index == len(self.route) - 1:
                if distance < ARRIVAL_FRACTION * c.goal_tolerance:
                    self.arrived = True
                return distance
            behind = np.dot(target - position, target - np.asarray(self.previous)) < 0
            if distance < c.waypoint_tolerance or (
                    behind and distance < PASS_RADIUS_FACTOR * c.waypoint_tolerance):
                self.previous = self.target
                self.index += 1
                continue
            return distance

    def carrot(self, position: NDArray[np.float64]) -> NDArray[np.float64]:
        """The point [m] the robot steers for: ``LOOKAHEAD`` beyond its projection onto the
        current segment, never past the segment's end; so it keeps to the route between
        waypoints instead of cutting across."""
        a, b = np.asarray(self.previous), np.asarray(self.target)
        along = b - a
        length = float(np.linalg.norm(along))
        if length < 1e-9:
            return b
        s = float(np.clip(np.dot(position - a, along) / length, 0.0, length))
        return a + along * min(s + LOOKAHEAD, length) / length

    def step(self, pose: NDArray[np.float64]) -> tuple[float, float]:
        """The wheel rim speeds ``(v_left, v_right)`` [m/s] for the next control tick."""
        c = self.config
        distance = 0.0 if self.arrived else self._advance(pose[:2])
        if self.arrived:
            v_goal, w_goal = 0.0, 0.0
        else:
            aim = self.carrot(pose[:2])
            self.aim = aim
            error = float(wrap_angle(math.atan2(aim[1] - pose[1], aim[0] - pose[0]) - pose[2]))
            w_goal = float(np.clip(c.heading_gain * error, -c.max_turn_rate, c.max_turn_rate))
            # turn on the spot once the heading is off by more than turn_in_place, and keep
            # turning until it is within a quarter of that (hysteresis, so it leaves straight)
            self.turning = abs(error) > (c.turn_in_place / 4 if self.turning else c.turn_in_place)
            if self.turning:
                # stop first, then turn on the spot: braking while turning unloads the
                # wheels onto the front caster and makes the robot slew
                v_goal = 0.0
                if self.v > TURN_ON_SPOT_SPEED:
                    w_goal = 0.0
            else:
                # brake so as to pass the waypoint at the corner speed, or to stop on the goal
                last = self.index == len(self.route) - 1
                room = distance if last else max(distance - c.waypoint_tolerance, 0.0)
                braking = math.sqrt(self._corner_speed() ** 2 + 2.0 * c.max_accel * room)
                # the tightest circle the turn-rate limit allows must still reach the target
                reachable = c.max_turn_rate * distance / max(2.0 * abs(math.sin(error)), 1e-9)
                v_goal = min(c.speed * math.cos(error), braking, reachable)
        # speeding up while turning asks the tyres for both at once and makes them slip, so
        # the robot accelerates the less the faster it turns (braking is never limited so)
        speed_up = c.max_accel * max(0.2, 1.0 - abs(self.w) / c.max_turn_rate)
        self.v += float(np.clip(v_goal - self.v, -c.max_accel * self.dt, speed_up * self.dt))
        self.w += float(np.clip(w_goal - self.w, -c.max_turn_accel * self.dt,
                                c.max_turn_accel * self.dt))
        half = 0.5 * self.w * self.wheel_base
        return self.v - half, self.v + half

    def replace_route(self, route: tuple[tuple[float, float], ...],
                      start: tuple[float, float]) -> None:
        """Follow a new route (a replan) from ``start``, keeping the current speeds."""
        if not route:
            raise ValueError("a route needs at least the goal")
        self.route = route
        self.previous = start
        self.index = 0
        self.turning = False

    def distance_to_route(self, position: NDArray[np.float64]) -> float:
        """Distance [m] from ``position`` to the rest of the route (the current segment on)."""
        points = np.array([self.previous, *self.route[self.index:]])
        a, b = points[:-1], points[1:]
        along = b - a
        lengths = np.maximum(np.sum(along**2, axis=1), 1e-12)
        t = np.clip(np.sum((position - a) * along, axis=1) / lengths, 0.0, 1.0)
        return float(np.min(np.linalg.norm(a + t[:, None] * along - position, axis=1)))

    @property
    def stopped(self) -> bool:
        """Arrived and at rest."""
        return self.arrived and self.v == 0.0 and self.w == 0.0
