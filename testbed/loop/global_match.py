"""Finding a lost robot's pose from landmark poles whose identity is unknown.

The lidar reports detections without the id of the pole it saw, and some of them are false
(chair legs, box corners). The robot turns on the spot and looks, and each scan's detections
are carried by odometry into one common frame (where the robot was when it got lost), so the
relocaliser holds points ``(x, y)`` [m] in that frame, the same pole appearing once per scan
that saw it. :func:`match_points` finds the rigid transform from that frame to the world that
puts the most points on map landmarks, and which landmark each point is:

1. **Clusters.** Points closer than ``tolerance`` to one another (chained: single linkage)
   are one pole seen several times; each cluster is its points' mean, weighted by their
   number, and is matched as one.
2. **Hypotheses.** For each pair of clusters ``(i, j)`` at distance ``d <= max_pair_distance``
   (the lidar saw them from about one spot) and each pair of landmarks ``(a, b)`` whose
   distance lies within ``2 * tolerance`` of ``d`` (found by ``np.searchsorted`` in the map's
   pair distances, sorted once per call), the two rigid transforms mapping ``i -> a, j -> b``
   and ``i -> b, j -> a`` (the pair's midpoint onto the landmarks' midpoint, its direction onto
   theirs).
3. **Score.** Each transform's score is the number of points on a landmark: the clusters it
   puts within ``tolerance`` of one (found in a uniform grid of the landmarks, cells at least
   ``tolerance`` wide), each landmark taking at most one cluster (the nearest), weighted by
   the cluster's points. Ties go to the least summed squared distance.
4. **Refinement.** Every distinct pairing (cluster -> landmark) the best-scoring transforms
   make is refined by least squares (two-dimensional Procrustes over its paired clusters,
   weighted by their points, i.e. over its paired points) and rescored, until its pairing
   no longer changes; the best refined one is the answer.
5. **Ambiguity.** A map's symmetry (a regular grid, a few poles seen) can let a different
   transform put as many points on landmarks: another refined transform with as many
   inliers, whose heading differs by more than 5 degrees or which carries the points'
   centroid more than ``2 * tolerance`` from where the best carries it. The pose is then
   undetermined and the match is None, whatever its inliers.
6. **Labels.** Each point is the landmark it lies within ``tolerance`` of under the answer
   (the nearest), or none (-1); so all of a pole's points go to it, also when noise split
   them into clusters of which the score counted one. ``inliers`` and ``distinct`` count
   these points and their landmarks; below ``min_inliers`` or ``min_distinct``: None.

Only positive evidence counts: a landmark the transform puts where the robot looked but saw
nothing costs it nothing (this module knows nothing of the lidar's view). So a hole in a
regular grid (one pole missing) does not make the grid's poles around it unique: the pattern
they form fits the full grid elsewhere, and the match is ambiguous. A pole off the grid seen
among them does make it unique. And a false detection seen in several scans (a chair leg)
weighs as much as a pole seen as often. In a map of irregular poles, a few poles seen among
false points may by chance fit somewhere else as well (four poles and two false points in a
4 x 4 m room of 80 poles, 5 mm noise: about one draw in twelve at a 2.5 cm tolerance, one in
five at 3 cm): None again, until more scans bring more points.

Cost: the hypotheses number about (cluster pairs) x (landmark pairs within a ``4 * tolerance``
wide band of distance) x 2, each scored against every cluster by one grid lookup, so the cost
grows with the cube of the clusters: ~10 clusters on an ~80-pole grid take 5 to 15 ms, ~30 on
~200 poles a few tenths of a second. The points are clustered through their (k, k) distances:
a few hundred at most.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed import models

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

AMBIGUOUS_HEADING = math.radians(5.0)  # [rad] two transforms further apart are different
_SENTINEL = 1e12  # [m] the coordinate of the no-landmark stand-in of the grid's empty slots
_MAX_GRID_CELLS = 1024  # the grid's cells along its longer side, at most
_CHUNK = 1 << 16  # (hypotheses x clusters x candidates) scored at once (cache-sized)
_MAX_REFINED = 4096  # distinct pairings refined, at most (the best-scoring first)
_REFINE_ROUNDS = 5


@dataclass(frozen=True)
class GlobalMatch:
    """A lost robot's points matched to the map."""

    pose: tuple[float, float, float]
    """[m, m, rad] the transform from the common frame to the world:
    ``world = R(theta) @ point + (x, y)``; theta in (-pi, pi]."""
    landmark: IntArray
    """(k,) for each point the index (row of ``landmarks``) of the map landmark it is: the
    nearest within ``tolerance`` after the transform; -1: none (a false detection, or a point
    not finite)."""
    inliers: int
    """points paired with a landmark (the same pole seen in several scans counts each time)"""
    distinct: int
    """distinct landmarks among them"""


