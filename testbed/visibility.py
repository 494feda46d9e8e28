"""The shortest collision-free path in a configuration space, from a visibility graph rather
than a planner: the yardstick the planners are measured against (``benchmarks/planning.py``).

The inflated obstacles, as the planners see them (rectangles grown into rounded rectangles,
circles into larger circles, by the inflation plus the configuration space's interpolation
margin), are replaced by polygons inscribed in them, with their corners on the true boundary;
the shortest path among those polygons (a visibility graph over their
corners, with Dijkstra) is never longer than the shortest path among the true shapes, so a
planned path's length over it is, if anything, pessimistic for the planner. It falls short of
the true shortest only along the arcs where a path wraps an obstacle (round a single pole, by
less than 0.5%: ``tests/test_planning.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from testbed.cspace import ConfigurationSpace

Array = NDArray[np.float64]


def inscribed_polygons(cspace: ConfigurationSpace, arc_points: int = 3,
                       circle_points: int = 8) -> list[Array]:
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


def _cross(o: Array, a: Array, b: Array) -> Array:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0])


def shortest_path_length(cspace: ConfigurationSpace, start: tuple[float, float],
                         goal: tuple[float, float]) -> float:
    """The length [m] of the shortest free path from ``start`` to ``goal`` (inf: none)."""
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
