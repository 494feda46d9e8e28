"""Finding a lost robot's pose from poles whose identity is unknown
(``testbed.loop.global_match``): an irregular map with false detections and repeated
observations, a regular grid's symmetry (ambiguous: None) and a cue that breaks it, too few
points, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.loop.global_match import GlobalMatch, cluster_points, match_points

TOLERANCE = 0.025  # [m]
NOISE = 0.005  # [m] per point and axis
LIDAR_RANGE = 0.5  # [m]


def _rotation(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def _to_common(world_xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Points in the world (m, 2) in the common frame of ``pose``: the inverse transform."""
    return (world_xy - np.array(pose[:2])) @ _rotation(pose[2])


def _irregular_map(seed: int = 7, count: int = 80, spacing: float = 0.3) -> np.ndarray:
    """Landmarks at random in a 4 x 4 m room, none closer than ``spacing`` to another."""
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    while len(kept) < count:
        candidate = rng.uniform(0.0, 4.0, 2)
        if all(np.hypot(*(candidate - other)) >= spacing for other in kept):
            kept.append(candidate)
    return np.array(kept)


def _scene(landmarks: np.ndarray, rng: np.random.Generator, repeats: int = 1,
           false_points: int = 2, min_seen: int = 4, margin: float = 0.5,
           heading: float | None = None):
    """A pose drawn at random (``margin`` inside the landmarks' bounds) from which at least
    ``min_seen`` landmarks lie within the lidar's range; each seen ``repeats`` times with
    independent noise, in the common frame, shuffled, with ``false_points`` false detections
    (none within 4 tolerances of a landmark); ``heading`` [rad] the pose's, if given. Returns
    the pose, the points and each point's true landmark (-1: false)."""
    low, high = landmarks.min(axis=0) + margin, landmarks.max(axis=0) - margin
    while True:
        theta = float(rng.uniform(-math.pi, math.pi)) if heading is None else heading
        pose = (*rng.uniform(low, high), theta)
        seen = np.flatnonzero(np.hypot(*(landmarks - np.array(pose[:2])).T) <= LIDAR_RANGE)
        if len(seen) >= min_seen:
            break
    truth = np.repeat(seen, repeats)
    points = _to_common(landmarks[truth], pose) + rng.normal(0.0, NOISE, (len(truth), 2))
    false: list[np.ndarray] = []
    while len(false) < false_points:
        radius, bearing = LIDAR_RANGE * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        point = np.array([radius * math.cos(bearing), radius * math.sin(bearing)])
        world = _rotation(pose[2]) @ point + np.array(pose[:2])
        if np.min(np.hypot(*(landmarks - world).T)) > 4 * TOLERANCE:
            false.append(point)
    points = np.vstack([points, *false]) if false else points
    truth = np.concatenate([truth, np.full(false_points, -1)])
    order = rng.permutation(len(points))
    return pose, points[order], truth[order]


def _assert_found(found: GlobalMatch | None, pose, truth: np.ndarray) -> None:
    assert found is not None
    x, y, theta = found.pose
    assert math.hypot(x - pose[0], y - pose[1]) < 0.01
    assert abs(math.remainder(theta - pose[2], 2 * math.pi)) < math.radians(1.0)
    assert found.landmark.dtype == np.int64 and found.landmark.shape == truth.shape
    assert np.array_equal(found.landmark, truth)
    assert found.inliers == int(np.count_nonzero(truth >= 0))
    assert found.distinct == len(np.unique(truth[truth >= 0]))


def _grid(spacing: float = 0.4, nx: int = 10, ny: int = 8) -> np.ndarray:
    """A regular grid of poles, ``spacing`` [m] apart (80 by default: 3.6 x 2.8 m)."""
    gx, gy = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


# -- an irregular map ----------------------------------------------------------------------


# Five poles seen or more: with four and two false points, another place in this room fits
# four of the six points about one time in twelve (one in five at 3 cm), and the match is
# None (test_never_a_wrong_pose below)


