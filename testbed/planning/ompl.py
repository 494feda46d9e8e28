"""The OMPL planners the testbed ships (the PyPI ``ompl`` 2.x bindings), behind the
:class:`~testbed.planning.base.Planner` protocol.

Our OMPL planners (``rrtstar`` by default; ``informed_rrtstar``, ``bitstar``, ``prmstar``)
check every motion against the precomputed
:class:`~testbed.planning.cspace.ConfigurationSpace`, simplify the path with OMPL's simplifier
and then pull it taut in the same space (:func:`~testbed.planning.base.pull_taut`; ``taut =
false`` leaves it as OMPL gives it). Reproducibility: OMPL's random number generator can be
seeded only once per process, before any sampling. So every plan runs in a forked child process
of its own, which seeds OMPL's RNG with the plan's seed, plans and sends the result back; the
parent process never touches OMPL's RNG. The budget is a number of iterations (a counting
termination condition, polled once an iteration), which gives the same path for the same seed;
a wall-clock budget (``time_s``) is offered too but is not reproducible. The child ends without
tearing down the interpreter, so nanobind's "leaked" complaints about OMPL objects never reach
the output.
"""

from __future__ import annotations

import multiprocessing
from multiprocessing.connection import Connection
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import OmplParams
from testbed.core.processes import end_with_parent
from testbed.planning.base import Plan, PlannerSetup, drop_repeats, pull_taut
from testbed.planning.cspace import ConfigurationSpace

Array = NDArray[np.float64]
PRM_CONNECT_S = 1.0  # [s] PRM* may grow its roadmap this much longer if start and goal are
# not yet connected when its iteration budget runs out (then it is not reproducible)
PLAN_TIMEOUT_S = 600.0  # [s] a planning process that has not answered by then is stopped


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
    if config.informed and ompl_name == "RRTstar" and tuple(start) != tuple(goal):
        # (OMPL's informed sampler has no ellipse to sample in with start and goal one point)
        planner.setInformedSampling(True)
    if hasattr(planner, "setKNearest"):
        planner.setKNearest(config.k_nearest)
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
    edges: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for v in range(data.numVertices()):
        here = _xy(data.getVertex(v).getState())
        edges.extend((here, _xy(data.getVertex(w).getState())) for w in data.getEdges(v))
    del status
    return Plan(path=drop_repeats(np.array(final).reshape(-1, 2)), exact=bool(exact),
                raw=np.array(raw).reshape(-1, 2), tree=np.array(edges).reshape(-1, 2, 2),
                iterations=min(count[0], config.iterations))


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
