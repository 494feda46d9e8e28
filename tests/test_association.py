"""Data association of range-bearing detections with a map of poles: nearest neighbour and
JCBB recover the true pairing, leave clutter unpaired, never use a landmark twice; JCBB finds
the consistent pairing where nearest neighbour does not, and is the best hypothesis a brute
force finds; its bound on nodes holds and still gives a valid hypothesis."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from testbed.estimators.association import (
    ASSOCIATIONS,
    DEFAULT_MAX_NODES,
    Association,
    individual_compatibility,
    jcbb,
    nearest,
)
from testbed.estimators.common import gate_threshold
from testbed.models import measure, measure_jacobian, range_bearing_residual

PROBABILITY = 0.99
GATE = gate_threshold(PROBABILITY, 2)
R = np.diag([0.01**2, 0.005**2])  # range [m^2], bearing [rad^2]


def grid(spacing: float = 0.4, half: int = 5) -> np.ndarray:
    """Landmarks on a square grid ``spacing`` [m] apart, (2 half + 1)^2 of them about 0."""
    ticks = spacing * np.arange(-half, half + 1)
    return np.array([[a, b] for a in ticks for b in ticks])


def direct_joint_nis(z, x, P, landmarks, R, landmark) -> float:
    """The joint NIS of a pairing from the full 2k x 2k covariance, as the definition says."""
    paired = np.flatnonzero(landmark >= 0)
    if len(paired) == 0:
        return 0.0
    points = landmarks[landmark[paired]]
    y = range_bearing_residual(z[paired], measure(x, points)).ravel()
    H = measure_jacobian(x, points)
    C = H @ P @ H.T + np.kron(np.eye(len(paired)), R)
    return float(y @ np.linalg.solve(C, y))


def assert_valid(result: Association, z, x, P, landmarks, R, joint: bool) -> None:
    """A hypothesis of the right shape, no landmark twice, each pairing within the gate, and
    (``joint``) the pairings jointly compatible; its joint NIS as the definition computes it."""
    m = len(z)
    assert result.landmark.shape == (m,) and result.landmark.dtype == np.int64
    paired = result.landmark[result.landmark >= 0]
    assert len(np.unique(paired)) == len(paired)
    assert np.all(result.landmark >= -1) and np.all(result.landmark < max(len(landmarks), 1))
    d2 = individual_compatibility(z, x, P, landmarks, R, GATE).d2
    rows = np.flatnonzero(result.landmark >= 0)
    assert np.all(d2[rows, result.landmark[rows]] <= GATE)
    nis = direct_joint_nis(z, x, P, landmarks, R, result.landmark)
    assert result.joint_nis == pytest.approx(nis, rel=1e-7, abs=1e-9)
    if joint and len(rows):
        assert nis <= gate_threshold(PROBABILITY, 2 * len(rows))


@pytest.fixture
def scene():
    """Twelve poles of a 0.4 m grid seen from a well-known pose, with a little noise."""
    rng = np.random.default_rng(7)
    landmarks = grid()
    truth = np.array([0.13, -0.07, 0.3])
    seen = rng.choice(len(landmarks), 12, replace=False)
    z = measure(truth, landmarks[seen]) + rng.normal(0.0, [0.01, 0.005], (12, 2))
    x = truth + np.array([0.01, -0.01, 0.004])
    P = np.diag([0.02**2, 0.02**2, 0.01**2])
    return z, x, P, landmarks, seen


def test_the_methods_a_scenario_may_name():
    assert ASSOCIATIONS == ("known", "nearest", "jcbb")
    assert DEFAULT_MAX_NODES == 2000


def test_individual_compatibility_is_the_mahalanobis_distance_of_each_pair(scene):
    z, x, P, landmarks, _ = scene
    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    d2, e, H, S, compatible = comp  # a named tuple
    m, n = len(z), len(landmarks)
    assert d2.shape == (m, n) and e.shape == (m, n, 2) and H.shape == (n, 2, 3)
    assert S.shape == (n, 2, 2) and compatible.shape == (m, n)
    for i, j in [(0, 0), (3, 17), (11, n - 1)]:
        H_j = measure_jacobian(x, landmarks[j])
        S_j = H_j @ P @ H_j.T + R
        e_ij = range_bearing_residual(z[i], measure(x, landmarks[j])[0])
        assert d2[i, j] == pytest.approx(e_ij @ np.linalg.solve(S_j, e_ij), rel=1e-9)
        np.testing.assert_allclose(H[j], H_j)
    np.testing.assert_array_equal(compatible, d2 <= GATE)


@pytest.mark.parametrize("shuffle", [False, True])
def test_both_recover_the_true_pairing_on_a_grid(scene, shuffle):
    z, x, P, landmarks, seen = scene
    if shuffle:
        order = np.random.default_rng(3).permutation(len(z))
        z, seen = z[order], seen[order]
    by_nearest = nearest(z, x, P, landmarks, R, GATE)
    by_jcbb = jcbb(z, x, P, landmarks, R, PROBABILITY)
    np.testing.assert_array_equal(by_nearest.landmark, seen)
    np.testing.assert_array_equal(by_jcbb.landmark, seen)
    assert by_nearest.nodes == len(z) and not by_nearest.capped
    assert not by_jcbb.capped and by_jcbb.nodes == len(z)  # one candidate each: one node each
    assert_valid(by_nearest, z, x, P, landmarks, R, joint=True)
    assert_valid(by_jcbb, z, x, P, landmarks, R, joint=True)


def test_a_false_detection_is_left_unpaired(scene):
    z, x, P, landmarks, seen = scene
    mid_cell = np.array([[0.2, 0.2]])  # 0.28 m from its four nearest poles
    far = np.array([[20.0, -15.0]])
    false = np.vstack([measure(x, mid_cell), measure(x, far)])
    z = np.vstack([z[:5], false[:1], z[5:], false[1:]])
    truth = np.concatenate([seen[:5], [-1], seen[5:], [-1]])
    for result in (nearest(z, x, P, landmarks, R, GATE),
                   jcbb(z, x, P, landmarks, R, PROBABILITY)):
        np.testing.assert_array_equal(result.landmark, truth)


def swap_scene():
    """Where nearest neighbour goes wrong and JCBB does not.

    Two columns of poles 0.2 m apart (x = 3.0 and 3.2 m, three rows 0.4 m apart), seen from
    the origin; the estimate is 0.11 m too far along x, and P is large along x (0.15 m) and
    small across. Every detection then appears 0.11 m beyond its pole: a detection of the
    near column is 0.09 m from the far column's pole and 0.11 m from its own, both within its
    gate, so each on its own is nearest the wrong pole; the far column's detections, whose
    own poles those take, fall back to the near column 0.31 m behind. That swap pairs all six
    but implies two pose errors 0.4 m apart, which the shared pose error cannot explain; the
    true pairing, all six with one error of 0.11 m, is jointly compatible.
    """
    landmarks = np.array([[a, b] for a in (3.0, 3.2) for b in (-0.4, 0.0, 0.4)])
    truth = np.zeros(3)
    rng = np.random.default_rng(11)
    z = measure(truth, landmarks) + rng.normal(0.0, [0.003, 0.001], (6, 2))
    x = np.array([0.11, 0.0, 0.0])
    P = np.diag([0.15**2, 0.02**2, 0.002**2])
    return z, x, P, landmarks, np.arange(6)


def test_jcbb_finds_the_consistent_pairing_where_nearest_neighbour_swaps():
    z, x, P, landmarks, truth = swap_scene()
    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    assert np.all(comp.compatible.sum(axis=1) == 2)  # two candidates per detection
    near, far = np.arange(3), np.arange(3, 6)
    assert np.all(comp.d2[near, far] < comp.d2[near, near])  # each nearest the wrong pole

    by_nearest = nearest(z, x, P, landmarks, R, GATE)
    np.testing.assert_array_equal(by_nearest.landmark, [3, 4, 5, 0, 1, 2])  # all swapped
    assert by_nearest.joint_nis > gate_threshold(PROBABILITY, 12)  # not jointly compatible
    assert_valid(by_nearest, z, x, P, landmarks, R, joint=False)

    by_jcbb = jcbb(z, x, P, landmarks, R, PROBABILITY)
    np.testing.assert_array_equal(by_jcbb.landmark, truth)
    assert not by_jcbb.capped
    assert_valid(by_jcbb, z, x, P, landmarks, R, joint=True)

    # in any order of the detections
    order = np.array([4, 0, 5, 2, 1, 3])
    np.testing.assert_array_equal(jcbb(z[order], x, P, landmarks, R, PROBABILITY).landmark,
                                  truth[order])


def test_the_bound_on_nodes_stops_the_search_with_a_valid_hypothesis():
    z, x, P, landmarks, truth = swap_scene()
    full = jcbb(z, x, P, landmarks, R, PROBABILITY)
    assert not full.capped and 1 < full.nodes < DEFAULT_MAX_NODES
    np.testing.assert_array_equal(full.landmark, truth)
    # exactly the nodes it needs is enough; one fewer is not
    assert not jcbb(z, x, P, landmarks, R, PROBABILITY, max_nodes=full.nodes).capped
    short = jcbb(z, x, P, landmarks, R, PROBABILITY, max_nodes=full.nodes - 1)
    assert short.capped and short.nodes == full.nodes - 1
    for cap in (0, 1, 2, 5, 10):
        result = jcbb(z, x, P, landmarks, R, PROBABILITY, max_nodes=cap)
        assert result.capped and result.nodes == cap
        assert result.paired <= cap  # at most one pairing per node
        assert_valid(result, z, x, P, landmarks, R, joint=True)
    assert jcbb(z, x, P, landmarks, R, PROBABILITY, max_nodes=1).paired == 1
    assert jcbb(z, x, P, landmarks, R, PROBABILITY, max_nodes=0).paired == 0


@pytest.mark.parametrize("seed", range(12))
def test_jcbb_is_the_best_hypothesis_a_brute_force_finds(seed):
    """Random poles, some seen, plus clutter, from an estimate off by about its P: JCBB pairs
    as many as any jointly compatible hypothesis does, with the lowest joint NIS of those."""
    rng = np.random.default_rng(seed)
    landmarks = rng.uniform([1.0, -1.5], [4.0, 1.5], (14, 2))
    truth = np.array([0.0, 0.0, 0.1])
    P = np.diag([0.12**2, 0.06**2, 0.03**2])
    x = truth + rng.normal(0.0, np.sqrt(np.diag(P)))
    seen = rng.choice(len(landmarks), 4, replace=False)
    clutter = rng.uniform([1.0, -1.5], [4.0, 1.5], (1, 2))
    z = measure(truth, np.vstack([landmarks[seen], clutter]))
    z += rng.normal(0.0, np.sqrt(np.diag(R)), z.shape)

    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    options = [[-1, *np.flatnonzero(row).tolist()] for row in comp.compatible]
    best_key, best = (0, 0.0), np.full(len(z), -1)
    for choice in itertools.product(*options):
        landmark = np.array(choice)
        paired = landmark[landmark >= 0]
        if len(np.unique(paired)) < len(paired) or len(paired) == 0:
            continue
        nis = direct_joint_nis(z, x, P, landmarks, R, landmark)
        if nis > gate_threshold(PROBABILITY, 2 * len(paired)):
            continue
        if len(paired) > best_key[0] or (len(paired) == best_key[0] and nis < best_key[1]):
            best_key, best = (len(paired), nis), landmark
    result = jcbb(z, x, P, landmarks, R, PROBABILITY)
    assert not result.capped
    np.testing.assert_array_equal(result.landmark, best)
    np.testing.assert_array_equal(result.landmark, [*seen, -1])  # the truth, clutter unpaired
    assert result.joint_nis == pytest.approx(best_key[1], rel=1e-7, abs=1e-9)
    assert_valid(result, z, x, P, landmarks, R, joint=True)


@pytest.mark.parametrize("seed", range(5))
def test_no_landmark_is_used_twice(seed):
    """Many detections crowded about a few poles, under a large P: each pole taken once."""
    rng = np.random.default_rng(100 + seed)
    landmarks = np.array([[2.0, 0.0], [2.0, 0.3], [2.3, 0.15]])
    x = np.zeros(3)
    P = np.diag([0.2**2, 0.2**2, 0.05**2])
    points = landmarks[rng.integers(0, 3, 8)] + rng.normal(0.0, 0.05, (8, 2))
    z = measure(x, points)
    for result in (nearest(z, x, P, landmarks, R, GATE),
                   jcbb(z, x, P, landmarks, R, PROBABILITY)):
        paired = result.landmark[result.landmark >= 0]
        assert len(paired) > 0
        assert len(np.unique(paired)) == len(paired)
        assert_valid(result, z, x, P, landmarks, R, joint=False)


def test_nearest_gives_a_taken_landmark_to_the_nearer_detection():
    landmarks = np.array([[2.0, 0.0], [2.0, 0.3]])
    x = np.zeros(3)
    P = np.diag([0.05**2, 0.1**2, 0.01**2])
    z = measure(x, np.array([[2.0, 0.1], [2.0, 0.02]]))  # both nearest the first
    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    assert comp.compatible.all() and np.all(np.argmin(comp.d2, axis=1) == 0)
    np.testing.assert_array_equal(nearest(z, x, P, landmarks, R, GATE).landmark, [1, 0])
    # with no second candidate within the gate, the farther detection is left unpaired
    np.testing.assert_array_equal(nearest(z, x, P, landmarks[:1], R, GATE).landmark, [-1, 0])


def test_bearings_are_compared_across_the_wrap():
    landmarks = np.array([[-2.0, 0.0], [0.0, 2.0]])  # behind the robot: bearing pi
    x = np.zeros(3)
    P = np.diag([0.01**2, 0.01**2, 0.005**2])
    z = np.array([[2.0, -np.pi + 0.002], [2.0, np.pi / 2]])
    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    assert comp.d2[0, 0] < 1.0 and abs(comp.e[0, 0, 1]) < 0.01
    for result in (nearest(z, x, P, landmarks, R, GATE),
                   jcbb(z, x, P, landmarks, R, PROBABILITY)):
        np.testing.assert_array_equal(result.landmark, [0, 1])


def test_a_single_pairing_has_the_individual_distance_as_its_joint_nis(scene):
    z, x, P, landmarks, seen = scene
    d2 = individual_compatibility(z[:1], x, P, landmarks, R, GATE).d2
    for result in (nearest(z[:1], x, P, landmarks, R, GATE),
                   jcbb(z[:1], x, P, landmarks, R, PROBABILITY)):
        assert result.landmark.tolist() == [seen[0]]
        assert result.joint_nis == pytest.approx(d2[0, seen[0]], rel=1e-9)


def test_an_exactly_known_pose_and_a_landmark_at_the_pose(scene):
    """A singular P (pose known exactly) still has a joint test; a landmark under the robot,
    which has no bearing, is never a candidate and raises no warning."""
    z, _, _, landmarks, seen = scene
    x, P = np.array([0.13, -0.07, 0.3]), np.zeros((3, 3))  # the true pose, exactly
    under = np.vstack([landmarks, x[:2]])
    for result in (nearest(z, x, P, under, R, GATE), jcbb(z, x, P, under, R, PROBABILITY)):
        np.testing.assert_array_equal(result.landmark, seen)
    comp = individual_compatibility(z, x, P, under, R, GATE)
    assert np.all(np.isinf(comp.d2[:, -1])) and not comp.compatible[:, -1].any()


def test_the_same_inputs_give_the_same_result():
    z, x, P, landmarks, _ = swap_scene()
    first, again = (jcbb(z, x, P, landmarks, R, PROBABILITY) for _ in range(2))
    np.testing.assert_array_equal(first.landmark, again.landmark)
    assert (first.nodes, first.capped, first.joint_nis) == (again.nodes, again.capped,
                                                             again.joint_nis)


@pytest.mark.parametrize("m, n", [(0, 5), (3, 0), (0, 0)])
def test_empty_inputs(m, n):
    rng = np.random.default_rng(0)
    z = rng.uniform(0.5, 2.0, (m, 2))
    landmarks = rng.uniform(-2.0, 2.0, (n, 2))
    x, P = np.zeros(3), np.eye(3) * 0.01
    comp = individual_compatibility(z, x, P, landmarks, R, GATE)
    assert comp.d2.shape == (m, n) and comp.e.shape == (m, n, 2)
    assert comp.H.shape == (n, 2, 3) and comp.S.shape == (n, 2, 2)
    for result in (nearest(z, x, P, landmarks, R, GATE),
                   jcbb(z, x, P, landmarks, R, PROBABILITY)):
        assert result.landmark.shape == (m,) and result.landmark.dtype == np.int64
        assert np.all(result.landmark == -1)
        assert not result.capped and result.joint_nis == 0.0
    assert nearest(z, x, P, landmarks, R, GATE).nodes == m
    assert jcbb(z, x, P, landmarks, R, PROBABILITY).nodes == 0


def test_nothing_within_the_gate_pairs_nothing(scene):
    z, x, P, landmarks, _ = scene
    far = landmarks + 50.0
    for result in (nearest(z, x, P, far, R, GATE), jcbb(z, x, P, far, R, PROBABILITY)):
        assert np.all(result.landmark == -1) and result.joint_nis == 0.0
