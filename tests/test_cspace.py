"""The configuration space: interpolated clearance, free points, free segments, connectivity.

Every check is against known values or the footprint's exact signed distance
(:meth:`Footprint.distance`) combined with the exact distance to the edge of the bounds, never
against the grid the code builds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.planning.cspace import REACH, ConfigurationSpace
from testbed.worlds.footprint import Circle, Footprint, Rectangle

# Bounds that are not a whole number of cells, an oriented rectangle, a circle and a 2 mm wall
# (much thinner than any grid used here).
WORLD = Footprint(
    (-1.0, -0.5), (2.5, 1.73),
    rectangles=(Rectangle((0.6, 0.4), (0.3, 0.1), 0.6),
                Rectangle((1.0, 1.2), (0.001, 0.3), 0.0)),
    circles=(Circle((1.7, 0.6), 0.25),),
)


def exact_clearance(fp, points):
    """Exact signed clearance: the nearer of the obstacles and the edge of the bounds, capped
    at REACH (the grid is documented as exact only up to REACH)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    lo, hi = np.asarray(fp.bounds_min), np.asarray(fp.bounds_max)
    edge = np.min(np.concatenate([pts - lo, hi - pts], axis=1), axis=1)
    return np.minimum(np.minimum(fp.distance(pts), edge), REACH)


