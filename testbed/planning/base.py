"""What a planner is and gets: the protocol a plug-in meets, the run's set-up and the plan it
returns, and two ways to tidy a path in the configuration space that any planner may use.

A planner is built once per run by its factory, ``factory(setup)`` or ``factory(setup,
params)`` (:mod:`testbed.config.registry`), with a :class:`PlannerSetup` holding the run's
configuration space, and then asked ``plan(start, goal, seed) -> Plan`` for the first plan and
every replan. It must check motions against the configuration space it was given, never by
stepping physics, and give the same path for the same seed. The OMPL planners the testbed
ships are :mod:`testbed.planning.ompl`'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from testbed.core.geometry import path_length
from testbed.planning.cspace import ConfigurationSpace

Array = NDArray[np.float64]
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
    """A path planner: what a plug-in planner must have.

    A factory builds it once per run, ``factory(setup)`` or ``factory(setup, params)``, with
    a :class:`PlannerSetup`; the run then calls :meth:`plan` for the first plan and each
    replan (from the in-loop estimate, when the robot strays or stalls).

    Methods
    -------
    plan(start, goal, seed) -> Plan
        A path from ``start`` to ``goal`` (x, y [m]), checked against ``setup.cspace`` (never
        by stepping physics). ``seed`` is a positive 31-bit integer, different for each plan
        of a run: draw every random number from it, so that the same seed gives the same
        path. Return a :class:`Plan` whose ``path`` is an (n, 2) array of finite points,
        start first and goal last; if no path reaches the goal, return the best found with
        ``exact=False`` (the run reports it and drives to where it ends). Raise an exception
        only for a fault of the planner's own: the run reports it as the plug-in's error.
    """

    def plan(self, start: tuple[float, float], goal: tuple[float, float], seed: int) -> Plan:
        """A path from ``start`` to ``goal`` [m]; ``seed`` (31 bits) for any random draws."""
        ...


def plan_seed(seed: int, index: int) -> int:
    """The planner's seed for the ``index``-th plan of a run with ``seed`` (positive, 31 bits)."""
    return (seed * 1_000_003 + index * 7_919) % 2_147_483_646 + 1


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


def drop_repeats(points: Array, tolerance: float = 1e-6) -> Array:
    """Drop waypoints that repeat the one before them."""
    if len(points) < 2:
        return points
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > tolerance])
    return points[keep]
