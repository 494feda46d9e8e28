"""Pure functions: the motion and measurement models, angles, the footprint."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed import models
from testbed.core.geometry import distance_to_polyline
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.worlds.footprint import Circle, Footprint, Rectangle, world_footprint

ROOT = Path(__file__).resolve().parent.parent


def test_wrap_angle_maps_to_minus_pi_exclusive_pi_inclusive():
    a = models.wrap_angle([0.0, math.pi, -math.pi, 3 * math.pi, -0.5, 2 * math.pi + 0.1])
    np.testing.assert_allclose(a, [0.0, math.pi, math.pi, math.pi, -0.5, 0.1], atol=1e-12)


def test_midpoint_motion_model_on_a_straight_line_a_spin_and_an_arc():
    x = np.array([1.0, 2.0, 0.5])
    straight = models.motion(x, np.array([0.1, 0.1]), 0.05)
    np.testing.assert_allclose(straight,
                               [1.0 + 0.1 * math.cos(0.5), 2.0 + 0.1 * math.sin(0.5), 0.5])
    spin = models.motion(x, np.array([-0.01, 0.01]), 0.05)
    np.testing.assert_allclose(spin, [1.0, 2.0, 0.5 + 0.4])
    # an arc of radius R through angle phi: the chord leaves along the mid heading
    radius, phi, base = 0.3, 0.2, 0.05
    u = np.array([(radius - base / 2) * phi, (radius + base / 2) * phi])
    arc = models.motion(np.zeros(3), u, base)
    assert arc[2] == pytest.approx(phi)
    assert math.atan2(arc[1], arc[0]) == pytest.approx(phi / 2)
    assert math.hypot(arc[0], arc[1]) == pytest.approx(radius * phi)  # midpoint: ds, not chord


def test_measurement_model_uses_atan2_of_dy_dx():
    z = models.measure(np.array([1.0, 1.0, math.pi / 2]), np.array([[1.0, 2.0], [2.0, 1.0]]))
    np.testing.assert_allclose(z, [[1.0, 0.0], [1.0, -math.pi / 2]], atol=1e-12)


def test_footprint_signed_distances():
    fp = Footprint((0.0, 0.0), (4.0, 4.0),
                   (Rectangle((2.0, 2.0), (0.5, 0.25), math.pi / 2),),
                   (Circle((1.0, 3.0), 0.2),))
    d = fp.distance([[2.0, 2.0], [2.0, 3.0], [2.5, 2.0], [1.0, 3.5], [1.0, 3.0]])
    np.testing.assert_allclose(d, [-0.25, 0.5, 0.25, 0.3, -0.2], atol=1e-12)
    assert list(fp.is_free([[3.0, 3.0], [0.05, 1.0], [2.0, 2.0]], clearance=0.1)) == [
        True, False, False]


def test_world_footprint_covers_walls_obstacles_and_poles():
    world = load_scenario(find_scenario("paper")).world
    fp = world_footprint(world)
    for wall in world.walls:
        mid = np.mean([wall.start, wall.end], axis=0)
        assert fp.distance([mid])[0] < 0
    for box in world.boxes:
        assert fp.distance([box.center])[0] < 0
    for mark in world.landmarks:
        assert fp.distance([mark.position])[0] == pytest.approx(-mark.radius)
    assert fp.distance([[0.4, 0.4]])[0] > 0.1


def test_the_code_is_ruff_clean():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "testbed", "tests", "examples",
                           "docs", "benchmarks"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("vertices", [3, 60])  # plain floats, and one numpy pass
def test_distance_to_polyline_is_the_distance_to_its_nearest_point(vertices):
    rng = np.random.default_rng(vertices)
    polyline = np.cumsum(rng.normal(0.0, 0.2, (vertices, 2)), axis=0)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(polyline)])
    for point in rng.normal(0.0, 1.0, (50, 2)):
        exact = float(np.min(np.linalg.norm(dense - point, axis=1)))
        assert exact - 1e-3 <= distance_to_polyline(point, polyline) <= exact + 1e-12