@dataclass(frozen=True)
class _Grid:
    """Landmarks in a uniform grid of square cells at least ``tolerance`` wide, one empty
    cell around them: a point within ``tolerance`` of a landmark lies in the landmark's cell
    or one of the eight around, so each cell lists the landmarks of its own and the eight
    around (in a map whose poles are more than a few cells apart, one at most)."""

    origin: Array  # (2,) [m] the corner of cell (0, 0)
    cell: float  # [m]
    nx: int
    ny: int
    table: IntArray  # (nx * ny, depth) the landmarks near each cell; len(points) pads
    points: Array  # (n + 1, 2) [m] the landmarks, then the stand-in far away


def match_points(points: NDArray[np.float64], landmarks: NDArray[np.float64], tolerance: float,
                 min_inliers: int = 4, min_distinct: int = 2,
                 max_pair_distance: float = 1.2,
                 near: tuple[float, float] | None = None) -> GlobalMatch | None:
    """The pose of the common frame in the world, and which landmark each point is, from
    points whose landmark is unknown (module docstring).

    ``points`` (k, 2) [m] in the common frame (rows not finite are left out: -1);
    ``landmarks`` (n, 2) [m] in the world (rows not finite are never matched); ``tolerance``
    [m] > 0: a point lies on a landmark when within this of it after the transform, and points
    closer than this to one another are one pole; ``max_pair_distance`` [m]: two points
    further apart were not seen from one spot and do not make a hypothesis (landmark pairs up
    to this plus ``2 * tolerance`` apart are tried).

    None unless the best transform puts at least ``min_inliers`` points on at least
    ``min_distinct`` (and at least two) distinct landmarks, and no different transform puts
    as many points on landmarks (an ambiguous map: the pose is undetermined), unless ``near``
    [m] is given and one of them carries the common frame's origin nearer to it than every
    other does by more than ``2 * tolerance``: then that one (a robot that believes it was
    lost near ``near`` takes, of the poses its map allows, the nearest). None too for fewer
    than two clusters or two landmarks. Deterministic; raises ValueError for arrays of
    the wrong shape or a tolerance or pair distance not positive and finite."""
    points = np.asarray(points, dtype=np.float64)
    landmarks = np.asarray(landmarks, dtype=np.float64)
    if points.size == 0:
        return None
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must be (k, 2), not {points.shape}")
    if landmarks.size and (landmarks.ndim != 2 or landmarks.shape[1] != 2):
        raise ValueError(f"landmarks must be (n, 2), not {landmarks.shape}")
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise ValueError(f"tolerance must be positive and finite, not {tolerance}")
    if not (math.isfinite(max_pair_distance) and max_pair_distance > 0.0):
        raise ValueError(f"max_pair_distance must be positive and finite, not {max_pair_distance}")
    landmarks = landmarks.reshape(-1, 2)
    kept_points = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    kept_landmarks = np.flatnonzero(np.all(np.isfinite(landmarks), axis=1))
    if len(kept_points) < 2 or len(kept_landmarks) < 2:
        return None
    xy, world = points[kept_points], landmarks[kept_landmarks]

    member = cluster_points(xy, tolerance)
    weights = np.bincount(member).astype(np.float64)
    centres = np.stack([np.bincount(member, xy[:, 0]), np.bincount(member, xy[:, 1])],
                       axis=1) / weights[:, None]
    if len(centres) < 2:
        return None
    grid = _build_grid(world, tolerance)
    close = _close_pairs(centres, 2.0 * tolerance)

    transforms = _hypotheses(centres, world, tolerance, max_pair_distance)
    if len(transforms) == 0:
        return None
    score, sse = _score_all(transforms, centres, weights, grid, tolerance, close)
    best = float(score.max())
    top = np.flatnonzero(score >= best - 1e-9)
    top = top[np.lexsort((top, sse[top]))]  # the least error first; ties by index
    pairing = _assign(transforms[top], centres, grid, tolerance, close)[0]
    _, first = np.unique(pairing, axis=0, return_index=True)
    pairing = pairing[np.sort(first)[:_MAX_REFINED]]

    refined, pairing, score, sse = _refine(pairing, centres, weights, world, grid, tolerance,
                                           close)
    winner = int(np.lexsort((np.arange(len(score)), sse, -score))[0])
    centroid = np.average(centres, axis=0, weights=weights)
    rivals = np.flatnonzero(score >= score[winner] - 1e-9)
    if np.any(_far_apart(refined[rivals], refined[winner], centroid, 2.0 * tolerance)):
        if near is None:
            return None  # the map's symmetry leaves the pose undetermined
        reach = np.hypot(refined[rivals, 2] - near[0], refined[rivals, 3] - near[1])
        order = np.argsort(reach, kind="stable")
        if len(order) > 1 and reach[order[1]] - reach[order[0]] <= 2.0 * tolerance:
            return None  # undetermined even so
        winner = int(rivals[order[0]])

    c, s, tx, ty = (float(v) for v in refined[winner])
    # each point the landmark it now lies on: a pole's repeated points all go to it, though
    # noise split them into clusters the score counted one at a time
    no_pairs = np.zeros((0, 2), dtype=np.int64)
    matched = _assign(refined[winner][None], xy, grid, tolerance, no_pairs)[0][0]
    landmark = np.full(len(points), -1, dtype=np.int64)
    landmark[kept_points] = np.where(matched >= 0, kept_landmarks[np.maximum(matched, 0)], -1)
    inliers = int(np.count_nonzero(landmark >= 0))
    distinct = len(np.unique(landmark[landmark >= 0]))
    if inliers < min_inliers or distinct < max(min_distinct, 2):
        return None
    theta = models.wrap(math.atan2(s, c))
    return GlobalMatch(pose=(tx, ty, theta), landmark=landmark, inliers=inliers,
                       distinct=distinct)


