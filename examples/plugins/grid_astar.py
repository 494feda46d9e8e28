"""A planner that does not use OMPL: A* on a grid over our configuration space.

The grid's nodes lie ``cell_m`` apart over the world's bounds; a node is usable when the
configuration space says it is free, and an edge to one of its eight neighbours when the whole
segment is free. A* with the Euclidean distance as its heuristic finds the shortest grid path;
then the path is pulled taut: from each waypoint, jump to the farthest later one in free line
of sight. Deterministic, so the seed is not needed.

The scenario names it ``[planner] class = "grid_astar:GridAStar"`` and fills
:class:`GridAStarParams` from the rest of that table.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from testbed.plugins import Plan, PlannerSetup, param, shortcut

NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class GridAStarParams:
    cell_m: float = param(0.05, positive=True, minimum=0.005, doc="grid spacing [m]")
    taut: bool = param(True, doc="pull the grid path taut by line of sight")


class GridAStar:
    """A* over an 8-connected grid of the configuration space's free points."""

    def __init__(self, setup: PlannerSetup, params: GridAStarParams) -> None:
        self.cspace = setup.cspace
        self.params = params
        self.origin = np.asarray(self.cspace.footprint.bounds_min, dtype=float)
        span = np.asarray(self.cspace.footprint.bounds_max) - self.origin
        self.shape = tuple(int(n) for n in np.floor(span / params.cell_m) + 1)

    def _point(self, node: tuple[int, int]) -> tuple[float, float]:
        return (float(self.origin[0] + node[0] * self.params.cell_m),
                float(self.origin[1] + node[1] * self.params.cell_m))

    def _nearest_free(self, xy: tuple[float, float]) -> tuple[int, int] | None:
        """The free node nearest ``xy`` that a free segment joins to it."""
        guess = np.round((np.asarray(xy) - self.origin) / self.params.cell_m).astype(int)
        candidates = [(int(guess[0]) + di, int(guess[1]) + dj)
                      for di in range(-2, 3) for dj in range(-2, 3)]
        candidates.sort(key=lambda n: math.dist(self._point(n), xy))
        for node in candidates:
            if (0 <= node[0] < self.shape[0] and 0 <= node[1] < self.shape[1]
                    and self.cspace.segment_free(xy, self._point(node))):
                return node
        return None

    def plan(self, start: tuple[float, float], goal: tuple[float, float], seed: int) -> Plan:
        first, last = self._nearest_free(start), self._nearest_free(goal)
        if first is None or last is None:
            return Plan(path=np.array([start]), exact=False)
        goal_point = self._point(last)
        frontier = [(math.dist(self._point(first), goal_point), 0.0, first)]
        came_from: dict[tuple[int, int], tuple[int, int] | None] = {first: None}
        cost = {first: 0.0}
        expanded = 0
        while frontier:
            _, so_far, node = heapq.heappop(frontier)
            if so_far > cost[node]:
                continue  # a stale entry
            expanded += 1
            if node == last:
                break
            here = self._point(node)
            for di, dj in NEIGHBOURS:
                nxt = (node[0] + di, node[1] + dj)
                if not (0 <= nxt[0] < self.shape[0] and 0 <= nxt[1] < self.shape[1]):
                    continue
                there = self._point(nxt)
                step = math.hypot(di, dj) * self.params.cell_m
                if so_far + step >= cost.get(nxt, math.inf):
                    continue
                if not self.cspace.segment_free(here, there):
                    continue
                cost[nxt] = so_far + step
                came_from[nxt] = node
                heapq.heappush(frontier, (cost[nxt] + math.dist(there, goal_point), cost[nxt],
                                          nxt))
        if last not in came_from:
            return Plan(path=np.array([start]), exact=False, iterations=expanded)
        nodes = [last]
        while (previous := came_from[nodes[-1]]) is not None:
            nodes.append(previous)
        raw = [start, *(self._point(n) for n in reversed(nodes)), goal]
        path = shortcut(raw, self.cspace.segment_free) if self.params.taut else raw
        return Plan(path=np.array(path), exact=True, raw=np.array(raw), iterations=expanded)
