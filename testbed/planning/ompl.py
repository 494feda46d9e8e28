"""Planners: the protocol, and the OMPL planners the testbed ships (the PyPI ``ompl`` 2.x
bindings).

A planner is built once per run by its factory, ``factory(setup)`` or ``factory(setup,
params)`` (:mod:`testbed.config.registry`), with a :class:`PlannerSetup` holding the run's
configuration space, and then asked ``plan(start, goal, seed) -> Plan`` for the first plan and
every replan. It must check motions against the configuration space it was given, never by
stepping physics, and give the same path for the same seed.

Our OMPL planners (``rrtstar`` by default; ``informed_rrtstar``, ``bitstar``, ``prmstar``)
check every motion against the precomputed
:class:`~testbed.planning.cspace.ConfigurationSpace`, simplify the path with OMPL's simplifier and
then pull it taut in the same space (:func:`pull_taut`; ``taut = false`` leaves it as OMPL
gives it). Reproducibility: OMPL's random number generator
can be seeded only once per process, before any sampling. So every plan runs in a forked child
process of its own, which seeds OMPL's RNG with the plan's seed, plans and sends the result
back; the parent process never touches OMPL's RNG. The budget is a number of iterations (a
counting termination condition, polled once an iteration), which gives the same path for the
same seed; a wall-clock budget (``time_s``) is offered too but is not reproducible. The child
ends without tearing down the interpreter, so nanobind's "leaked" complaints about OMPL objects
never reach the output.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import OmplParams
from testbed.core.geometry import path_length
from testbed.core.processes import end_with_parent
from testbed.planning.cspace import ConfigurationSpace

Array = NDArray[np.float64]
PRM_CONNECT_S = 1.0  # [s] PRM* may grow its roadmap this much longer if start and goal are
# not yet connected when its iteration budget runs out (then it is not reproducible)
PLAN_TIMEOUT_S = 600.0  # [s] a planning process that has not answered by then is stopped
TAUT_SLACK = 0.002  # [m] clearance a taut path keeps beyond what the configuration space
# needs, so that a segment it makes stays free however it is split or whichever end it is
# checked from
TAUT_MIN_SEGMENT = 0.02  # [m] a taut path's segments are split no finer than twice this
TAUT_ROUNDS = 60  # at most this many rounds of pulling
TAUT_TOLERANCE = 1e-4  # [m] stop when a round shortens the path by less
TAUT_BISECTIONS = 8  # halvings of a vertex's move that an obstacle blocks


def _no_tree() -> Array:
    return np.zeros((0, 2, 2))


@dataclass(frozen=True)
class Plan:
    """A planned path, and what a planner may tell of how it was found."""

    path: Array  # (n, 2) [m] the waypoints handed to the controller, start first, goal last
    exact: bool = True  # the path reaches the goal (not merely the closest point found)
    raw: Array | None = None  # (m, 2) [m] before simplification; None: the same as path
    tree: Array = field(default_factory=_no_tree)  # (k, 2, 2) [m] tree or roadmap edges
    iterations: int = 0  # what the planner counts as its effort

    @property
    def length(self) -> float:
        return path_length(self.path)

    @property
    def raw_length(self) -> float:
        return path_length(self.path if self.raw is None else self.raw)


@dataclass(frozen=True)
class PlannerSetup:
    """What the run gives a planner."""

    cspace: ConfigurationSpace  # free space for the robot's centre; check motions against it


class Planner(Protocol):
    def plan(self, start: tuple[float, float], goal: tuple[float, float], seed: int) -> Plan:
        """A path from ``start`` to ``goal`` [m]; ``seed`` (31 bits) for any random draws."""
        ...


def plan_seed(seed: int, index: int) -> int:
    """The planner's seed for the ``index``-th plan of a run with ``seed`` (positive, 31 bits)."""
    return (seed * 1_000_003 + index * 7_919) % 2_147_483_646 + 1


def _xy(state: Any) -> tuple[float, float]:
    return float(state[0]), float(state[1])


