"""The navigation and localisation metrics beside the APE: the shortest possible path (an exact
visibility graph), SPL, jerk, curvature, the relative pose error as evo computes it, and the
innovations' NIS."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from testbed.core.stats import chi2_quantile
from testbed.evaluation.metrics import (
    cubic_fit_third_derivative,
    nis_consistency,
    path_curvature,
    path_jerk,
    relative_pose_errors,
    rpe_pairs,
    rpe_rmse,
)
from testbed.planning.visibility import (
    TOLERANCE,
    _free_points,
    _point_segment_distance,
    _segment_rectangle_distance,
    _segments_clear,
    shortest_path,
    shortest_route,
)
from testbed.worlds.footprint import Circle, Footprint, Rectangle


def _evo_trajectories() -> tuple[np.ndarray, np.ndarray]:
    """The pair of planar trajectories ``evo_rpe`` (evo 1.38.1) was run on: 601 poses at
    50 Hz; the truth x = 0.5 t, y = 0.4 sin(0.5 t), heading along the tangent; the estimate
    off by a few centimetres and degrees, smoothly."""
    t = np.round(np.arange(0, 601) * 0.02, 6)
    x, y = 0.5 * t, 0.4 * np.sin(0.5 * t)
    yaw = np.arctan2(0.2 * np.cos(0.5 * t), 0.5 * np.ones_like(t))
    ex, ey = 0.03 * np.sin(0.7 * t) + 0.004 * t, 0.02 * np.cos(0.4 * t) - 0.02
    eyaw = np.deg2rad(2.0 * np.sin(0.6 * t) + 0.25 * t)
    return np.column_stack([x, y, yaw]), np.column_stack([x + ex, y + ey, yaw + eyaw])


def test_the_relative_pose_error_is_evo_s():
    # `evo_rpe tum truth.tum est.tum --delta 1 --delta_unit m` with -r trans_part and
    # -r angle_rad printed rmse 0.045425 m and 0.029943 rad over 6 pairs, these ones
    truth, estimate = _evo_trajectories()
    assert rpe_pairs(estimate) == [(0, 92), (92, 193), (193, 292), (292, 385), (385, 480),
                                   (480, 575)]
    trans, rot = rpe_rmse(truth, estimate)
    assert trans == pytest.approx(0.045425, abs=1e-6)
    assert rot == pytest.approx(0.029943, abs=1e-6)
    per_pair, _ = relative_pose_errors(truth, estimate)
    np.testing.assert_allclose(per_pair, [0.036537, 0.054057, 0.069666, 0.018742, 0.044200,
                                          0.031072], atol=1e-6)


def test_the_relative_pose_error_of_a_perfect_or_short_estimate():
    truth, _ = _evo_trajectories()
    assert rpe_rmse(truth, truth) == (0.0, 0.0)
    assert rpe_rmse(truth[:50], truth[:50]) == (None, None)  # 0.5 m: no pair


def test_nis_statistics_of_a_consistent_and_an_overconfident_filter():
    rng = np.random.default_rng(5)
    dof = rng.integers(2, 9, size=4000)
    nis = rng.chisquare(dof)
    mean, inside = nis_consistency(nis, dof)
    assert mean == pytest.approx(1.0, abs=0.03) and inside == pytest.approx(0.95, abs=0.01)
    mean, inside = nis_consistency(4.0 * nis, dof)
    assert mean == pytest.approx(4.0, abs=0.12) and inside < 0.5
    assert nis_consistency(np.zeros(0), np.zeros(0, int)) == (None, None)


def test_jerk_and_curvature_of_a_circle_and_a_line():
    t = np.arange(0.0, 10.0, 0.02)
    circle = np.column_stack([0.5 * np.cos(t), 0.5 * np.sin(t)])  # 0.5 m/s round r = 0.5 m
    # |jerk| = v^3 / r^2 = 0.5 m/s^3: 0.25 * 10 s; curvature 1 / r
    assert path_jerk(t, circle) == pytest.approx(2.5, rel=0.01)
    assert path_curvature(circle) == pytest.approx(2.0, rel=0.01)
    line = np.column_stack([0.3 * t, np.zeros_like(t)])
    assert path_jerk(t, line) == pytest.approx(0.0, abs=1e-12)
    assert path_curvature(line) == pytest.approx(0.0, abs=1e-12)
    # standing still, then turning on the spot, adds nothing
    assert path_curvature(np.zeros((50, 2))) == 0.0


@pytest.mark.parametrize(("n", "window"), [(5, 5), (6, 5), (57, 9), (400, 11), (2000, 51)])
def test_the_cubic_fits_derivative_is_scipys_savitzky_golay(n: int, window: int) -> None:
    from scipy.signal import savgol_filter

    samples = np.cumsum(np.random.default_rng(n).normal(size=(n, 2)), axis=0)
    ours = cubic_fit_third_derivative(samples, window, 0.04)
    theirs = savgol_filter(samples, window, 3, deriv=3, delta=0.04, axis=0)
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * np.max(np.abs(theirs)))


def test_the_chi_square_quantile_is_scipy_stats():
    from scipy.stats import chi2

    probabilities = np.array([0.0, 1e-9, 0.025, 0.5, 0.95, 0.975, 0.999, 1.0])
    for dof in (1, 2, 3, 7.5, 60, 4000):
        np.testing.assert_allclose(chi2_quantile(probabilities, dof),
                                   chi2.ppf(probabilities, dof), rtol=1e-12)
    assert chi2_quantile(0.95, 2) == pytest.approx(5.991464547107979, rel=1e-12)
    assert isinstance(chi2_quantile(0.95, 2), float)
    assert chi2_quantile([0.025, 0.975], np.array([2, 3])).shape == (2,)


def _around_disc(distance: float, radius: float) -> float:
    return 2.0 * math.sqrt(distance**2 - radius**2) + radius * (
        math.pi - 2.0 * math.acos(radius / distance))


def test_the_shortest_path_wraps_a_pole_exactly_and_passes_a_gap():
    pole = Footprint((0.0, 0.0), (4.0, 2.0), (), (Circle((2.0, 1.0), 0.2),))
    length, path = shortest_path(pole, 0.1, (0.5, 1.0), (3.5, 1.0))
    assert length == pytest.approx(_around_disc(1.5, 0.3), rel=1e-12)
    assert np.allclose(path[0], (0.5, 1.0)) and np.allclose(path[-1], (3.5, 1.0))
    # two walls with a 0.3 m gap between them: through it, with 0.1 m to spare on each side
    walls = Footprint((0.0, 0.0), (4.0, 2.0), (Rectangle((2.0, 0.5), (0.05, 0.5), 0.0),
                                               Rectangle((2.0, 1.65), (0.05, 0.35), 0.0)), ())
    length, path = shortest_path(walls, 0.1, (0.5, 1.15), (3.5, 1.15))
    assert length == pytest.approx(3.0, abs=1e-9)
    assert shortest_path(walls, 0.16, (0.5, 1.15), (3.5, 1.15))[0] == math.inf  # too wide
    assert shortest_path(pole, 0.1, (2.0, 1.25), (3.5, 1.0))[0] == math.inf  # start not free


def test_the_shortest_path_is_free_and_as_long_as_it_says():
    rng = np.random.default_rng(11)
    for _ in range(15):
        circles = tuple(Circle((float(rng.uniform(0.5, 3.5)), float(rng.uniform(0.3, 2.7))),
                               float(rng.uniform(0.03, 0.25))) for _ in range(8))
        boxes = tuple(Rectangle((float(rng.uniform(0.8, 3.2)), float(rng.uniform(0.5, 2.5))),
                                (float(rng.uniform(0.05, 0.4)), float(rng.uniform(0.05, 0.4))),
                                float(rng.uniform(0, math.pi))) for _ in range(3))
        world = Footprint((0.0, 0.0), (4.0, 3.0), boxes, circles)
        start, goal = (0.15, float(rng.uniform(0.2, 2.8))), (3.85, float(rng.uniform(0.2, 2.8)))
        length, path = shortest_path(world, 0.1, start, goal)
        if not math.isfinite(length):
            continue
        # the polyline draws arcs by chords 2 degrees apart: a hair shorter than the arcs
        drawn = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
        assert length * (1 - 1e-4) <= drawn <= length + 1e-9
        along = np.concatenate([np.linspace(a, b, max(2, int(np.hypot(*(b - a)) / 0.001)))
                                for a, b in pairwise(path)])
        assert np.min(world.distance(along)) >= 0.1 - 1e-4
        assert length >= math.dist(start, goal) - 1e-12


def test_the_graph_s_pruned_checks_are_the_full_checks():
    """The visibility graph measures a point or a segment only against the obstacles whose
    bounding box, grown by the clearance, it meets: that must decide exactly as measuring it
    against every obstacle."""
    rng = np.random.default_rng(5)
    clearance = 0.08
    for _ in range(10):
        circles = tuple(Circle((float(rng.uniform(0, 6)), float(rng.uniform(0, 4))),
                               float(rng.choice([0.02, 0.05, 0.3]))) for _ in range(30))
        boxes = tuple(Rectangle((float(rng.uniform(0, 6)), float(rng.uniform(0, 4))),
                                (float(rng.uniform(0.02, 1.5)), float(rng.uniform(0.02, 0.4))),
                                float(rng.uniform(0, math.pi))) for _ in range(12))
        world = Footprint((0.0, 0.0), (6.0, 4.0), boxes, circles)
        points = rng.uniform((-0.2, -0.2), (6.2, 4.2), size=(4000, 2))
        full = (world.inside_bounds(points, clearance - TOLERANCE)
                & (world.distance(points) >= clearance - TOLERANCE))
        assert np.array_equal(_free_points(world, clearance, points), full)
        assert 0 < full.sum() < len(points)
        a, b = points[:1000], points[1000:2000] * rng.uniform(0.0, 1.0, size=(1000, 1))
        reach = np.array([c.radius for c in circles]) + clearance - TOLERANCE
        centres = np.array([c.center for c in circles])
        full = np.all(_point_segment_distance(centres[None], a[:, None], b[:, None])
                      >= reach[None], axis=1)
        for rect in boxes:
            full &= _segment_rectangle_distance(rect, a, b) >= clearance - TOLERANCE
        assert np.array_equal(_segments_clear(world, clearance, a, b), full)
        assert 0 < full.sum() < len(a)


def test_the_common_tangents_in_small_batches_make_the_same_graph(monkeypatch):
    """The common tangents of the circle pairs are made and tested a batch of pairs at a time:
    however small the batches, the shortest paths are the same, to the bit."""
    import testbed.planning.visibility as visibility

    rng = np.random.default_rng(7)
    circles = tuple(Circle((float(rng.uniform(0.5, 5.5)), float(rng.uniform(0.5, 3.5))),
                           float(rng.choice([0.02, 0.2]))) for _ in range(15))
    boxes = tuple(Rectangle((float(rng.uniform(0.5, 5.5)), float(rng.uniform(0.5, 3.5))),
                            (float(rng.uniform(0.05, 0.8)), float(rng.uniform(0.05, 0.3))),
                            float(rng.uniform(0, math.pi))) for _ in range(8))
    world = Footprint((0.0, 0.0), (6.0, 4.0), boxes, circles)
    stops = [(0.2, 0.2), (5.8, 3.8), (0.2, 3.8)]
    whole = shortest_route(world, 0.08, stops)
    monkeypatch.setattr(visibility, "PAIRS", 7)
    batched = shortest_route(world, 0.08, stops)
    assert batched[0] == whole[0] and all(math.isfinite(length) for length in whole[0])
    assert all(np.array_equal(a, b) for a, b in zip(batched[1], whole[1], strict=True))


def test_a_run_reports_how_it_drove_against_the_shortest_path(tmp_path):
    import json

    from testbed.cli.main import main

    from .conftest import DATA

    out = tmp_path / "r.json"
    assert main(["run", str(DATA / "short.toml"), "--quiet", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    # the fixed route: start, its waypoint, the goal, on an open lane
    assert results["optimal_path_m"] == pytest.approx(1.2 + 0.4, abs=0.01)
    # the follower rounds the waypoint's corner, so it drives less than the route through it
    assert results["goal_reached"] and results["distance_m"] < results["optimal_path_m"]
    assert results["spl"] == 1.0
    assert results["path_curvature"] > 0.0 and results["path_jerk"] > 0.0
    for name, row in results["estimators"].items():
        assert row["rpe_trans_m"] is not None and row["rpe_rot_rad"] is not None
        assert (row["nis_mean"] is None) == (name == "odometry")
    assert 0.8 <= results["estimators"]["ekf"]["nis_in_bounds"] <= 1.0