def cluster_points(points: Array, distance: float) -> IntArray:
    """(k,) the cluster of each of ``points`` (k, 2) [m]: points closer than ``distance`` [m]
    to one another are one cluster, chained (single linkage); clusters numbered in the order
    of their first point."""
    k = len(points)
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    near = np.sum((points[:, None, :] - points[None, :, :]) ** 2, axis=2) < distance * distance
    label = np.arange(k)
    while True:  # each point takes the least label of its neighbours until none changes
        lowered = np.min(np.where(near, label[None, :], k), axis=1)
        lowered = lowered[lowered]  # and its neighbour's neighbour's (pointer jumping)
        if np.array_equal(lowered, label):
            break
        label = lowered
    return np.unique(label, return_inverse=True)[1].astype(np.int64)


def _build_grid(world: Array, tolerance: float) -> _Grid:
    low, high = world.min(axis=0), world.max(axis=0)
    cell = max(tolerance, float(np.max(high - low)) / _MAX_GRID_CELLS)
    origin = low - cell
    index = np.floor((world - origin) / cell).astype(np.int64)
    nx, ny = (int(v) for v in index.max(axis=0) + 2)
    near = np.concatenate([(index[:, 0] + dx) * ny + index[:, 1] + dy
                           for dx in (-1, 0, 1) for dy in (-1, 0, 1)])
    owner = np.tile(np.arange(len(world)), 9)
    order = np.argsort(near, kind="stable")
    near, owner = near[order], owner[order]
    rank = np.arange(len(near)) - np.searchsorted(near, near, side="left")
    table = np.full((nx * ny, int(rank.max()) + 1), len(world), dtype=np.int64)
    table[near, rank] = owner
    stand_in = np.vstack([world, np.full((1, 2), _SENTINEL)])
    return _Grid(origin=origin, cell=cell, nx=nx, ny=ny, table=table, points=stand_in)


def _close_pairs(centres: Array, distance: float) -> IntArray:
    """(m, 2) the pairs ``p < q`` of clusters closer than ``distance``: the only ones that can
    both land within ``tolerance`` of one landmark."""
    gap = np.sum((centres[:, None, :] - centres[None, :, :]) ** 2, axis=2)
    p, q = np.nonzero(np.triu(gap < distance * distance, k=1))
    return np.stack([p, q], axis=1).astype(np.int64)