def _plan_here(cspace: ConfigurationSpace, start: tuple[float, float],
               goal: tuple[float, float], ompl_name: str, config: OmplParams, seed: int) -> Plan:
    """Plan in this process; OMPL's RNG must not have been seeded or used here yet."""
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    ou.RNG.setSeed(seed)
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
    planner = getattr(og, ompl_name)(si)
    if config.range_m > 0 and hasattr(planner, "setRange"):
        planner.setRange(config.range_m)
    planner.setProblemDefinition(problem)
    planner.setup()
    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > config.iterations

    budget = (ob.timedPlannerTerminationCondition(config.time_s) if config.time_s > 0
              else ob.PlannerTerminationCondition(done))
    if ompl_name == "PRMstar":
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
        if config.taut and exact:
            final = pull_taut(np.array(final), cspace).tolist()
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    edges = []
    for v in range(data.numVertices()):
        here = _xy(data.getVertex(v).getState())
        edges.extend((here, _xy(data.getVertex(w).getState())) for w in data.getEdges(v))
    del status
    return Plan(path=_dedupe(np.array(final).reshape(-1, 2)), exact=bool(exact),
                raw=np.array(raw).reshape(-1, 2), tree=np.array(edges).reshape(-1, 2, 2),
                iterations=min(count[0], config.iterations))


def shortcut(points: list[tuple[float, float]],
             free: Callable[[tuple[float, float], tuple[float, float]], bool],
             ) -> list[tuple[float, float]]:
    """The path with every vertex dropped that a straight, free segment can skip: from each
    kept vertex on, the farthest one it sees directly is the next."""
    kept = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not free(points[i], points[j]):
            j -= 1
        kept.append(points[j])
        i = j
    return kept


def pull_taut(path: Array, cspace: ConfigurationSpace) -> Array:
    """The path (n, 2) pulled taut like a string in the configuration space: it keeps its ends
    and the side it passes each obstacle on, and comes out locally shortest, wrapping the
    obstacles it touches in straight lines and short chords.

    Each round moves every inner vertex, in order, towards the midpoint of its neighbours
    (which never lengthens the path), as far as both its segments stay free with TAUT_SLACK
    to spare: the whole way if it can, else as far as TAUT_BISECTIONS halvings find, or
    along one of its segments if that shortens the path more. The segments beside a vertex
    that an obstacle stopped are then split in two, down to TAUT_MIN_SEGMENT, so that the path
    can bend around the obstacle. It stops when a round gains less than TAUT_TOLERANCE.
    Vertices that a free segment can skip are dropped before and after.

    Every segment a move or a skip makes is free with the slack to spare, so that it stays
    free however it is split later; a segment is split only where both halves are free.
    """
    def free(a: tuple[float, float], b: tuple[float, float]) -> bool:
        return cspace.segment_free(a, b, TAUT_SLACK)

    def farthest(before: tuple[float, float], vertex: tuple[float, float],
                 after: tuple[float, float], target: tuple[float, float],
                 ) -> tuple[tuple[float, float], bool]:
        """The vertex moved towards ``target`` as far as its two segments stay free, and
        whether it went the whole way."""
        (vx, vy), (tx, ty) = vertex, target
        moved = target
        if free(before, moved) and free(moved, after):
            return moved, True
        lo, hi = 0.0, 1.0  # the share of the move known free, and one known blocked
        for _halving in range(TAUT_BISECTIONS):
            t = 0.5 * (lo + hi)
            moved = (vx + t * (tx - vx), vy + t * (ty - vy))
            if free(before, moved) and free(moved, after):
                lo = t
            else:
                hi = t
        return (vx + lo * (tx - vx), vy + lo * (ty - vy)), False

    def detour(before: tuple[float, float], vertex: tuple[float, float],
               after: tuple[float, float]) -> float:
        return (math.hypot(vertex[0] - before[0], vertex[1] - before[1])
                + math.hypot(after[0] - vertex[0], after[1] - vertex[1]))

    points = shortcut([(float(x), float(y)) for x, y in path], free)
    length = path_length(np.array(points))
    for _ in range(TAUT_ROUNDS):
        stopped = set()
        for i in range(1, len(points) - 1):
            before, vertex, after = points[i - 1], points[i], points[i + 1]
            middle = (0.5 * (before[0] + after[0]), 0.5 * (before[1] + after[1]))
            moved, whole = farthest(before, vertex, after, middle)
            if not whole:
                # stopped short: sliding along either segment towards its other end (at most
                # half way) shortens the path too, and may go further
                stopped.add(i)
                slides = [farthest(before, vertex, after, (0.5 * (vertex[0] + end[0]),
                                                           0.5 * (vertex[1] + end[1])))[0]
                          for end in (before, after)]
                moved = min([moved, *slides], key=lambda w: detour(before, w, after))
            points[i] = moved
        split = [points[0]]
        for i in range(1, len(points)):
            a, b = points[i - 1], points[i]
            middle = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
            if ((i in stopped or i - 1 in stopped)
                    and math.hypot(b[0] - a[0], b[1] - a[1]) > 2 * TAUT_MIN_SEGMENT
                    and cspace.segment_free(a, middle) and cspace.segment_free(middle, b)):
                split.append(middle)
            split.append(b)
        points = split
        shorter = path_length(np.array(points))
        gain, length = length - shorter, shorter
        if gain < TAUT_TOLERANCE:
            break
    return np.array(shortcut(points, free))


