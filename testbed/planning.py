"""Path planning with OMPL (the PyPI ``ompl`` 2.x bindings) over a configuration space.

``plan(cspace, start, goal, config, seed) -> Plan`` plans a 2-D path with the planner the
config names (``rrtstar`` by default; ``informed_rrtstar``, ``bitstar``, ``prmstar``), checking
every motion against the precomputed :class:`~testbed.cspace.ConfigurationSpace`, never by
stepping physics.

Reproducibility: OMPL's random number generator can be seeded only once per process, before
any sampling. So every plan runs in a forked child process of its own, which seeds OMPL's RNG
with the plan's seed, plans and sends the result back; the parent process never touches OMPL's
RNG. The budget is a number of iterations (a counting termination condition, polled once an
iteration), which gives the same path for the same seed; a wall-clock budget (``time_s``) is
offered too but is not reproducible. The child ends without tearing down the interpreter, so
nanobind's "leaked" complaints about OMPL objects never reach the output.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.cspace import ConfigurationSpace
from testbed.errors import TestbedError

Array = NDArray[np.float64]
PLANNERS = {"rrtstar": "RRTstar", "informed_rrtstar": "InformedRRTstar", "bitstar": "BITstar",
            "prmstar": "PRMstar"}
PRM_CONNECT_S = 1.0  # [s] PRM* may grow its roadmap this much longer if start and goal are
# not yet connected when its iteration budget runs out (then it is not reproducible)
PLAN_TIMEOUT_S = 600.0  # [s] a planning process that has not answered by then is stopped


@dataclass(frozen=True)
class PlannerConfig:
    name: str = "rrtstar"
    iterations: int = 4000  # counting budget (reproducible)
    time_s: float | None = None  # wall-clock budget instead (not reproducible)
    simplify: bool = True  # OMPL's PathSimplifier.simplifyMax after planning
    margin: float = 0.08  # [m] safety margin beyond the robot's radius
    range: float | None = 1.0  # [m] longest tree edge (RRT* family); None: OMPL's default
    # (a fifth of the space's extent: 1.9 m in the office, where edges that long mostly hit
    # something and RRT* then missed the doors in a few runs of 4000 iterations)


@dataclass(frozen=True)
class Plan:
    """A planned path and what it took to find it."""

    path: Array  # (n, 2) [m] the waypoints handed to the controller, start first
    raw: Array  # (m, 2) [m] the planner's path before simplification
    planner: str
    planning_s: float  # [s] wall time, fork included
    iterations: int
    tree: Array  # (k, 2, 2) [m] the planner's tree or roadmap edges, for the recording
    exact: bool  # the path reaches the goal (not merely the closest point found)

    @property
    def length(self) -> float:
        return polyline_length(self.path)

    @property
    def raw_length(self) -> float:
        return polyline_length(self.raw)


def polyline_length(points: Array) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) if len(points) else 0.0


def plan_seed(seed: int, index: int) -> int:
    """The OMPL seed of the ``index``-th plan of a run with ``seed`` (positive, 31 bits)."""
    return (seed * 1_000_003 + index * 7_919) % 2_147_483_646 + 1


def _xy(state: Any) -> tuple[float, float]:
    return float(state[0]), float(state[1])


def _plan_here(cspace: ConfigurationSpace, start: tuple[float, float],
               goal: tuple[float, float], config: PlannerConfig, seed: int) -> Plan:
    """Plan in this process; OMPL's RNG must not have been seeded or used here yet."""
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    ou.RNG.setSeed(seed)
    began = time.perf_counter()
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for axis in range(2):
        bounds.setLow(axis, float(cspace.footprint.bounds_min[axis]))
        bounds.setHigh(axis, float(cspace.footprint.bounds_max[axis]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: cspace.is_free(s[0], s[1]))

    class SegmentValidator(ob.MotionValidator):
        """Checks a whole motion against the configuration space by sphere tracing."""

        def checkMotion(self, a: Any, b: Any, *last_valid: Any) -> bool:  # noqa: N802
            return cspace.segment_free(_xy(a), _xy(b))

    validator = SegmentValidator(si)
    si.setMotionValidator(validator)
    si.setup()
    a, b = space.allocState(), space.allocState()
    a[0], a[1] = start
    b[0], b[1] = goal
    problem = ob.ProblemDefinition(si)
    problem.setStartAndGoalStates(a, b)
    problem.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = getattr(og, PLANNERS[config.name])(si)
    if config.range is not None and hasattr(planner, "setRange"):
        planner.setRange(config.range)
    planner.setProblemDefinition(problem)
    planner.setup()
    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > config.iterations

    budget = (ob.timedPlannerTerminationCondition(config.time_s) if config.time_s is not None
              else ob.PlannerTerminationCondition(done))
    if config.name == "prmstar":
        # PRM's solve checks for a solution in a thread of its own, which would wait forever
        # for the GIL to call a Python termination condition: grow the roadmap here, then let
        # solve only connect start and goal, under conditions that live in C++
        planner.constructRoadmap(budget)
        status = planner.solve(ob.plannerOrTerminationCondition(
            ob.exactSolnPlannerTerminationCondition(problem),
            ob.timedPlannerTerminationCondition(PRM_CONNECT_S)))
    else:
        status = planner.solve(budget)
    found = problem.hasSolution()
    exact = found and not problem.hasApproximateSolution()
    raw: list[tuple[float, float]] = []
    final: list[tuple[float, float]] = []
    if found:
        path = problem.getSolutionPath()
        raw = [_xy(s) for s in path.getStates()]
        if config.simplify:
            og.PathSimplifier(si).simplifyMax(path)
        final = [_xy(s) for s in path.getStates()]
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    edges = []
    for v in range(data.numVertices()):
        here = _xy(data.getVertex(v).getState())
        edges.extend((here, _xy(data.getVertex(w).getState())) for w in data.getEdges(v))
    del status
    return Plan(path=_dedupe(np.array(final).reshape(-1, 2)), raw=np.array(raw).reshape(-1, 2),
                planner=config.name, planning_s=time.perf_counter() - began,
                iterations=min(count[0], config.iterations), tree=np.array(edges).reshape(-1, 2, 2),
                exact=bool(exact))


def _dedupe(points: Array, tolerance: float = 1e-6) -> Array:
    """Drop waypoints that repeat the one before them."""
    if len(points) < 2:
        return points
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > tolerance])
    return points[keep]


