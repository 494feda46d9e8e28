"""The shortest collision-free path for a disc among a world's obstacles, exactly, from a
visibility graph rather than a planner: the yardstick the planners are measured against
(``benchmarks/planning.py``) and the ``optimal_path_m`` of every run.

Every obstacle grown by the disc's radius is convex and bounded by straight edges and arcs: a
rectangle becomes a rounded rectangle, the hull of four circles at its corners; a circle a
larger circle. The shortest path among such shapes is made of straight segments tangent to
those circles and of arcs along them (the tangent visibility graph), so its nodes are the start,
the goal and the tangent points: from the start and the goal to each circle, and of the four
common tangents of each pair of circles. A segment is an edge if no grown obstacle comes
closer to it than its own circles' radius; an arc between neighbouring tangent points on a
circle is an edge if it lies wholly in free space (it runs along the boundary of its own
obstacle, so it does where no other one overlaps it). Dijkstra on that graph gives the
shortest path's length, exactly up to the floating point, and its polyline (arcs drawn at
2 degrees a point).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from testbed.planning.cspace import ConfigurationSpace
from testbed.worlds.footprint import Footprint, Rectangle, rectangle_distance

Array = NDArray[np.float64]
TOLERANCE = 1e-7  # [m] a tangent touches its circle: distances are compared this loosely
ARC_STEP = math.radians(2.0)
CHUNK = 2048  # segments tested at once (their boxes against every circle's, in one array)
SAMPLES = 7  # points on a segment that are tested first
PAIRS = 50_000  # pairs of circles whose common tangents are made and tested at once


def shortest_path_length(cspace: ConfigurationSpace, start: tuple[float, float],
                         goal: tuple[float, float]) -> float:
    """The length [m] of the shortest free path from ``start`` to ``goal`` in the
    configuration space as the planners see it (its inflation plus its interpolation margin);
    inf if there is none."""
    return shortest_path(cspace.footprint, cspace.inflation + cspace.margin, start, goal)[0]


def shortest_path(footprint: Footprint, clearance: float, start: tuple[float, float],
                  goal: tuple[float, float]) -> tuple[float, Array]:
    """The shortest path [m] for a disc of radius ``clearance`` from ``start`` to ``goal``
    among the footprint's obstacles and inside its bounds, and its polyline (k, 2); inf and
    an empty polyline if there is none (or the start or goal is not free)."""
    lengths, paths = shortest_route(footprint, clearance, [start, goal])
    return lengths[0], paths[0]


def shortest_route(footprint: Footprint, clearance: float,
                   stops: list[tuple[float, float]]) -> tuple[list[float], list[Array]]:
    """The shortest paths from each of ``stops`` to the next (a fixed route's legs), from one
    visibility graph for them all: each leg's length [m] (inf if there is none, or an end is
    not free) and polyline."""
    ends = np.array(stops, dtype=float).reshape(-1, 2)
    n_stops = len(ends)
    centres, radii = _circles(footprint, clearance)
    points, owner = [ends], [np.full(n_stops, -1)]
    pairs: list[tuple[int, int]] = [(a, b) for a in range(n_stops) for b in range(a + 1, n_stops)]
    count = n_stops
    # tangents from every stop to every circle
    for e in range(n_stops):
        for k, (a, b) in enumerate(_point_tangents(ends[e], centres, radii)):
            if a is None:
                continue
            points.append(np.array([a, b]))
            owner.append(np.array([k, k]))
            pairs += [(e, count), (e, count + 1)]
            count += 2
    nodes = np.concatenate(points)
    free = _free_points(footprint, clearance, nodes)
    stop_edges = np.array(pairs, dtype=int).reshape(-1, 2)
    stop_edges = stop_edges[free[stop_edges[:, 0]] & free[stop_edges[:, 1]]]
    edge_blocks = [stop_edges[_free_segments(footprint, clearance, nodes[stop_edges[:, 0]],
                                             nodes[stop_edges[:, 1]])]]
    points, owner = [nodes], [np.concatenate(owner)]
    # the four common tangents of every pair of circles, a batch of pairs at a time, each
    # kept only if it is free: memory goes with the free tangents, not with the square of the
    # number of circles (a world of 1000 boxes asked for 10 GB). Their nodes come in the
    # order a graph of every tangent would number them (the blocked ones left out), so the
    # graph and its shortest paths are the same
    count = len(nodes)
    for a, b, ki, kj in _bitangents(centres, radii):
        keep = _free_points(footprint, clearance, a) & _free_points(footprint, clearance, b)
        a, b, ki, kj = a[keep], b[keep], ki[keep], kj[keep]
        keep = _free_segments(footprint, clearance, a, b)
        a, b, ki, kj = a[keep], b[keep], ki[keep], kj[keep]
        m = len(a)
        if m == 0:
            continue
        block = np.empty((2 * m, 2))
        block[0::2], block[1::2] = a, b
        points.append(block)
        own = np.empty(2 * m, dtype=int)
        own[0::2], own[1::2] = ki, kj
        owner.append(own)
        edge_blocks.append(count + np.arange(2 * m).reshape(m, 2))
        count += 2 * m
    nodes = np.concatenate(points)
    owners = np.concatenate(owner)
    edges = np.concatenate(edge_blocks)
    lengths = list(np.hypot(*(nodes[edges[:, 1]] - nodes[edges[:, 0]]).T))
    rows, cols = list(edges[:, 0]), list(edges[:, 1])
    # a tangent point no free segment reaches is no waypoint: the arcs either side of it
    # join into one, free if both are
    reached = np.zeros(len(nodes), dtype=bool)
    reached[edges.ravel()] = True
    arcs = _arcs(footprint, clearance, nodes, owners, reached, centres, radii)
    for (u, v), (k, _, sweep) in arcs.items():
        if u < v:  # each arc once (it is keyed both ways)
            rows.append(u)
            cols.append(v)
            lengths.append(radii[k] * sweep)
    graph = csr_matrix((np.maximum(lengths, 1e-12), (rows, cols)), shape=(len(nodes),) * 2)
    legs, polylines = [], []
    for leg in range(n_stops - 1):
        if not (free[leg] and free[leg + 1]):  # the stops are the first nodes
            legs.append(math.inf)
            polylines.append(np.zeros((0, 2)))
            continue
        distance, previous = dijkstra(graph, directed=False, indices=leg,
                                      return_predecessors=True)
        if not math.isfinite(distance[leg + 1]):
            legs.append(math.inf)
            polylines.append(np.zeros((0, 2)))
            continue
        legs.append(float(distance[leg + 1]))
        polylines.append(_polyline(nodes, previous, arcs, centres, radii, leg, leg + 1))
    return legs, polylines


def _circles(footprint: Footprint, clearance: float) -> tuple[Array, Array]:
    """The circles whose hulls are the grown obstacles: each rectangle's corners with radius
    ``clearance``, each circle grown by it."""
    centres = [rect.corners() for rect in footprint.rectangles]
    radii = [np.full(4, clearance) for _ in footprint.rectangles]
    if footprint.circles:
        centres.append(np.array([c.center for c in footprint.circles], dtype=float))
        radii.append(np.array([c.radius + clearance for c in footprint.circles]))
    if not centres:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(centres), np.concatenate(radii)


def _point_tangents(p: Array, centres: Array, radii: Array) -> list[tuple[Array | None,
                                                                          Array | None]]:
    """The two points where the tangents from ``p`` touch each circle (None if p is inside)."""
    found: list[tuple[Array | None, Array | None]] = []
    for c, r in zip(centres, radii, strict=True):
        d = math.dist(p, c)
        if d <= r:
            found.append((None, None))
            continue
        base = math.atan2(p[1] - c[1], p[0] - c[0])
        half = math.acos(r / d)
        found.append((c + r * np.array([math.cos(base + half), math.sin(base + half)]),
                      c + r * np.array([math.cos(base - half), math.sin(base - half)])))
    return found


def _bitangents(centres: Array, radii: Array,
                ) -> Iterator[tuple[Array, Array, NDArray[np.int64], NDArray[np.int64]]]:
    """For every pair of circles i < j: the outer and inner common tangents, each as its
    touching points on the first and the second circle and the two circles' indices. In
    batches of at most :data:`PAIRS` pairs: the outer ones on one side for every pair, then on
    the other, then the inner ones likewise; the pairs in the order of ``np.triu_indices``."""
    n = len(radii)
    rows = max(1, PAIRS // max(n, 1))
    for inner in (False, True):
        for sign in (1.0, -1.0):
            for first in range(0, n, rows):
                i, j = np.nonzero(np.arange(n)[None, :] > np.arange(first, min(first + rows, n))
                                  [:, None])
                i += first
                c1, c2, r1, r2 = centres[i], centres[j], radii[i], radii[j]
                delta = c2 - c1
                d = np.hypot(delta[:, 0], delta[:, 1])
                phi = np.arctan2(delta[:, 1], delta[:, 0])
                touch = r1 + r2 if inner else r1 - r2
                ok = d > np.abs(touch) + 1e-12
                beta = np.arccos(np.clip(touch[ok] / d[ok], -1.0, 1.0))
                a1 = phi[ok] + sign * beta
                a2 = a1 + math.pi if inner else a1
                a = c1[ok] + r1[ok, None] * np.column_stack([np.cos(a1), np.sin(a1)])
                b = c2[ok] + r2[ok, None] * np.column_stack([np.cos(a2), np.sin(a2)])
                yield a, b, i[ok], j[ok]


def _free_points(footprint: Footprint, clearance: float, points: Array) -> NDArray[np.bool_]:
    """Points where the disc fits: inside the bounds by ``clearance`` and that far from every
    obstacle (to :data:`TOLERANCE`)."""
    free = footprint.inside_bounds(points, clearance - TOLERANCE)
    # circles of one radius (the poles, mostly): the nearest centre is the one that decides
    by_radius: dict[float, list[tuple[float, float]]] = {}
    for circle in footprint.circles:
        by_radius.setdefault(circle.radius, []).append(circle.center)
    for radius, centres in by_radius.items():
        nearest, _ = cKDTree(np.array(centres, dtype=float)).query(points)
        free &= nearest >= radius + clearance - TOLERANCE
    # only a point in a rectangle's bounding box grown by the clearance can be nearer to it:
    # the points in order of x, each rectangle's from a slice of them
    order = np.argsort(points[:, 0], kind="stable")
    xs, y = points[order, 0], points[:, 1]
    for rect in footprint.rectangles:
        (x0, y0), (x1, y1) = _reach(rect, clearance)
        near = order[np.searchsorted(xs, x0, "left"):np.searchsorted(xs, x1, "right")]
        near = near[free[near] & (y[near] >= y0) & (y[near] <= y1)]
        free[near] = rectangle_distance(rect, points[near]) >= clearance - TOLERANCE
    return free


def _reach(rect: Rectangle, clearance: float) -> tuple[tuple[float, float],
                                                       tuple[float, float]]:
    """The axis-aligned box (lowest and highest corner) outside which every point is more
    than ``clearance`` from the rectangle."""
    corners = rect.corners()
    low, high = corners.min(axis=0) - clearance, corners.max(axis=0) + clearance
    return (float(low[0]), float(low[1])), (float(high[0]), float(high[1]))


def _free_segments(footprint: Footprint, clearance: float, a: Array,
                   b: Array) -> NDArray[np.bool_]:
    """Whether the disc can slide along each segment a-b (both ends free): no obstacle comes
    closer than ``clearance`` to it."""
    # most are blocked somewhere along them: a few points on each, cheaply, turn those away
    fractions = np.linspace(0.0, 1.0, SAMPLES + 2)[1:-1]
    samples = (a[:, None, :] + fractions[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)
    ok: NDArray[np.bool_] = np.asarray(
        _free_points(footprint, clearance, samples).reshape(len(a), SAMPLES).all(axis=1))
    left = np.flatnonzero(ok)
    for s in range(0, len(left), CHUNK):
        some = left[s:s + CHUNK]
        ok[some] = _segments_clear(footprint, clearance, a[some], b[some])
    return ok


def _segments_clear(footprint: Footprint, clearance: float, a: Array,
                    b: Array) -> NDArray[np.bool_]:
    ok = np.ones(len(a), dtype=bool)
    low, high = np.minimum(a, b), np.maximum(a, b)  # each segment's bounding box
    if footprint.circles:
        centres = np.array([c.center for c in footprint.circles], dtype=float)
        reach = np.array([c.radius for c in footprint.circles]) + clearance - TOLERANCE
        # only a circle whose centre is in a segment's box grown by its reach can come
        # nearer than that: the exact distance of those pairs alone
        far = reach.max()
        segment, circle = np.nonzero(
            (centres[None, :, 0] >= low[:, None, 0] - far)
            & (centres[None, :, 0] <= high[:, None, 0] + far)
            & (centres[None, :, 1] >= low[:, None, 1] - far)
            & (centres[None, :, 1] <= high[:, None, 1] + far))
        distance = _point_segment_distance(centres[circle], a[segment], b[segment])
        ok[segment[distance < reach[circle]]] = False
    for rect in footprint.rectangles:
        # only a segment whose box meets the rectangle's reach can come nearer
        (x0, y0), (x1, y1) = _reach(rect, clearance)
        near = np.flatnonzero(ok & (high[:, 0] >= x0) & (low[:, 0] <= x1)
                              & (high[:, 1] >= y0) & (low[:, 1] <= y1))
        ok[near] = _segment_rectangle_distance(rect, a[near], b[near]) >= clearance - TOLERANCE
    return ok


def _point_segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance from points p to segments a-b, broadcast over their leading axes."""
    d = b - a
    length2 = np.sum(d * d, axis=-1)
    t = np.clip(np.sum((p - a) * d, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * d - p, axis=-1)


def _segment_rectangle_distance(rect: Rectangle, a: Array, b: Array) -> Array:
    """Distance from each segment a-b to the (solid) rectangle: 0 where they meet."""
    c, s = math.cos(rect.yaw), math.sin(rect.yaw)
    centre = np.asarray(rect.center)
    turn = np.array([[c, -s], [s, c]])  # world -> the rectangle's frame, as row vectors
    la, lb = (a - centre) @ turn, (b - centre) @ turn
    h = np.asarray(rect.half_extents)
    # they meet if the segment's part inside both slabs is not empty (Liang-Barsky)
    d = lb - la
    t0, t1 = np.zeros(len(a)), np.ones(len(a))
    for axis in range(2):
        moving = np.abs(d[:, axis]) > 1e-15
        with np.errstate(divide="ignore", invalid="ignore"):
            e0 = np.where(moving, (-h[axis] - la[:, axis]) / d[:, axis], -np.inf)
            e1 = np.where(moving, (h[axis] - la[:, axis]) / d[:, axis], np.inf)
        lo, hi = np.minimum(e0, e1), np.maximum(e0, e1)
        still_out = ~moving & (np.abs(la[:, axis]) > h[axis])
        t0 = np.maximum(t0, lo)
        t1 = np.where(still_out, -1.0, np.minimum(t1, hi))
    meets = t0 <= t1
    # apart: the nearest points are an end of the segment or a corner of the rectangle
    ends = np.minimum(_box_distance(la, h), _box_distance(lb, h))
    corners = np.array([[h[0], h[1]], [-h[0], h[1]], [-h[0], -h[1]], [h[0], -h[1]]])
    to_corners = _point_segment_distance(corners[None], la[:, None], lb[:, None]).min(axis=1)
    return np.where(meets, 0.0, np.minimum(ends, to_corners))


def _box_distance(p: Array, h: Array) -> Array:
    q = np.abs(p) - h
    return np.linalg.norm(np.maximum(q, 0.0), axis=1)


def _arcs(footprint: Footprint, clearance: float, nodes: Array, owners: NDArray[np.int64],
          ends: NDArray[np.bool_], centres: Array,
          radii: Array) -> dict[tuple[int, int], tuple[int, float, float]]:
    """The free arcs between neighbouring tangent points on each circle, of those that end a
    free segment (``ends``), keyed by both node orders: (circle, start angle, sweep), the
    sweep anticlockwise from the start."""
    found: list[tuple[int, int, int, float, float]] = []
    for k in range(len(radii)):
        on = np.flatnonzero((owners == k) & ends)
        if len(on) < 2:
            continue
        angle = np.arctan2(nodes[on, 1] - centres[k, 1], nodes[on, 0] - centres[k, 0])
        order = np.argsort(angle, kind="stable")
        on, angle = on[order], angle[order]
        sweeps = (np.roll(angle, -1) - angle) % (2.0 * math.pi)
        found += [(k, int(u), int(v), float(a), float(w))
                  for u, v, a, w in zip(on, np.roll(on, -1), angle, sweeps, strict=True)]
    if not found:
        return {}
    # every arc's inner points at ARC_STEP, tested at once
    steps = np.array([max(2, math.ceil(w / ARC_STEP)) for *_, w in found])
    owner = np.repeat(np.arange(len(found)), steps - 1)
    fraction = np.concatenate([np.arange(1, m) / m for m in steps])
    circle = np.array([f[0] for f in found])[owner]
    angles = np.array([f[3] for f in found])[owner] + np.array([f[4] for f in found])[owner] \
        * fraction
    points = centres[circle] + radii[circle, None] * np.column_stack([np.cos(angles),
                                                                      np.sin(angles)])
    blocked = np.bincount(owner, weights=~_free_points(footprint, clearance, points),
                          minlength=len(found))
    arcs: dict[tuple[int, int], tuple[int, float, float]] = {}
    for (k, u, v, a, w), bad in zip(found, blocked, strict=True):
        if bad == 0 and u != v and ((u, v) not in arcs or w < arcs[(u, v)][2]):
            arcs[(u, v)] = arcs[(v, u)] = (k, a, w)  # two nodes alone: the shorter way round
    return arcs


def _polyline(nodes: Array, previous: NDArray[np.int32],
              arcs: dict[tuple[int, int], tuple[int, float, float]], centres: Array,
              radii: Array, source: int, target: int) -> Array:
    """The path from node ``source`` to node ``target``, arcs drawn as points."""
    chain = [target]
    while chain[-1] != source:
        chain.append(int(previous[chain[-1]]))
    chain.reverse()
    points = [nodes[source]]
    for u, v in pairwise(chain):
        arc = arcs.get((u, v))
        if arc is not None and math.dist(nodes[u], nodes[v]) > 1e-12:
            k, a0, sweep = arc
            # walk from u to v along the arc, whichever end a0 belongs to
            au = math.atan2(nodes[u][1] - centres[k][1], nodes[u][0] - centres[k][0])
            forward = abs(math.remainder(au - a0, 2 * math.pi)) < 1e-9
            steps = max(1, math.ceil(sweep / ARC_STEP))
            t = np.arange(1, steps) / steps
            angles = a0 + sweep * (t if forward else t[::-1])
            points.extend(centres[k] + radii[k] * np.column_stack([np.cos(angles),
                                                                   np.sin(angles)]))
        points.append(nodes[v])
    return np.array(points)