def _hypotheses(centres: Array, world: Array, tolerance: float,
                max_pair_distance: float) -> Array:
    """(h, 4) the transforms ``[cos, sin, tx, ty]`` that map a pair of clusters onto a pair of
    landmarks at about their distance, both ways round."""
    i, j = np.triu_indices(len(centres), k=1)
    d = np.hypot(*(centres[j] - centres[i]).T)
    pair = d <= max_pair_distance
    i, j, d = i[pair], j[pair], d[pair]
    a, b = np.triu_indices(len(world), k=1)
    span = world[b] - world[a]
    length = np.hypot(span[:, 0], span[:, 1])
    near = length <= max_pair_distance + 2.0 * tolerance
    a, b, length, span = a[near], b[near], length[near], span[near]
    order = np.argsort(length, kind="stable")
    length, span = length[order], span[order]
    direction = np.arctan2(span[:, 1], span[:, 0])  # [rad] of each landmark pair, a -> b
    middle = 0.5 * (world[a[order]] + world[b[order]])
    lo = np.searchsorted(length, d - 2.0 * tolerance, side="left")
    hi = np.searchsorted(length, d + 2.0 * tolerance, side="right")
    count = hi - lo
    total = int(count.sum())
    if total == 0:
        return np.zeros((0, 4))
    which = np.repeat(np.arange(len(d)), count)  # the cluster pair of each hypothesis
    landmark_pair = np.repeat(lo, count) + (np.arange(total)
                                            - np.repeat(np.cumsum(count) - count, count))
    seen = centres[j] - centres[i]
    angle = direction[landmark_pair] - np.arctan2(seen[:, 1], seen[:, 0])[which]
    c, s = np.cos(angle), np.sin(angle)
    mid_seen = (0.5 * (centres[i] + centres[j]))[which]
    mid_world = middle[landmark_pair]
    turned_x = c * mid_seen[:, 0] - s * mid_seen[:, 1]
    turned_y = s * mid_seen[:, 0] + c * mid_seen[:, 1]
    # i -> a, j -> b; and half a turn more, i -> b, j -> a
    return np.concatenate([
        np.stack([c, s, mid_world[:, 0] - turned_x, mid_world[:, 1] - turned_y], axis=1),
        np.stack([-c, -s, mid_world[:, 0] + turned_x, mid_world[:, 1] + turned_y], axis=1)])


def _assign(transforms: Array, centres: Array, grid: _Grid, tolerance: float,
            close: IntArray) -> tuple[IntArray, Array]:
    """For transforms (h, 4) ``[cos, sin, tx, ty]``: (h, c) the landmark each cluster lands
    within ``tolerance`` of, the nearest (-1: none), each landmark keeping only its nearest
    cluster; and (h, c) the squared distances [m^2]."""
    c, s, tx, ty = (transforms[:, k, None] for k in range(4))
    qx = c * centres[None, :, 0] - s * centres[None, :, 1] + tx
    qy = s * centres[None, :, 0] + c * centres[None, :, 1] + ty
    # outside the grid, the border cells: their landmarks are too far to be taken
    ix = np.clip((qx - grid.origin[0]) * (1.0 / grid.cell), 0.0, grid.nx - 0.5)
    iy = np.clip((qy - grid.origin[1]) * (1.0 / grid.cell), 0.0, grid.ny - 0.5)
    cell = ix.astype(np.int64) * grid.ny + iy.astype(np.int64)  # truncated: floored, >= 0
    if grid.table.shape[1] == 1:  # no two landmarks near one cell: the usual map
        found = grid.table[cell, 0]
        there = grid.points[found]
        d2 = (there[..., 0] - qx) ** 2 + (there[..., 1] - qy) ** 2
    else:
        candidates = grid.table[cell]  # (h, c, depth)
        there = grid.points[candidates]  # (h, c, depth, 2)
        gap = (there[..., 0] - qx[..., None]) ** 2 + (there[..., 1] - qy[..., None]) ** 2
        nearest = np.argmin(gap, axis=2)[..., None]
        d2 = np.take_along_axis(gap, nearest, axis=2)[..., 0]
        found = np.take_along_axis(candidates, nearest, axis=2)[..., 0]
    assign = np.where(d2 <= tolerance * tolerance, found, -1)
    if len(close):  # two clusters on one landmark: the farther (or later) one lets it go
        p, q = close[:, 0], close[:, 1]
        shared = (assign[:, p] == assign[:, q]) & (assign[:, p] >= 0)
        q_worse = d2[:, q] >= d2[:, p]
        dropped = np.zeros(assign.shape, dtype=bool)
        rows, pairs = np.nonzero(shared & q_worse)
        dropped[rows, q[pairs]] = True
        rows, pairs = np.nonzero(shared & ~q_worse)
        dropped[rows, p[pairs]] = True
        assign = np.where(dropped, -1, assign)
    return assign, d2


