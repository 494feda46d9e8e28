"""How close the planners come to the shortest path, and how long they take.

Run on demand: ``python benchmarks/planning.py [--runs N] [--budget S]``. For every shipped
route it computes the shortest collision-free path in the same inflated footprint with a
visibility graph (below), then plans each route ``runs`` times with each registered planner
under a wall-clock budget (default 1 s) with simplification, and prints the planned length
divided by the shortest, and the planning time, per planner: median over runs and routes, and
the worst. Goal for RRT*: within 2% of the shortest at the median, 5% at worst.

The shortest path: the inflated obstacles, as the planners see them (rectangles grown into
rounded rectangles, circles into larger circles, by the inflation plus the configuration
space's interpolation margin), are replaced by polygons inscribed in them, with their corners
on the true boundary; the shortest path among those polygons (a visibility graph over their
corners, with Dijkstra) is never longer than the shortest path among the true shapes, so the
ratios printed are, if anything, pessimistic for the planners.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from testbed import registry, resources
from testbed.loop.navigation import configuration_space
from testbed.planning import PlannerSetup, plan_seed
from testbed.registry import PLANNERS
from testbed.scenario import find_scenario, load_scenario

ROBOT_RADIUS = 0.0427  # [m] diffbot's, as PyBullet reports it


def inscribed_polygons(cspace, arc_points: int = 3, circle_points: int = 8) -> list[np.ndarray]:
    """Polygons (k, 2), counter-clockwise, inscribed in the obstacles inflated as the planners
    see them (the inflation plus the configuration space's interpolation margin)."""
    r = cspace.inflation + cspace.margin
    polygons = []
    for rect in cspace.footprint.rectangles:
        hx, hy = rect.half_extents
        pts = []
        for cx, cy, a0 in ((hx, hy, 0.0), (-hx, hy, 0.5 * math.pi), (-hx, -hy, math.pi),
                           (hx, -hy, 1.5 * math.pi)):
            for a in np.linspace(a0, a0 + 0.5 * math.pi, arc_points):
                pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
        c, s = math.cos(rect.yaw), math.sin(rect.yaw)
        polygons.append(np.array(pts) @ np.array([[c, s], [-s, c]]) + np.asarray(rect.center))
    for k, circle in enumerate(cspace.footprint.circles):
        # each polygon turned its own way, so that no straight lane of poles lines up corners
        twist = (0.13 + 0.618 * k) % (2 * math.pi / circle_points)
        a = twist + np.linspace(0, 2 * math.pi, circle_points, endpoint=False)
        radius = circle.radius + r
        polygons.append(np.column_stack([circle.center[0] + radius * np.cos(a),
                                         circle.center[1] + radius * np.sin(a)]))
    return polygons


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0])


def shortest_path_length(cspace, start, goal) -> float:
    polygons = inscribed_polygons(cspace)
    nodes = np.concatenate([np.array([start, goal]), *polygons])
    owner = np.concatenate([[-1, -1], *[np.full(len(p), i) for i, p in enumerate(polygons)]])
    corner = np.concatenate([[0, 0], *[np.arange(len(p)) for p in polygons]])
    edges_a = np.concatenate([p for p in polygons])
    edges_b = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
    lo, hi = np.asarray(cspace.footprint.bounds_min), np.asarray(cspace.footprint.bounds_max)
    grown = cspace.inflation + cspace.margin
    inside = np.all((nodes >= lo + grown) & (nodes <= hi - grown), axis=1)
    # corners lie on their own obstacle's grown boundary; one that lies inside another
    # (overlapping) obstacle is no waypoint: drop it
    inside &= cspace.footprint.distance(nodes) >= grown - 1e-9
    n = len(nodes)
    rows, cols, weights = [], [], []
    for i in range(n):
        if not inside[i]:
            continue
        j = np.arange(i + 1, n)
        j = j[inside[j]]
        a = np.broadcast_to(nodes[i], (len(j), 2))[:, None, :]
        b = nodes[j][:, None, :]
        # proper crossings of any polygon edge (touching at shared corners allowed)
        d1 = _cross(a, b, edges_a[None])
        d2 = _cross(a, b, edges_b[None])
        d3 = _cross(edges_a[None], edges_b[None], a)
        d4 = _cross(edges_a[None], edges_b[None], b)
        eps = 1e-12
        # a crossing of an edge, or a pass through one of its corners on the way from one side
        # of it to the other (the segment's own ends may lie on an edge: that is touching)
        crossing = ((d1 * d2) <= eps) & ((d3 * d4) < -eps)
        blocked = crossing.any(axis=1)
        # two corners of one convex polygon see each other only along its own edges
        same = (owner[j] == owner[i]) & (owner[i] >= 0)
        if same.any():
            size = len(polygons[owner[i]])
            apart = np.abs(corner[j] - corner[i])
            blocked |= same & (apart != 1) & (apart != size - 1)
        ok = j[~blocked]
        rows.extend([i] * len(ok))
        cols.extend(ok)
        weights.extend(np.linalg.norm(nodes[ok] - nodes[i], axis=1))
    graph = csr_matrix((weights, (rows, cols)), shape=(n, n))
    distance = dijkstra(graph, directed=False, indices=0)
    return float(distance[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--budget", type=float, default=1.0, help="seconds per plan")
    args = parser.parse_args()
    routes = []
    for name in resources.shipped_names("scenario"):
        scenario = load_scenario(find_scenario(name))
        cspace = configuration_space(scenario, ROBOT_RADIUS)
        began = time.perf_counter()
        best = shortest_path_length(cspace, scenario.start[:2], scenario.goal)
        print(f"{name:<13} shortest {best:.3f} m (visibility graph, "
              f"{time.perf_counter() - began:.1f} s)", flush=True)
        routes.append((name, scenario, cspace, best))
    print(f"\n{args.runs} runs a route, {args.budget:g} s budget, simplified")
    print(f"{'planner':<17} {'median ratio':>12} {'worst ratio':>11} {'median s':>9}")
    for name in PLANNERS.shipped:
        ratios, seconds = [], []
        factory = PLANNERS.resolve(name, None, Path.cwd()).factory
        for _, scenario, cspace, best in routes:
            params = dataclasses.replace(scenario.planner.spec.params, time_s=args.budget)
            planner = registry.build(factory, PlannerSetup(cspace), params)
            for run in range(args.runs):
                began = time.perf_counter()
                result = planner.plan(scenario.start[:2], scenario.goal, plan_seed(run, 0))
                seconds.append(time.perf_counter() - began)
                ratios.append(result.length / best if result.exact else math.inf)
        print(f"{name:<17} {statistics.median(ratios):>12.4f} {max(ratios):>11.4f} "
              f"{statistics.median(seconds):>9.2f}", flush=True)


if __name__ == "__main__":
    main()
