"""The navigation stage: the route (a fixed one, or the first plan), the replanning policy, and
the controller that drives along it on the in-loop estimate.

Before anything moves, the start and the goal are checked: the robot must fit there, and, when
the route is planned, they must be free in the configuration space and joined by a passage
wide enough. Each problem is a one-line error naming the scenario's field.

The replanning policy: plan again from the estimate when it is more than ``replan_stray_m``
from the route still ahead, or has come no closer to the goal (by ``replan_progress_m``) for
``replan_stall_s``, at most ``max_replans`` times a run.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.config import registry
from testbed.config.types import Scenario
from testbed.control.base import Controller, ControllerSetup
from testbed.core.errors import ConfigError
from testbed.core.geometry import distance_to_polyline, path_length
from testbed.planning.base import Plan, Planner, PlannerSetup, plan_seed
from testbed.planning.cspace import ConfigurationSpace
from testbed.worlds.footprint import Circle, Footprint, placement_problem, world_footprint

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PlanRecord:
    """One plan of a run."""

    t: float  # [s] sim time at which the plan was made
    plan: Plan
    planner: str  # the scenario's name for the planner
    planning_s: float  # [s] wall time of the planner's call


def configuration_space(scenario: Scenario, robot_radius: float) -> ConfigurationSpace:
    """The world's footprint inflated by the robot's radius and the planner's margin, on the
    scenario's grid."""
    return ConfigurationSpace(world_footprint(scenario.world),
                              robot_radius + scenario.planner.margin,
                              scenario.planner.resolution)


def check_robot_fits(scenario: Scenario, footprint: Footprint, robot_radius: float) -> None:
    """The robot, a disc of ``robot_radius`` [m], fits at the start and at the goal."""
    for key, xy in (("start", scenario.start[:2]), ("goal", scenario.goal)):
        clearance = float(footprint.clearance([xy])[0])
        problem = placement_problem(footprint, xy, clearance, robot_radius,
                                    "the robot's radius: it would touch an obstacle or leave "
                                    "the bounds")
        if problem:
            raise ConfigError(scenario.path, key, problem)


def check_plannable(scenario: Scenario, cspace: ConfigurationSpace) -> None:
    """Start and goal are free in the configuration space and joined by free space."""
    for key, xy in (("start", scenario.start[:2]), ("goal", scenario.goal)):
        if not cspace.is_free(*xy):
            problem = placement_problem(cspace.footprint, xy, cspace.clearance_at(*xy),
                                        cspace.inflation + cspace.margin,
                                        "the robot's radius plus planner.margin_m")
            raise ConfigError(scenario.path, key, problem or "is not free for the planner")
    if not cspace.connected(scenario.start[:2], scenario.goal):
        raise ConfigError(scenario.path, "goal", "cannot be reached from the start: no free "
                          "passage wide enough for the robot joins them")


def build_controller(scenario: Scenario, wheel_base: float, dt: float) -> Controller:
    spec = scenario.controller.spec
    setup = ControllerSetup(wheel_base, dt, scenario.goal, scenario.controller.goal_tolerance,
                            scenario.assumed_friction_at)
    controller: Controller = registry.construct(registry.CONTROLLERS, spec, setup,
                                                scenario.path, "controller")
    return controller


def build_planner(scenario: Scenario, cspace: ConfigurationSpace) -> Planner:
    spec = scenario.planner.spec
    planner: Planner = registry.construct(registry.PLANNERS, spec, PlannerSetup(cspace),
                                          scenario.path, "planner")
    return planner


BLOCKER_RADIUS_M = 0.06  # [m] what blocks the way, as an obstacle to plan around: a leg
STUCK_TRIES = 4  # blocked through this many tries at planning around: the estimate is doubted


def unmapped_returns(angles: Array, ranges: Array, hit: NDArray[np.bool_], estimate: Array,
                     lidar_offset: tuple[float, float], footprint: Footprint,
                     explained_m: float = 0.1) -> Array:
    """Where the rays that returned something ended, in the world as the robot believes it
    stands (``estimate``, the lidar at ``lidar_offset`` [m] in its base frame), of those the
    map (``footprint``) does not explain: farther than ``explained_m`` from every obstacle
    and pole it has. (k, 2) [m]."""
    x, y, heading = (float(v) for v in estimate[:3])
    c, s = math.cos(heading), math.sin(heading)
    rays = np.flatnonzero(hit)
    if len(rays) == 0:
        return np.zeros((0, 2))
    lx = lidar_offset[0] + ranges[rays] * np.cos(angles[rays])
    ly = lidar_offset[1] + ranges[rays] * np.sin(angles[rays])
    points = np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly])
    return points[footprint.distance(points) > explained_m]


def in_the_way(points: Array, route: Array, reach: float, lookahead: float) -> Array:
    """The ``points`` (k, 2) [m] within ``reach`` [m] of the first ``lookahead`` [m] of
    ``route`` (a polyline from the robot on)."""
    if len(points) == 0 or len(route) < 2:
        return np.zeros((0, 2))
    kept, left = [route[0]], lookahead
    for a, b in itertools.pairwise(route):
        length = float(np.hypot(*(b - a)))
        if length >= left:
            kept.append(a + (b - a) * (left / max(length, 1e-12)))
            break
        kept.append(b)
        left -= length
    ahead = np.array(kept)
    near = [distance_to_polyline(point, ahead) <= reach for point in points]
    return points[np.array(near, dtype=bool)]