@pytest.mark.parametrize("trial", range(8))
def test_irregular_map_pose_and_identities_with_false_points(trial):
    landmarks = _irregular_map()
    pose, points, truth = _scene(landmarks, np.random.default_rng(100 + trial), min_seen=5)
    _assert_found(match_points(points, landmarks, TOLERANCE), pose, truth)


@pytest.mark.parametrize("trial", range(4))
def test_repeated_observations_of_the_same_poles(trial):
    landmarks = _irregular_map()
    pose, points, truth = _scene(landmarks, np.random.default_rng(200 + trial), repeats=3)
    found = match_points(points, landmarks, TOLERANCE)
    _assert_found(found, pose, truth)
    assert found is not None and found.inliers == 3 * found.distinct


def test_never_a_wrong_pose_however_few_poles_are_seen():
    # four poles seen, two false points, a wide tolerance: some draws are ambiguous (None),
    # none is answered wrong
    landmarks = _irregular_map()
    found = 0
    for trial in range(40):
        pose, points, truth = _scene(landmarks, np.random.default_rng(900 + trial), min_seen=4)
        match = match_points(points, landmarks, 0.03)
        if match is not None:
            _assert_found(match, pose, truth)
            found += 1
    assert 25 <= found < 40


def test_the_answer_is_deterministic_and_the_input_untouched():
    landmarks = _irregular_map()
    pose, points, truth = _scene(landmarks, np.random.default_rng(300), repeats=2)
    before = points.copy(), landmarks.copy()
    first = match_points(points, landmarks, TOLERANCE)
    second = match_points(points, landmarks, TOLERANCE)
    assert first is not None and second is not None
    assert first.pose == second.pose and np.array_equal(first.landmark, second.landmark)
    _assert_found(first, pose, truth)
    assert np.array_equal(points, before[0]) and np.array_equal(landmarks, before[1])


@pytest.mark.parametrize("heading", [math.pi - 1e-4, math.pi, -math.pi + 1e-4])
def test_a_pose_near_the_wrap_of_the_heading(heading):
    landmarks = _irregular_map()
    pose, points, truth = _scene(landmarks, np.random.default_rng(400), heading=heading)
    found = match_points(points, landmarks, TOLERANCE)
    _assert_found(found, pose, truth)
    assert found is not None and -math.pi < found.pose[2] <= math.pi


# -- symmetric maps ------------------------------------------------------------------------


def test_a_regular_grid_with_two_poles_seen_is_ambiguous():
    landmarks = _grid()
    pose = (1.5, 1.3, 0.3)
    seen = landmarks[[np.argmin(np.hypot(*(landmarks - p).T)) for p in ((1.6, 1.2), (1.6, 1.6))]]
    points = _to_common(seen, pose)
    assert match_points(points, landmarks, TOLERANCE, min_inliers=2) is None
    assert match_points(np.repeat(points, 3, axis=0), landmarks, TOLERANCE) is None


def test_a_regular_grid_is_ambiguous_however_many_poles_are_seen():
    landmarks = _grid()
    rng = np.random.default_rng(500)
    _, points, _ = _scene(landmarks, rng, false_points=0, min_seen=6)
    assert match_points(points, landmarks, TOLERANCE) is None


def test_a_hole_in_the_grid_is_no_cue():
    # only what is seen counts: the poles around a missing one fit the full grid elsewhere
    landmarks = _grid()
    hole = int(np.argmin(np.hypot(*(landmarks - np.array([1.6, 1.2])).T)))
    holed = np.delete(landmarks, hole, axis=0)
    pose = (1.6, 1.2, 0.7)
    seen = holed[np.hypot(*(holed - np.array(pose[:2])).T) <= 0.6]
    assert len(seen) == 8  # the hole's neighbours and diagonals
    assert match_points(_to_common(seen, pose), holed, TOLERANCE) is None