def _score_all(transforms: Array, centres: Array, weights: Array, grid: _Grid,
               tolerance: float, close: IntArray) -> tuple[Array, Array]:
    """(h,) each transform's points on landmarks, and (h,) their summed squared distances
    [m^2], scored in chunks to bound the memory."""
    step = max(1, _CHUNK // (len(centres) * grid.table.shape[1]))
    score = np.empty(len(transforms))
    sse = np.empty(len(transforms))
    for start in range(0, len(transforms), step):
        assign, d2 = _assign(transforms[start:start + step], centres, grid, tolerance, close)
        on = assign >= 0
        score[start:start + step] = on @ weights
        sse[start:start + step] = np.where(on, d2, 0.0) @ weights
    return score, sse


def _procrustes(pairing: IntArray, centres: Array, weights: Array, world: Array) -> Array:
    """(p, 4) ``[cos, sin, tx, ty]``: for each pairing (p, c) of clusters with landmarks (-1:
    none; at least two distinct), the rigid transform that best maps the paired clusters onto
    their landmarks in least squares, weighted by ``weights`` (c,) (their points)."""
    m = np.where(pairing >= 0, weights[None, :], 0.0)
    total = m.sum(axis=1, keepdims=True)
    target = world[np.maximum(pairing, 0)]  # (p, c, 2)
    pc = (m @ centres) / total  # (p, 2)
    lc = np.einsum("pc,pcd->pd", m, target) / total
    u = centres[None, :, :] - pc[:, None, :]
    v = target - lc[:, None, :]
    cross = np.sum(m * (u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]), axis=1)
    dot = np.sum(m * (u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]), axis=1)
    angle = np.arctan2(cross, dot)
    c, s = np.cos(angle), np.sin(angle)
    tx = lc[:, 0] - (c * pc[:, 0] - s * pc[:, 1])
    ty = lc[:, 1] - (s * pc[:, 0] + c * pc[:, 1])
    return np.stack([c, s, tx, ty], axis=1)


def _refine(pairing: IntArray, centres: Array, weights: Array, world: Array, grid: _Grid,
            tolerance: float, close: IntArray) -> tuple[Array, IntArray, Array, Array]:
    """Each pairing's least-squares transform, rescored and refitted until its pairing holds
    (or it pairs fewer than two landmarks: it keeps its last): (p, 4) the transforms, (p, c)
    their pairings, (p,) their points on landmarks and summed squared distances [m^2]."""
    transforms = _procrustes(pairing, centres, weights, world)
    for round_ in range(_REFINE_ROUNDS + 1):
        assign, d2 = _assign(transforms, centres, grid, tolerance, close)
        usable = np.count_nonzero(assign >= 0, axis=1) >= 2
        changed = usable & np.any(assign != pairing, axis=1)
        if not np.any(changed) or round_ == _REFINE_ROUNDS:
            break
        pairing = np.where(changed[:, None], assign, pairing)
        transforms[changed] = _procrustes(pairing[changed], centres, weights, world)
    on = assign >= 0
    return transforms, assign, on @ weights, np.where(on, d2, 0.0) @ weights


def _far_apart(transforms: Array, reference: Array, centroid: Array,
               distance: float) -> NDArray[np.bool_]:
    """(p,) whether each transform (p, 4) differs from ``reference`` (4,): headings more than
    5 degrees apart, or ``centroid`` (2,) [m] carried more than ``distance`` [m] apart."""
    c, s = transforms[:, 0], transforms[:, 1]
    heading = np.abs(np.arctan2(s * reference[0] - c * reference[1],
                                c * reference[0] + s * reference[1]))
    x, y = centroid
    qx = c * x - s * y + transforms[:, 2]
    qy = s * x + c * y + transforms[:, 3]
    rx = reference[0] * x - reference[1] * y + reference[2]
    ry = reference[1] * x + reference[0] * y + reference[3]
    return np.asarray((heading > AMBIGUOUS_HEADING) | (np.hypot(qx - rx, qy - ry) > distance))