def plan_problem(plan: Any) -> str | None:
    """What is wrong with what a planner returned, if it is not a Plan whose path is one or
    more finite points (n, 2); None if nothing is."""
    if not isinstance(plan, Plan):
        return f"{type(plan).__name__}, not a testbed.planning.base.Plan"
    try:
        path = np.asarray(plan.path, dtype=float)
    except (TypeError, ValueError):
        return "a path that is not an array of points"
    if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
        return f"a path of shape {path.shape}, not (n, 2) with n >= 1"
    if not np.isfinite(path).all():
        return "a path with a point that is not finite"
    return None


class Navigation:
    """Where the robot goes and how: the route, the replans, the controller."""

    def __init__(self, scenario: Scenario, robot_radius: float, wheel_base: float, dt: float,
                 seed: int, on_plan: Callable[[float, float, float], None] | None = None) -> None:
        """``on_plan(t, along_m, route_m)`` is called as each plan begins, for a progress
        display (:meth:`along` and :attr:`route_m` as they stand)."""
        self.scenario = scenario
        self.seed = seed
        self.robot_radius = robot_radius
        self.on_plan = on_plan
        self.route_m = 0.0  # [m] the route's length as it stands: along it so far + the plan
        self.replan = scenario.replan
        self.goal = np.asarray(scenario.goal, dtype=float)
        self._goal_x, self._goal_y = self.goal.tolist()
        self._map = world_footprint(scenario.world)  # what the robot's map has
        check_robot_fits(scenario, self._map, robot_radius)
        self.controller = build_controller(scenario, wheel_base, dt)
        self.plans: list[PlanRecord] = []
        self.cspace: ConfigurationSpace | None = None
        self.planner: Planner | None = None
        start = np.asarray(scenario.start[:2], dtype=float)
        if scenario.waypoints:
            route = np.array(scenario.route, dtype=float)
            self.route_length = path_length(np.array([scenario.start[:2], *scenario.route]))
            self.route_m = self.route_length
        else:
            self.cspace = configuration_space(scenario, robot_radius)
            check_plannable(scenario, self.cspace)
            self.planner = build_planner(scenario, self.cspace)
            first = self._plan(0.0, scenario.start[:2])
            if first is None:
                raise ConfigError(scenario.path, "planner", f"{scenario.planner.spec.name} "
                                  "found no path from the start to the goal")
            route = first.path[1:] if len(first.path) > 1 else first.path  # at the goal
            self.route_length = self.route_m = first.length
        self.controller.follow(route, start)
        self.wheel_base = wheel_base
        self.arrived_at: float | None = None  # [s]
        self._best_to_goal, self._best_at = np.inf, 0.0
        self.lidar_offset = (0.0, 0.0)  # [m] the lidar's mount in the base frame (nominal)
        self.blocked_since: float | None = None  # [s] something off the map in the way since
        self.blocking = np.zeros((0, 2))  # [m] where the scan last saw it
        self.waits: list[tuple[float, float]] = []  # [s] each time it stood blocked: from, to
        self._tried_around = 0.0  # [s] when it last tried to plan around what blocks it

    def _plan(self, t: float, here: tuple[float, float]) -> Plan | None:
        """A plan from ``here`` (recorded), or None if the planner found no exact path."""
        spec = self.scenario.planner.spec
        along = self.along(here) if self.plans else 0.0
        if self.on_plan is not None:
            self.on_plan(t, along, self.route_m)
        began = time.perf_counter()
        assert self.planner is not None  # built for every route that is planned
        plan = self.planner.plan(here, self.scenario.goal, plan_seed(self.seed, len(self.plans)))
        problem = plan_problem(plan)
        if problem is not None:
            raise ConfigError(self.scenario.path, "planner", f"{spec.name}'s plan() returned "
                              f"{problem}")
        if not plan.exact:
            return None
        self.plans.append(PlanRecord(t, plan, spec.name, time.perf_counter() - began))
        self.route_m = along + plan.length
        return plan

    def along(self, position: Sequence[float] | Array) -> float:
        """How far [m] ``position`` is along the route, 0 to :attr:`route_m`: the route's
        length less what is still to drive (to the controller's next waypoint, then on)."""
        ahead = self.controller.remaining()[1:]
        to_go = math.hypot(float(position[0]) - float(ahead[0][0]),
                           float(position[1]) - float(ahead[0][1])) + path_length(ahead)
        return min(max(self.route_m - to_go, 0.0), self.route_m)

    @property
    def target(self) -> Array:
        """The point [m] the controller steered for at its last step."""
        return np.asarray(self.controller.target, dtype=float)

    def finished(self, t: float) -> bool:
        """Whether the robot has stopped at the goal (by its estimate); notes when it arrived."""
        if self.controller.arrived and self.arrived_at is None:
            self.arrived_at = t
        return bool(self.controller.stopped)

    def step(self, t: float, estimate: Array) -> tuple[float, float]:
        """Replan if the policy says so, then the controller's wheel speeds [m/s]; while
        something off the map stands in the way (:meth:`see`), brake and wait, and each time
        it has stood there another ``blocked_replan_s``, try to plan around it."""
        if self.blocked_since is not None:
            self._best_at = t  # waiting is not stalling
            waited = t - max(self.blocked_since, self._tried_around)
            if (waited >= self.replan.blocked_s and self.cspace is not None
                    and len(self.plans) <= self.replan.max_replans):
                self._tried_around = t  # again after as long, if it is still blocked
                self._plan_around(t, estimate)
            else:
                brake = getattr(self.controller, "brake", None)
                wheels = brake() if callable(brake) else (0.0, 0.0)
                return float(wheels[0]), float(wheels[1])
        if (self.cspace is not None and not self.controller.arrived
                and len(self.plans) <= self.replan.max_replans):
            self._maybe_replan(t, estimate)
        v_left, v_right = self.controller.step(estimate)
        return float(v_left), float(v_right)

    def see(self, t: float, angles: Array, ranges: Array, hit: NDArray[np.bool_],
            estimate: Array) -> None:
        """A scan as the robot has it (its rays' angles [rad] and ranges [m], which returned
        something) seen from the ``estimate``: blocked while any return the map does not
        explain (:func:`unmapped_returns`) lies on the route ahead (:func:`in_the_way`),
        with ``stop_for_unmapped``."""
        if not self.replan.stop_for_unmapped or self.controller.arrived:
            return
        points = unmapped_returns(angles, ranges, hit, estimate, self.lidar_offset, self._map)
        ahead = np.vstack([np.asarray(estimate[:2], dtype=float)[None],
                           self.controller.remaining()[1:]])
        reach = self.robot_radius + self.scenario.planner.margin
        blocking = in_the_way(points, ahead, reach, self.replan.lookahead)
        if len(blocking):
            if self.blocked_since is None:
                self.blocked_since = t
            self.blocking = blocking
        elif self.blocked_since is not None:
            self.waits.append((self.blocked_since, t))
            self.blocked_since = None

    def stuck(self, t: float) -> bool:
        """Whether it has stood blocked for ``STUCK_TRIES`` tries at planning around: what
        blocks it so long is more likely the map seen from a wrong estimate than anyone in
        the way (the run then has the estimate found again). Forgets the blockage."""
        if (self.blocked_since is None
                or t - self.blocked_since < STUCK_TRIES * self.replan.blocked_s):
            return False
        self.waits.append((self.blocked_since, t))
        self.blocked_since = None
        return True

    def _plan_around(self, t: float, estimate: Array) -> None:
        """Plan from the estimate with what blocks the way as obstacles of the map's."""
        assert self.cspace is not None
        extra = tuple(Circle((float(x), float(y)), BLOCKER_RADIUS_M) for x, y in self.blocking)
        footprint = Footprint(self._map.bounds_min, self._map.bounds_max,
                              self._map.rectangles, self._map.circles + extra)
        cspace = ConfigurationSpace(footprint, self.cspace.inflation, self.cspace.resolution)
        here = (float(estimate[0]), float(estimate[1]))
        if not cspace.is_free(*here):
            return
        planner, self.planner = self.planner, build_planner(self.scenario, cspace)
        try:
            fresh = self._plan(t, here)
        finally:
            self.planner = planner
        if fresh is not None:
            self.controller.follow(fresh.path[1:], np.array(here))

    def hold(self, t: float, since: float) -> tuple[float, float]:
        """The wheel speeds [m/s] of a robot whose estimate was lost at ``since`` [s]: it
        turns on the spot, anticlockwise, by the watchdog's ``look_every_deg`` at
        ``spin_deg_s``, then stands still for ``look_s``, and again; the replanning's clock
        of progress waits."""
        self._best_at = t
        watchdog = self.scenario.estimators.watchdog
        turning = watchdog.look_every / watchdog.spin
        if (t - since) % (turning + watchdog.look_s) >= turning:
            return 0.0, 0.0
        rim = watchdog.spin * self.wheel_base / 2.0
        return -rim, rim

    def _maybe_replan(self, t: float, estimate: Array) -> None:
        assert self.cspace is not None
        to_goal = math.hypot(float(estimate[0]) - self._goal_x, float(estimate[1]) - self._goal_y)
        if to_goal < self._best_to_goal - self.replan.progress:
            self._best_to_goal, self._best_at = to_goal, t
        strayed = distance_to_polyline(estimate[:2], self.controller.remaining()) > \
            self.replan.stray
        stalled = t - self._best_at > self.replan.stall_s
        here = (float(estimate[0]), float(estimate[1]))
        if (strayed or stalled) and self.cspace.is_free(*here):
            fresh = self._plan(t, here)
            if fresh is not None:
                self.controller.follow(fresh.path[1:], np.array(here))
            self._best_to_goal, self._best_at = to_goal, t