def _dedupe(points: Array, tolerance: float = 1e-6) -> Array:
    """Drop waypoints that repeat the one before them."""
    if len(points) < 2:
        return points
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > tolerance])
    return points[keep]


def _child(conn: Connection, cspace: ConfigurationSpace, start: tuple[float, float],
           goal: tuple[float, float], ompl_name: str, config: OmplParams, seed: int) -> None:
    end_with_parent()
    try:
        conn.send(("ok", _plan_here(cspace, start, goal, ompl_name, config, seed)))
    except BaseException as err:  # reported to the parent, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
    finally:
        conn.close()


class OmplPlanner:
    """An OMPL planner over the configuration space, each plan in a forked, seeded process."""

    ompl_name: ClassVar[str]  # the class in ompl.geometric

    def __init__(self, setup: PlannerSetup, params: OmplParams) -> None:
        self.cspace = setup.cspace
        self.params = params

    def plan(self, start: tuple[float, float], goal: tuple[float, float], seed: int) -> Plan:
        """Plan from ``start`` to ``goal`` in a forked process seeded with ``seed``."""
        context = multiprocessing.get_context("fork")
        receive, send = context.Pipe(duplex=False)
        child = context.Process(target=_child, args=(send, self.cspace, start, goal,
                                                     self.ompl_name, self.params, seed),
                                daemon=True)
        child.start()
        send.close()
        wait = PLAN_TIMEOUT_S + self.params.time_s
        try:
            if receive.poll(wait):
                status, payload = receive.recv()
            else:
                child.kill()
                status, payload = "error", f"no answer from the planning process in {wait:.0f} s"
        except EOFError:
            child.join()
            status, payload = "error", f"the planning process died (exit code {child.exitcode})"
        except BaseException:  # interrupted: the child goes with the call
            child.kill()
            raise
        finally:
            child.join(timeout=5.0)
            if child.is_alive():
                child.kill()
                child.join()
        if status != "ok":
            raise RuntimeError(f"planning failed: {payload}")
        result: Plan = payload
        return result


class RRTstar(OmplPlanner):
    """OMPL's RRT* (the paper's planner), its longest edge ``range_m``."""

    ompl_name = "RRTstar"


class InformedRRTstar(OmplPlanner):
    """OMPL's Informed RRT*: RRT* that samples only where a shorter path could still lie."""

    ompl_name = "InformedRRTstar"


class BITstar(OmplPlanner):
    """OMPL's Batch Informed Trees."""

    ompl_name = "BITstar"


class PRMstar(OmplPlanner):
    """OMPL's PRM*: a roadmap grown for the budget, then searched."""

    ompl_name = "PRMstar"