def _child(conn: Connection, cspace: ConfigurationSpace, start: tuple[float, float],
           goal: tuple[float, float], config: PlannerConfig, seed: int) -> None:
    try:
        conn.send(("ok", _plan_here(cspace, start, goal, config, seed)))
    except BaseException as err:  # reported to the parent, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
    finally:
        conn.close()


def plan(cspace: ConfigurationSpace, start: tuple[float, float], goal: tuple[float, float],
         config: PlannerConfig, seed: int) -> Plan:
    """Plan from ``start`` to ``goal`` in a forked process seeded with ``seed``."""
    if config.name not in PLANNERS:
        raise TestbedError(f"unknown planner {config.name!r}; known: {', '.join(PLANNERS)}")
    began = time.perf_counter()
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(send, cspace, start, goal, config, seed),
                            daemon=True)
    child.start()
    send.close()
    wait = PLAN_TIMEOUT_S + (config.time_s or 0.0)
    try:
        if receive.poll(wait):
            status, payload = receive.recv()
        else:
            child.kill()
            status, payload = "error", f"no answer from the planning process in {wait:.0f} s"
    except EOFError:
        status, payload = "error", f"the planning process died (exit code {child.exitcode})"
    child.join()
    if status != "ok":
        raise RuntimeError(f"planning failed: {payload}")
    result: Plan = payload
    return Plan(path=result.path, raw=result.raw, planner=result.planner,
                planning_s=time.perf_counter() - began, iterations=result.iterations,
                tree=result.tree, exact=result.exact)


def inflated_outlines(cspace: ConfigurationSpace, points_per_arc: int = 8) -> list[Array]:
    """Outlines (closed polylines) of the obstacles grown by the inflation: rounded rectangles
    and larger circles, for drawing the configuration space."""
    r = cspace.inflation
    outlines = []
    for rect in cspace.footprint.rectangles:
        hx, hy = rect.half_extents
        pts = []
        for cx, cy, start_angle in ((hx, hy, 0.0), (-hx, hy, 0.5 * math.pi),
                                    (-hx, -hy, math.pi), (hx, -hy, 1.5 * math.pi)):
            for a in np.linspace(start_angle, start_angle + 0.5 * math.pi, points_per_arc):
                pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
        local = np.array(pts + pts[:1])
        c, s = math.cos(rect.yaw), math.sin(rect.yaw)
        outlines.append(local @ np.array([[c, s], [-s, c]]) + np.asarray(rect.center))
    for circle in cspace.footprint.circles:
        a = np.linspace(0, 2 * math.pi, 4 * points_per_arc + 1)
        radius = circle.radius + r
        outlines.append(np.column_stack([circle.center[0] + radius * np.cos(a),
                                         circle.center[1] + radius * np.sin(a)]))
    return outlines