def random_points(fp, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(fp.bounds_min, fp.bounds_max, size=(n, 2))


def segment_min_clearance(fp, a, b, step=1e-4):
    """The exact clearance's minimum over the segment, sampled every ``step`` [m]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(2, math.ceil(np.hypot(*(b - a)) / step) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return float(exact_clearance(fp, a + t * (b - a)).min())


# ---------------------------------------------------------------- clearance


@pytest.mark.parametrize("resolution", [0.01, 0.05])
def test_interpolated_clearance_is_within_h_over_sqrt2_of_the_exact_one(resolution):
    cs = ConfigurationSpace(WORLD, 0.2, resolution)
    pts = random_points(WORLD, 4000, seed=11)
    got = cs.clearance(pts)
    exact = exact_clearance(WORLD, pts)
    bound = resolution / math.sqrt(2.0)
    assert got.shape == (len(pts),)
    assert np.max(np.abs(got - exact)) <= bound
    # the points really exercise obstacles, insides, the edge and the REACH cap
    assert np.sum(exact < 0.0) > 50
    assert np.sum(exact == REACH) > 50
    assert np.sum((exact > 0.0) & (exact < 0.1)) > 200


@pytest.mark.parametrize("resolution", [0.01, 0.05])
def test_clearance_at_agrees_with_clearance_for_single_points(resolution):
    cs = ConfigurationSpace(WORLD, 0.2, resolution)
    pts = random_points(WORLD, 2000, seed=12)
    # include the corners of the bounds and points on the edges
    (x0, y0), (x1, y1) = WORLD.bounds_min, WORLD.bounds_max
    pts = np.vstack([pts, [[x0, y0], [x1, y1], [x0, y1], [x1, y0], [x1, 0.3], [0.2, y1]]])
    batch = cs.clearance(pts)
    single = np.array([cs.clearance_at(x, y) for x, y in pts])
    np.testing.assert_allclose(single, batch, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(cs.clearance(pts[5]), [batch[5]], rtol=0.0, atol=1e-12)


def test_clearance_known_values_in_an_empty_room():
    cs = ConfigurationSpace(Footprint((0.0, 0.0), (4.0, 3.0), (), ()), 0.1, 0.01)
    # the edge distance is linear along the grid, so interpolation reproduces it exactly
    np.testing.assert_allclose(cs.clearance([[0.3, 1.5], [2.0, 0.123], [3.95, 1.0]]),
                               [0.3, 0.123, 0.05], atol=1e-12)
    assert cs.clearance_at(2.0, 1.5) == pytest.approx(REACH, abs=1e-12)  # capped far inside
    assert cs.clearance_at(-0.5, 1.0) == -1.0  # off the grid counts as blocked
    assert not cs.is_free(-0.5, 1.0)


def test_clearance_inside_an_obstacle_is_negative():
    fp = Footprint((0.0, 0.0), (3.0, 3.0), (Rectangle((1.0, 1.0), (0.3, 0.2), 0.4),),
                   (Circle((2.2, 2.0), 0.3),))
    cs = ConfigurationSpace(fp, 0.1, 0.01)
    m = cs.margin
    assert cs.clearance_at(1.0, 1.0) == pytest.approx(-0.2, abs=m)
    assert cs.clearance_at(2.2, 2.0) == pytest.approx(-0.3, abs=m)
    assert cs.clearance_at(2.2, 2.5) == pytest.approx(0.2, abs=m)


# ---------------------------------------------------------------- is_free


@pytest.mark.parametrize("resolution", [0.01, 0.05])
def test_is_free_is_conservative(resolution):
    inflation = 0.15
    cs = ConfigurationSpace(WORLD, inflation, resolution)
    pts = random_points(WORLD, 4000, seed=13)
    exact = exact_clearance(WORLD, pts)
    free = np.array([cs.is_free(x, y) for x, y in pts])
    assert free.sum() > 500
    assert np.all(exact[free] > inflation)
    # and not needlessly so: interpolation is off by at most h/sqrt(2), the test by as much
    assert np.all(free[exact > inflation + 2.0 * resolution / math.sqrt(2.0) + 1e-9])


# ---------------------------------------------------------------- segment_free


def test_segment_passing_an_obstacle_with_room_to_spare_is_free_and_one_through_it_is_not():
    inflation = 0.1
    fp = Footprint((0.0, 0.0), (3.0, 2.0), (Rectangle((1.5, 1.0), (0.2, 0.2), 0.0),), ())
    cs = ConfigurationSpace(fp, inflation, 0.01)
    assert cs.segment_free((0.5, 1.5), (2.5, 1.5))  # 0.3 m from the box's top face
    assert cs.segment_free((0.5, 0.5), (2.5, 0.5))
    assert not cs.segment_free((0.5, 1.0), (2.5, 1.0))  # straight through the box
    assert not cs.segment_free((0.5, 1.27), (2.5, 1.27))  # 7 cm from it: closer than inflation
    assert not cs.segment_free((0.5, 1.0), (1.5, 1.0))  # ends inside it
    assert not cs.segment_free((0.5, 1.0), (3.5, 1.0))  # ends outside the bounds


@pytest.mark.parametrize("resolution", [0.01, 0.05])
def test_segment_grazing_a_thin_wall_is_rejected(resolution):
    # a 2 mm wall, x in [1.499, 1.501], y in [0.5, 1.5]
    wall = Rectangle((1.5, 1.0), (0.001, 0.5), 0.0)
    fp = Footprint((0.0, 0.0), (3.0, 2.2), (wall,), ())
    for inflation in (0.0, 0.005, 0.1):
        cs = ConfigurationSpace(fp, inflation, resolution)
        # straight across the wall
        assert not cs.segment_free((0.5, 1.0), (2.5, 1.0))
        assert not cs.segment_free((0.5, 0.7), (2.5, 1.3))
        # past the wall's tip, 3 mm closer than the inflation (through it if inflation is 0)
        y = 1.5 + inflation - 0.003
        assert not cs.segment_free((0.5, y), (2.5, y))
        assert not cs.segment_free((2.5, y), (0.5, y))
        # past the tip with room to spare
        y = 1.5 + inflation + 2.0 * cs.margin + 0.002
        assert cs.segment_free((0.5, y), (2.5, y))


def test_zero_length_segments_are_as_free_as_their_point():
    cs = ConfigurationSpace(WORLD, 0.1, 0.01)
    for p in [(-0.5, 0.5), (2.2, 1.5), (0.6, 0.4), (1.7, 0.6), (1.0, 1.2), (-0.95, 0.0)]:
        assert cs.segment_free(p, p) == cs.is_free(*p)
    assert cs.segment_free((-0.5, 0.5), (-0.5, 0.5))
    assert not cs.segment_free((0.6, 0.4), (0.6, 0.4))  # inside the rectangle


def random_segments(fp, n, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(fp.bounds_min, fp.bounds_max, size=(n, 2))
    b = a + rng.normal(0.0, 0.4, size=(n, 2))
    return a, b


@pytest.mark.parametrize("resolution", [0.01, 0.05])
def test_accepted_random_segments_keep_the_exact_clearance_above_inflation(resolution):
    for inflation in (0.02, 0.1):
        cs = ConfigurationSpace(WORLD, inflation, resolution)
        starts, ends = random_segments(WORLD, 150, seed=14)
        accepted = 0
        for a, b in zip(starts, ends, strict=True):
            if cs.segment_free(tuple(a), tuple(b)):
                accepted += 1
                assert segment_min_clearance(WORLD, a, b) > inflation, (a, b)
        assert accepted > 40


def test_random_segments_with_clearance_to_spare_are_accepted():
    # Interpolation errs by at most h/sqrt(2) and the test demands that much on top, so
    # acceptance is only guaranteed above inflation + 2 h/sqrt(2) (see the corridor test
    # below); next to convex obstacles the interpolation overestimates, and in this world
    # every segment clearing inflation + h/sqrt(2) + 2 mm is accepted.
    resolution, inflation, slack = 0.01, 0.1, 0.002
    cs = ConfigurationSpace(WORLD, inflation, resolution)
    starts, ends = random_segments(WORLD, 300, seed=15)
    roomy = 0
    for a, b in zip(starts, ends, strict=True):
        if segment_min_clearance(WORLD, a, b, step=1e-3) > inflation + cs.margin + slack:
            roomy += 1
            assert cs.segment_free(tuple(a), tuple(b)), (a, b)
    assert roomy > 80


def test_acceptance_on_a_corridor_midline_needs_up_to_two_margins():
    # Between two walls the clearance peaks on the midline; with the midline halfway between
    # grid rows the interpolation cuts the peak by h/2, so a midline whose exact clearance is
    # inflation + 1.5 h/sqrt(2) is rejected, and one at inflation + 2 h/sqrt(2) is accepted.
    h, inflation, y = 0.01, 0.1, 0.505
    margin = h / math.sqrt(2.0)
    for spare, expected in ((1.5 * margin, False), (2.0 * margin + 1e-4, True)):
        half = inflation + spare
        fp = Footprint((0.0, 0.0), (2.0, 1.2),
                       (Rectangle((1.0, y - half - 0.1), (0.5, 0.1), 0.0),
                        Rectangle((1.0, y + half + 0.1), (0.5, 0.1), 0.0)), ())
        cs = ConfigurationSpace(fp, inflation, h)
        assert fp.distance([[1.0, y]])[0] == pytest.approx(half, abs=1e-12)
        assert cs.clearance_at(1.0, y) == pytest.approx(half - h / 2, abs=1e-9)
        assert cs.segment_free((0.7, y), (1.3, y)) is expected
        assert cs.is_free(1.0, y) is expected


# ---------------------------------------------------------------- connected


def divided_room(door):
    """A 3 x 2 m room split at x = 1.5 by a 4 cm wall, with a door of width ``door`` centred
    at y = 1 (no door if 0)."""
    if door == 0:
        walls = (Rectangle((1.5, 1.0), (0.02, 1.1), 0.0),)
    else:
        low, high = 1.0 - door / 2, 1.0 + door / 2
        walls = (Rectangle((1.5, (low - 0.1) / 2), (0.02, (low + 0.1) / 2), 0.0),
                 Rectangle((1.5, (high + 2.1) / 2), (0.02, (2.1 - high) / 2), 0.0))
    return Footprint((0.0, 0.0), (3.0, 2.0), walls, ())


def test_a_wall_across_the_room_disconnects_and_a_wide_door_reconnects():
    inflation = 0.15
    left, right = (0.75, 1.0), (2.25, 1.0)
    closed = ConfigurationSpace(divided_room(0.0), inflation, 0.01)
    assert closed.is_free(*left) and closed.is_free(*right)
    assert closed.connected(left, left)
    assert not closed.connected(left, right)
    assert not closed.connected(right, left)

    door = 2 * inflation + 0.1
    fp = divided_room(door)
    np.testing.assert_allclose(fp.distance([[1.5, 1.0]]), [door / 2], atol=1e-12)
    opened = ConfigurationSpace(fp, inflation, 0.01)
    assert opened.connected(left, right)
    assert opened.segment_free((1.0, 1.0), (2.0, 1.0))  # straight through the door

    narrow = ConfigurationSpace(divided_room(2 * inflation - 0.02), inflation, 0.01)
    assert not narrow.connected(left, right)


def test_a_free_point_is_connected_to_itself_and_to_what_a_free_segment_reaches():
    # empty room; inflation 0.195 puts the free boundary at x = 0.20207, between the grid
    # columns at 0.20 (not free) and 0.21 (free); x = 0.2025 is free but rounds to 0.20
    cs = ConfigurationSpace(Footprint((0.0, 0.0), (2.0, 1.0), (), ()), 0.195, 0.01)
    a, b = (0.2025, 0.5), (1.0, 0.5)
    assert cs.is_free(*a) and cs.is_free(*b)
    assert cs.segment_free(a, b)
    assert cs.connected(a, b)
    assert cs.connected(a, a)
