"""Data association: which landmark of the map each detection of unknown identity is.

A lidar sees poles as range [m] and bearing [rad] without saying which pole it saw; before a
Kalman filter can update its pose ``x = [x, y, theta]`` (covariance ``P``, 3x3) on a detection
it must pair it with a landmark of its map, or leave it unpaired (clutter, a pole the map does
not have). The methods a scenario may name (:data:`ASSOCIATIONS`):

- ``"known"``: the identities the sensor reports are taken as they are (the simulator's truth;
  nothing here is needed);
- ``"nearest"``: :func:`nearest`, each detection on its own with the nearest landmark in
  Mahalanobis distance within the gate;
- ``"jcbb"``: :func:`jcbb`, joint compatibility branch and bound: the largest set of pairings
  that are consistent with one another, through the pose error they share.

Every function here is pure and deterministic: the same inputs give the same pairing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import ASSOCIATIONS, JCBB_MAX_NODES
from testbed.estimators.common import Array, gate_threshold
from testbed.models import measure, measure_jacobian, range_bearing_residual

__all__ = ["ASSOCIATIONS", "DEFAULT_MAX_NODES", "Association", "Compatibility",
           "individual_compatibility", "jcbb", "nearest"]

DEFAULT_MAX_NODES = JCBB_MAX_NODES  # JCBB's bound on the search, in nodes visited

UNPAIRED = -1  # the landmark index of a detection paired with none


@dataclass(frozen=True)
class Association:
    """Which landmark each detection of one scan is, as a method of association found it.

    Attributes
    ----------
    landmark : ndarray (m,) of int
        For each detection, the index (a row of the map's landmarks array) of the landmark it
        is paired with; -1: none. No landmark appears twice.
    nodes : int
        Hypotheses the search visited (:func:`nearest`: m, one per detection; :func:`jcbb`:
        the nodes of its search tree, see there).
    capped : bool
        Whether the search stopped at its bound on nodes before it was exhausted, so that the
        pairing is the best found so far, not necessarily the best there is.
    joint_nis : float
        The normalised innovation squared of the chosen pairings taken jointly (their stacked
        innovation against its full covariance, correlated through the pose error); 0 if
        nothing is paired.
    """

    landmark: NDArray[np.int64]
    nodes: int
    capped: bool
    joint_nis: float

    @property
    def paired(self) -> int:
        """How many detections are paired with a landmark."""
        return int(np.count_nonzero(self.landmark >= 0))


class Compatibility(NamedTuple):
    """Each detection against each landmark on its own, from :func:`individual_compatibility`.

    For m detections and n landmarks:

    - ``d2`` (m, n): squared Mahalanobis distance of detection i from landmark j, ``e^T S^-1
      e``; ``inf`` for a landmark at the pose itself (it has no bearing), NaN where a
      detection is NaN;
    - ``e`` (m, n, 2): the innovations, detection minus the prediction of landmark j, range
      [m] and bearing [rad] (wrapped to (-pi, pi]);
    - ``H`` (n, 2, 3): the Jacobian of landmark j's range and bearing with respect to the pose
      (zeros for a landmark at the pose itself);
    - ``S`` (n, 2, 2): the innovation covariance of landmark j, ``H_j P H_j^T + R``;
    - ``compatible`` (m, n) of bool: ``d2 <= gate``, the pairs the individual gate admits.
    """

    d2: Array
    e: Array
    H: Array
    S: Array
    compatible: NDArray[np.bool_]


def individual_compatibility(z: Array, x: Array, P: Array, landmarks: Array, R: Array,
                             gate: float) -> Compatibility:
    """Each detection against each landmark on its own: for detections ``z`` (m, 2) [range m,
    bearing rad] seen from the pose estimate ``x`` (3,) with covariance ``P`` (3, 3), landmarks
    (n, 2) at world positions [m], the noise ``R`` (2, 2, positive definite) of one detection
    and the chi-square gate value ``gate`` (a squared Mahalanobis distance, 2 degrees of
    freedom): the (m, n) matrix of squared Mahalanobis distances ``d2[i, j]`` of detection i
    against landmark j, with innovation covariance ``S_j = H_j P H_j^T + R`` (``H_j`` from
    :func:`~testbed.models.measure_jacobian`), and what it was computed from.

    Returns a :class:`Compatibility` (a named tuple ``(d2, e, H, S, compatible)``; see there
    for the shapes). Empty ``z`` or ``landmarks`` give arrays with a zero-length axis. This is
    the whole matrix, for a caller that wants it; :func:`nearest` and :func:`jcbb` compute the
    same distances only for the pairs their range leaves possible.
    """
    z = np.asarray(z, dtype=float).reshape(-1, 2)
    points = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    x = np.asarray(x, dtype=float)
    n = len(points)
    offset = points - x[:2]
    seen = offset[:, 0] ** 2 + offset[:, 1] ** 2 > 0.0  # one at the pose itself: no bearing
    predicted, H, S = np.zeros((n, 2)), np.zeros((n, 2, 3)), np.broadcast_to(R, (n, 2, 2)).copy()
    predicted[seen], H[seen], S[seen] = _landmark_terms(x, P, R, points[seen])
    e = range_bearing_residual(z[:, None, :], predicted[None, :, :])
    d2 = _mahalanobis2(e, S[None])
    d2[:, ~seen] = np.inf
    return Compatibility(d2, e, H, S, d2 <= gate)


def nearest(z: Array, x: Array, P: Array, landmarks: Array, R: Array,
            gate: float) -> Association:
    """Individual Mahalanobis gating, nearest neighbour: each detection paired with the
    landmark nearest it in Mahalanobis distance among those within the gate; no landmark
    paired twice (the pair with the smallest distance wins, the other detection takes its
    next candidate within the gate, or none).

    Arguments as :func:`individual_compatibility` takes them (``gate``: the chi-square value
    of 2 degrees of freedom, :func:`~testbed.estimators.common.gate_threshold`). Equivalently:
    the pairs within the gate, taken greedily in increasing distance (ties by detection, then
    landmark index), each kept if neither its detection nor its landmark is taken yet.
    ``nodes`` is m; it is never capped.
    """
    m = len(np.asarray(z).reshape(-1, 2))
    landmark = np.full(m, UNPAIRED, dtype=np.int64)
    if m == 0 or len(np.asarray(landmarks).reshape(-1, 2)) == 0:
        return Association(landmark, m, False, 0.0)
    pairs = _compatible_pairs(z, x, P, landmarks, R, gate)
    order = np.lexsort((pairs.used[pairs.slots], pairs.rows, pairs.d2))
    chosen: list[int] = []  # the pairs kept, as positions in pairs
    taken: set[int] = set()
    for p in order.tolist():
        i, j = int(pairs.rows[p]), int(pairs.slots[p])
        if landmark[i] == UNPAIRED and j not in taken:
            landmark[i] = pairs.used[j]
            taken.add(j)
            chosen.append(p)
    return Association(landmark, m, False, _joint_nis(pairs, P, R, np.array(chosen, dtype=int)))


def jcbb(z: Array, x: Array, P: Array, landmarks: Array, R: Array, gate_probability: float,
         max_nodes: int = DEFAULT_MAX_NODES) -> Association:
    """Joint compatibility branch and bound (Neira & Tardos, IEEE T-RA 17(6), 2001): the
    hypothesis that pairs the most detections such that the pairings are jointly compatible.

    Arguments as :func:`individual_compatibility` takes them, but the gate as a probability.
    A set of k pairings is jointly compatible when the joint innovation of the k paired
    detections, with its full 2k x 2k covariance ``H P H^T + blockdiag(R)`` (correlated through
    the common pose error), has a NIS within the chi-square quantile of ``gate_probability``
    with 2k degrees of freedom, and each pairing is on its own within the 2-dof gate. Ties in
    the number paired go to the lower joint NIS.

    The search: the individual compatibility is worked out once, for the pairs whose range
    alone does not rule them out, and only the landmarks compatible with some detection take
    part; detections without any candidate are left unpaired and skipped. The others are
    taken in their given order, each either paired with an individually compatible landmark
    not yet used (its candidates tried nearest first) or left unpaired (the "star" branch,
    tried last); a branch is pruned when even pairing every detection after it could not pair
    more than the best found (or as many, with a lower joint NIS: the NIS never falls as
    pairings are added). Each joint NIS is found from its parent's in constant time, whatever
    the number paired (see :func:`_whitened_terms`).

    The bound: a node is one hypothesis the search visits below the empty one at the root:
    each pairing it tries (counted whether or not it passes the joint test, the test being the
    work) and each star branch it enters. At most ``max_nodes`` are visited; if the search
    would need more, it stops there and returns the best hypothesis found so far (every
    visited hypothesis counts, with the detections after it unpaired) with ``capped=True``.
    So a capped result is still jointly compatible and uses no landmark twice, but it may pair
    fewer detections than the best there is. ``max_nodes=0`` pairs nothing (capped if there
    was anything to try). In the usual case, a few detections with one or two candidates
    each, the search visits about one node per detection.
    """
    m = len(np.asarray(z).reshape(-1, 2))
    landmark = np.full(m, UNPAIRED, dtype=np.int64)
    if m == 0 or len(np.asarray(landmarks).reshape(-1, 2)) == 0:
        return Association(landmark, 0, False, 0.0)
    pairs = _compatible_pairs(z, x, P, landmarks, R, gate_threshold(gate_probability, 2))
    if len(pairs.rows) == 0:
        return Association(landmark, 0, False, 0.0)
    a, c, G = _whitened_terms(pairs, P, R)

    # per detection with candidates (in order): its candidates nearest first, each as its
    # landmark's slot and the pair's terms (a, c1, c2, c3)
    order = np.lexsort((pairs.used[pairs.slots], pairs.d2, pairs.rows))
    detections: list[int] = []
    candidates: list[list[tuple[int, float, float, float, float]]] = []
    for i, j, pa, (c1, c2, c3) in zip(pairs.rows[order].tolist(), pairs.slots[order].tolist(),
                                      a[order].tolist(), c[order].tolist(), strict=True):
        if not detections or detections[-1] != i:
            detections.append(i)
            candidates.append([])
        candidates[-1].append((j, pa, c1, c2, c3))
    information = G[:, (0, 0, 0, 1, 1, 2), (0, 1, 2, 1, 2, 2)].tolist()  # upper triangles
    depth = len(detections)
    thresholds = [gate_threshold(gate_probability, 2 * k) for k in range(depth + 1)]

    taken = [False] * len(pairs.used)
    chosen = [UNPAIRED] * depth  # per searched detection, its landmark's slot
    best_count, best_nis, best = 0, 0.0, list(chosen)
    nodes = 0
    capped = False

    def promising(bound: int, nis: float) -> bool:
        """Whether a branch that can pair at most ``bound`` with a NIS at least ``nis`` may
        still beat the best found."""
        return bound > best_count or (bound == best_count and nis < best_nis)

    def visit(k: int, count: int, state: tuple[float, ...], nis: float) -> None:
        """Extend the hypothesis that has decided the first k searched detections, pairing
        ``count`` of them with joint terms ``state`` and NIS ``nis``."""
        nonlocal best_count, best_nis, best, nodes, capped
        if k == depth:
            return
        rest = depth - k - 1
        sa, s1, s2, s3, m11, m12, m13, m22, m23, m33 = state
        for j, pa, c1, c2, c3 in candidates[k]:
            if not promising(count + 1 + rest, nis):
                break
            if taken[j]:
                continue
            if nodes >= max_nodes:
                capped = True
                return
            nodes += 1
            g11, g12, g13, g22, g23, g33 = information[j]
            child = (sa + pa, s1 + c1, s2 + c2, s3 + c3, m11 + g11, m12 + g12, m13 + g13,
                     m22 + g22, m23 + g23, m33 + g33)
            child_nis = _nis3(child)
            if child_nis > thresholds[count + 1]:
                continue
            chosen[k] = j
            if count + 1 > best_count or (count + 1 == best_count and child_nis < best_nis):
                best_count, best_nis, best = count + 1, child_nis, list(chosen)
            taken[j] = True
            visit(k + 1, count + 1, child, child_nis)
            taken[j] = False
            chosen[k] = UNPAIRED
            if capped:
                return
        if promising(count + rest, nis):
            if nodes >= max_nodes:
                capped = True
                return
            nodes += 1
            visit(k + 1, count, state, nis)

    visit(0, 0, (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0), 0.0)
    for i, j in zip(detections, best, strict=True):
        if j != UNPAIRED:
            landmark[i] = pairs.used[j]
    return Association(landmark, nodes, capped, best_nis)


class _Pairs(NamedTuple):
    """The individually compatible pairs of one scan, listed: k pairs of u distinct landmarks.

    ``rows`` (k,): each pair's detection; ``slots`` (k,): its landmark, as a position in
    ``used``; ``used`` (u,): those landmarks as rows of the map, increasing; ``d2`` (k,): the
    pair's squared Mahalanobis distance; ``e`` (k, 2): its innovation; ``H`` (u, 2, 3): each
    landmark's Jacobian.
    """

    rows: NDArray[np.intp]
    slots: NDArray[np.intp]
    used: NDArray[np.intp]
    d2: Array
    e: Array
    H: Array


def _compatible_pairs(z: Array, x: Array, P: Array, landmarks: Array, R: Array,
                      gate: float) -> _Pairs:
    """The pairs :func:`individual_compatibility` admits, computed only where they can be.

    A pair's squared Mahalanobis distance is at least that of its range alone,
    ``e_r^2 / S_rr``, so the pairs whose range puts them beyond the gate are left out first,
    for a few operations per pair (the bearing's wrapping costs more than all of them): of a
    map of hundreds of poles, each detection comes near a few. The distances of the others
    are then computed as :func:`individual_compatibility` computes them. (The range test is
    loosened by a relative 1e-9 so that rounding never drops a pair right at the gate.)
    """
    z = np.asarray(z, dtype=float).reshape(-1, 2)
    points = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    x, P, R = (np.asarray(v, dtype=float) for v in (x, P, R))
    dx, dy = points[:, 0] - x[0], points[:, 1] - x[1]
    q = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):  # a landmark at the pose: never
        s_rr = (dx * dx * P[0, 0] + 2.0 * dx * dy * P[0, 1] + dy * dy * P[1, 1]) / q + R[0, 0]
    e_r = z[:, 0, None] - np.sqrt(q)
    rows, cols = np.nonzero((e_r * e_r <= (gate * (1.0 + 1e-9)) * s_rr) & (q > 0.0))
    used, slots = _slots(cols, len(points))
    predicted, H, S = _landmark_terms(x, P, R, points[used])
    e = range_bearing_residual(z[rows], predicted[slots])
    d2 = _mahalanobis2(e, S[slots])
    keep = d2 <= gate
    kept, slots = _slots(slots[keep], len(used))
    return _Pairs(rows[keep], slots, used[kept], d2[keep], e[keep], H[kept])


def _slots(cols: NDArray[np.intp], n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The distinct values of ``cols`` (all in ``range(n)``), increasing, and each item's
    position among them: ``np.unique(cols, return_inverse=True)`` for a few times less."""
    present = np.zeros(n, dtype=bool)
    present[cols] = True
    distinct = np.flatnonzero(present)
    position = np.empty(n, dtype=np.intp)
    position[distinct] = np.arange(len(distinct))
    return distinct, position[cols]


def _landmark_terms(x: Array, P: Array, R: Array, points: Array) -> tuple[Array, Array, Array]:
    """For landmarks at ``points`` (u, 2) [m], none at the pose ``x`` itself: their predicted
    range and bearing (u, 2), Jacobians ``H`` (u, 2, 3) and innovation covariances
    ``H P H^T + R`` (u, 2, 2)."""
    H = measure_jacobian(x, points).reshape(-1, 2, 3)
    S = H @ np.asarray(P, dtype=float) @ H.transpose(0, 2, 1) + np.asarray(R, dtype=float)
    return measure(x, points), H, S


def _mahalanobis2(e: Array, S: Array) -> Array:
    """``e^T S^-1 e`` of 2-vectors ``e`` (..., 2) with covariances ``S`` (..., 2, 2) that
    broadcast against them, the 2x2 inverse written out (numpy's batched solve, as in
    :func:`~testbed.core.linalg.mahalanobis2`, costs several times more at these sizes)."""
    s00, s01, s11 = S[..., 0, 0], 0.5 * (S[..., 0, 1] + S[..., 1, 0]), S[..., 1, 1]
    er, eb = e[..., 0], e[..., 1]
    return np.asarray((s11 * er * er - 2.0 * s01 * er * eb + s00 * eb * eb)
                      / (s00 * s11 - s01 * s01))


def _sqrt_covariance(P: Array) -> Array:
    """A square root ``L`` (3, 3) of the symmetric positive semi-definite ``P``: ``L L^T =
    P``. Its Cholesky factor, written out in plain floats (numpy's call costs more than the
    arithmetic), or, for a ``P`` too near singular to have one, from its eigenvectors."""
    (a, b, c), (_, d, e), (_, _, f) = (0.5 * (P + P.T)).tolist()
    if a > 0.0:
        l11 = math.sqrt(a)
        l21, l31 = b / l11, c / l11
        p22 = d - l21 * l21
        if p22 > 0.0:
            l22 = math.sqrt(p22)
            l32 = (e - l31 * l21) / l22
            p33 = f - l31 * l31 - l32 * l32
            if p33 > 0.0:
                return np.array([[l11, 0.0, 0.0], [l21, l22, 0.0], [l31, l32, math.sqrt(p33)]])
    values, vectors = np.linalg.eigh(0.5 * (P + P.T))
    return np.asarray(vectors * np.sqrt(np.clip(values, 0.0, None)))


def _whitened_terms(pairs: _Pairs, P: Array, R: Array) -> tuple[Array, Array, Array]:
    """What the joint NIS of any set of the ``pairs`` (no landmark twice) is summed from.

    With ``P = L L^T``, the joint innovation ``y`` of k pairings, its Jacobian ``H`` (2k, 3)
    and covariance ``C = H P H^T + blockdiag(R)``, the matrix inversion lemma gives

        ``y^T C^-1 y = sum_p a_p - c^T (I + sum_p G_p)^-1 c``,  ``c = sum_p c_p``,

    with, per pair, ``a_p = e_p^T R^-1 e_p`` and ``c_p = L^T H_j^T R^-1 e_p`` (3,), and per
    landmark ``G_j = L^T H_j^T R^-1 H_j L`` (3, 3). Adding a pairing adds to the sums, and the
    NIS then costs one 3x3 Cholesky factorisation, whose matrix is I plus a positive
    semi-definite one (its pivots at least 1), whatever k is; ``P`` need not be invertible.
    Returns ``a`` (k,), ``c`` (k, 3) and ``G`` (u, 3, 3), one per landmark of ``pairs.used``.
    """
    L = _sqrt_covariance(np.asarray(P, dtype=float))
    Rinv = np.linalg.inv(np.asarray(R, dtype=float))
    HL = pairs.H @ L  # (u, 2, 3)
    G = HL.transpose(0, 2, 1) @ (Rinv @ HL)
    Rinv_e = pairs.e @ Rinv  # R is symmetric
    a = np.sum(pairs.e * Rinv_e, axis=1)
    c = (HL[pairs.slots].transpose(0, 2, 1) @ Rinv_e[:, :, None])[:, :, 0]
    return a, c, G


def _nis3(state: tuple[float, ...]) -> float:
    """The joint NIS ``a - c^T M^-1 c`` from its sums ``(a, c1, c2, c3, m11, m12, m13, m22,
    m23, m33)`` (``M = I + sum G``, its upper triangle), in plain floats: it runs at every node
    of the search."""
    a, c1, c2, c3, m11, m12, m13, m22, m23, m33 = state
    l11 = math.sqrt(m11)
    l21, l31 = m12 / l11, m13 / l11
    l22 = math.sqrt(m22 - l21 * l21)
    l32 = (m23 - l31 * l21) / l22
    l33 = math.sqrt(m33 - l31 * l31 - l32 * l32)
    y1 = c1 / l11
    y2 = (c2 - l21 * y1) / l22
    y3 = (c3 - l31 * y1 - l32 * y2) / l33
    return max(a - (y1 * y1 + y2 * y2 + y3 * y3), 0.0)


def _joint_nis(pairs: _Pairs, P: Array, R: Array, chosen: NDArray[np.int64]) -> float:
    """The joint NIS of the pairs at positions ``chosen`` (no landmark twice; 0 for none)."""
    if len(chosen) == 0:
        return 0.0
    a, c, G = _whitened_terms(pairs, P, R)
    M = np.eye(3) + G[pairs.slots[chosen]].sum(axis=0)
    s = c[chosen].sum(axis=0)
    return max(float(a[chosen].sum() - s @ np.linalg.solve(M, s)), 0.0)