def test_a_pole_off_the_grid_breaks_its_symmetry():
    landmarks = _grid()
    cue = int(np.argmin(np.hypot(*(landmarks - np.array([1.6, 1.2])).T)))
    landmarks[cue] += (0.13, 0.07)
    rng = np.random.default_rng(600)
    pose = (1.7, 1.3, -2.0)
    seen = np.flatnonzero(np.hypot(*(landmarks - np.array(pose[:2])).T) <= LIDAR_RANGE)
    assert cue in seen and len(seen) >= 4
    truth = np.repeat(seen, 2)
    points = _to_common(landmarks[truth], pose) + rng.normal(0.0, NOISE, (len(truth), 2))
    _assert_found(match_points(points, landmarks, TOLERANCE), pose, truth)


# -- too little, and bad input ---------------------------------------------------------------


def test_fewer_points_on_landmarks_than_min_inliers_is_none():
    landmarks = _irregular_map()
    _, points, truth = _scene(landmarks, np.random.default_rng(700), false_points=0)
    true_count = len(truth)
    assert match_points(points, landmarks, TOLERANCE, min_inliers=true_count) is not None
    assert match_points(points, landmarks, TOLERANCE, min_inliers=true_count + 1) is None
    assert match_points(points[:3], landmarks, TOLERANCE) is None  # min_inliers 4
    assert match_points(points, landmarks, TOLERANCE, min_distinct=true_count + 1) is None


def test_points_on_no_landmark_are_none():
    landmarks = _irregular_map()
    far = np.array([[50.0, 50.0], [50.5, 50.0], [50.0, 50.7], [50.3, 50.3]])
    # a transform maps any pair onto some pair: but no four points fit the map's poles
    assert match_points(far, landmarks, TOLERANCE) is None


@pytest.mark.parametrize("points", [np.zeros((0, 2)), np.zeros(0), np.zeros((1, 2))])
def test_empty_or_single_input_is_none(points):
    assert match_points(points, _irregular_map(), TOLERANCE) is None


def test_an_empty_map_is_none():
    points = np.array([[0.0, 0.0], [0.3, 0.0]])
    assert match_points(points, np.zeros((0, 2)), TOLERANCE) is None
    assert match_points(points, np.zeros((1, 2)), TOLERANCE, min_inliers=1) is None


def test_points_not_finite_are_left_out():
    landmarks = _irregular_map()
    pose, points, truth = _scene(landmarks, np.random.default_rng(800))
    points = np.vstack([points, [[math.nan, 0.0], [math.inf, 1.0]]])
    truth = np.concatenate([truth, [-1, -1]])
    _assert_found(match_points(points, landmarks, TOLERANCE), pose, truth)


@pytest.mark.parametrize("kwargs", [{"tolerance": 0.0}, {"tolerance": -1.0},
                                    {"tolerance": math.nan}, {"max_pair_distance": 0.0}])
def test_bad_parameters_raise(kwargs):
    arguments = {"tolerance": TOLERANCE, **kwargs}
    with pytest.raises(ValueError):
        match_points(np.zeros((3, 2)), _irregular_map(), **arguments)


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        match_points(np.zeros((3, 3)), _irregular_map(), TOLERANCE)
    with pytest.raises(ValueError):
        match_points(np.zeros((3, 2)), np.zeros((4, 3)), TOLERANCE)


# -- clustering ------------------------------------------------------------------------------


def test_clusters_chain_points_closer_than_the_distance():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [0.02, 0.0], [0.04, 0.0], [1.01, 0.0],
                       [2.0, 0.0]])
    assert cluster_points(points, 0.025).tolist() == [0, 1, 0, 0, 1, 2]
    assert cluster_points(points, 0.015).tolist() == [0, 1, 2, 3, 1, 4]
    assert cluster_points(np.zeros((0, 2)), 0.1).tolist() == []
