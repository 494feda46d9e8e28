"""The scan pole detector (testbed.sensors.detection) on synthetic scans: rays from the origin
meeting circles and line segments exactly, as the shipped lidar casts them (91 rays over 90
degrees, 0.5 m range), with its noise (1 cm per ray, 1% dropouts) where a test says so."""

from __future__ import annotations

import ast
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from testbed.models import poles_reported
from testbed.sensors import detection
from testbed.sensors.detection import (
    Detections,
    DetectorConfig,
    detect_poles,
    fit_circle,
    locate_pole,
    segments,
)
from testbed.sensors.lidar import centre_distance

ANGLES = np.radians(np.linspace(-45.0, 45.0, 91))
MAX_RANGE = 0.5  # [m]
SIGMA = 0.01  # [m] the shipped lidar's range noise per ray
DROPOUT = 0.01
R = 0.02  # [m] a landmark pole's radius
DEFAULT = DetectorConfig()
PRECISE = DetectorConfig(ray_sigma=1e-4)  # what the lidar tells it of noise-free rays

Circle = tuple[float, float, float]  # centre x, y [m], radius [m]
Segment = tuple[tuple[float, float], tuple[float, float]]  # its two ends [m]


def cast(circles: Sequence[Circle] = (), walls: Sequence[Segment] = (),
         angles: np.ndarray = ANGLES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays from the origin at ``angles``: each one's range to the nearest circle or segment
    it meets, capped at MAX_RANGE (max range and not hit where it meets none within range),
    and which it met (circles 0.., then segments; -1 none)."""
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    best = np.full(len(angles), np.inf)
    which = np.full(len(angles), -1)
    for k, (cx, cy, radius) in enumerate(circles):
        along = u @ np.array([cx, cy])
        disc = along**2 - (cx * cx + cy * cy - radius * radius)
        t = np.where(disc > 0, along - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        t = np.where(t > 0, t, np.inf)
        nearer = t < best
        best[nearer], which[nearer] = t[nearer], k
    for j, (p, q) in enumerate(walls):
        p, d = np.asarray(p, float), np.asarray(q, float) - np.asarray(p, float)
        den = u[:, 1] * d[0] - u[:, 0] * d[1]  # t u = p + s d, solved by Cramer's rule
        ok = np.abs(den) > 1e-15
        safe = np.where(ok, den, 1.0)
        t = (p[1] * d[0] - p[0] * d[1]) / safe
        s = (u[:, 0] * p[1] - u[:, 1] * p[0]) / safe
        t = np.where(ok & (t > 0) & (s >= 0) & (s <= 1), t, np.inf)
        nearer = t < best
        best[nearer], which[nearer] = t[nearer], len(circles) + j
    hit = best <= MAX_RANGE
    return np.where(hit, best, MAX_RANGE), hit, np.where(hit, which, -1)


def noisy(ranges: np.ndarray, hit: np.ndarray,
          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The rays as the shipped lidar measures them (testbed.sensors.lidar.Lidar.cast): range
    noise, dropouts, ranges clipped to the range."""
    noise = rng.standard_normal(len(ranges))
    kept = rng.random(len(ranges)) >= DROPOUT
    hit = hit & kept
    return np.where(hit, np.clip(ranges + SIGMA * noise, 0.0, MAX_RANGE), MAX_RANGE), hit


def pole(distance: float, bearing_deg: float, radius: float = R) -> Circle:
    b = math.radians(bearing_deg)
    return (distance * math.cos(b), distance * math.sin(b), radius)


def wall(distance: float, normal_deg: float, half_length: float = 2.0) -> Segment:
    """A straight wall ``distance`` [m] from the lidar, its normal at ``normal_deg``."""
    n = np.array([math.cos(math.radians(normal_deg)), math.sin(math.radians(normal_deg))])
    t = np.array([-n[1], n[0]])
    a, b = distance * n - half_length * t, distance * n + half_length * t
    return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))


def detect(ranges, hit, config: DetectorConfig = DEFAULT) -> Detections:
    return detect_poles(ANGLES, ranges, hit, config, MAX_RANGE)


def oracle(ranges, hit, which, index: int = 0) -> tuple[float, float] | None:
    """The oracle's observation of circle ``index`` (testbed.sensors.lidar.Lidar.oracle, in
    the lidar's frame): told which rays hit it, their mean angle and the median centre
    distance."""
    label = np.where(hit, which, -1)
    if index not in poles_reported(label, hit, ranges, 2):
        return None
    rays = label == index
    bearing = float(np.mean(ANGLES[rays]))
    return centre_distance(ranges[rays], ANGLES[rays] - bearing, R), bearing


# -- the pieces -------------------------------------------------------------------------------


def test_segments_cut_at_range_jumps_and_at_two_rays_that_returned_nothing():
    r = np.array([0.3, 0.31, 0.32, 0.45, 0.46, 0.5, 0.47, 0.2, 0.5, 0.5, 0.21, 0.22])
    hit = np.array([1, 1, 1, 1, 1, 0, 1, 1, 0, 0, 1, 1], dtype=bool)
    # 0.32 -> 0.45 is a jump; the dropout at 5 lies between 0.46 and 0.47 (agreeing), so it
    # does not cut; 0.47 -> 0.2 is a jump; the two dropouts at 8, 9 cut
    assert segments(r, hit, 0.05) == [(0, 2), (3, 6), (7, 7), (10, 11)]
    # a single dropout between rays whose ranges do not agree cuts like a jump
    assert segments(np.array([0.3, 0.5, 0.4]), np.array([True, False, True]), 0.05) == [
        (0, 0), (2, 2)]
    assert segments(np.full(4, 0.5), np.zeros(4, dtype=bool), 0.05) == []


def test_fit_circle_recovers_an_exact_circle_free_or_with_its_radius_fixed():
    centre, radius = np.array([0.3, 0.05]), 0.02
    a = np.radians(np.linspace(120, 240, 9))  # the side facing the lidar at the origin
    points = centre + radius * np.column_stack([np.cos(a), np.sin(a)])
    free = fit_circle(points, 0.03, sigma=0.01, fixed=False)
    np.testing.assert_allclose(free.centre, centre, atol=1e-9)
    assert free.radius == pytest.approx(radius, abs=1e-9)
    assert free.rms < 1e-9 and free.radius_sd > 0.0
    fixed = fit_circle(points, radius, sigma=0.01, fixed=True)
    np.testing.assert_allclose(fixed.centre, centre, atol=1e-9)
    assert fixed.radius == radius and fixed.radius_sd == 0.0
    cov = fixed.covariance
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    # with 1 cm noise, 9 points on a 2 cm circle do not determine its radius: the default
    # fixes it; with 0.1 mm they do
    assert fit_circle(points, radius, sigma=0.01).radius_sd == 0.0
    assert fit_circle(points, radius, sigma=1e-4).radius_sd > 0.0


def test_fit_circle_with_two_points_puts_the_centre_beyond_them():
    centre = np.array([0.3, 0.0])
    a = np.radians([160.0, 200.0])
    points = centre + R * np.column_stack([np.cos(a), np.sin(a)])
    fit = fit_circle(points, R)  # two points: the radius fixed, whatever is asked
    np.testing.assert_allclose(fit.centre, centre, atol=1e-9)
    assert fit.radius_sd == 0.0


def test_locate_pole_reads_the_bearing_from_which_rays_it_stopped():
    """With imprecise ranges the bearing is the middle of the outermost rays, and its variance
    that of an even spread over where the pole could be and stop just those rays: wide when
    its outline could be anywhere in a spacing, narrow when just fitting."""
    spacing = math.radians(1.0)
    for distance, offset in ((0.3, 0.0), (0.3, 0.37), (0.45, 0.21)):
        ranges, hit, _ = cast([pole(distance, offset)])
        rays = np.flatnonzero(hit)
        d, b, cov = locate_pole(ANGLES[rays], ranges[rays], R, spacing, SIGMA)
        assert d == pytest.approx(distance, abs=2e-3)
        assert abs(math.degrees(b) - offset) <= 0.5
        assert math.sqrt(cov[1, 1]) <= spacing / math.sqrt(12.0) * 1.01
        assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_the_module_is_free_of_the_simulator():
    """lidar.py imports it: it must import neither the simulator nor lidar.py."""
    tree = ast.parse(Path(detection.__file__).read_text(encoding="utf-8"))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {a.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for a in node.names}
    assert not {m for m in imported if m and (m.startswith("testbed.sim")
                                              or m == "testbed.sensors.lidar")}


def test_an_empty_scan_has_no_detections_of_the_right_shapes():
    found = detect(np.full(91, MAX_RANGE), np.zeros(91, dtype=bool))
    assert len(found) == 0
    assert found.covariances.shape == (0, 2, 2)
    assert found.first.dtype == np.int64 and found.last.dtype == np.int64


# -- one pole ---------------------------------------------------------------------------------


@pytest.mark.parametrize("distance", [0.2, 0.25, 0.3, 0.35, 0.4, 0.45])
@pytest.mark.parametrize("bearing_deg", [0.0, 0.25, 0.5, 7.7, -13.4, 30.9])
def test_one_pole_alone_is_found_once_where_it_is(distance, bearing_deg):
    ranges, hit, which = cast([pole(distance, bearing_deg)])
    found = detect(ranges, hit, PRECISE)
    assert len(found) == 1
    assert found.ranges[0] == pytest.approx(distance, abs=2e-3)
    assert math.degrees(found.bearings[0]) == pytest.approx(bearing_deg, abs=0.3)
    assert found.radii[0] == pytest.approx(R, abs=1e-4)  # precise rays determine it
    rays = np.flatnonzero(which == 0)
    assert (found.first[0], found.last[0]) == (rays[0], rays[-1])
    # told the rays have 1 cm noise it trusts their ranges less, and the bearing is what the
    # rays it stopped tell: within half a spacing, as the oracle's mean of their angles is
    rough = detect(ranges, hit)
    assert len(rough) == 1
    assert rough.ranges[0] == pytest.approx(distance, abs=2e-3)
    assert math.degrees(rough.bearings[0]) == pytest.approx(bearing_deg, abs=0.5)


def test_noise_free_accuracy_against_the_oracle():
    """The worst errors over poles anywhere at 0.2-0.45 m and +-30 degrees (measured over
    2000): told the rays are precise, 0.03 mm and 0.01 degree; told they have 1 cm noise,
    1.0 mm and 0.42 degree (it trusts the ranges little, and which rays a pole stops places
    it to within half a spacing); the oracle's, 0.3 mm and 0.48 degree."""
    rng = np.random.default_rng(11)
    worst = {"precise": [0.0, 0.0], "rough": [0.0, 0.0], "oracle": [0.0, 0.0]}
    for _ in range(300):
        distance, bearing = rng.uniform(0.2, 0.45), math.radians(rng.uniform(-30, 30))
        ranges, hit, which = cast([pole(distance, math.degrees(bearing))])
        seen = oracle(ranges, hit, which)
        assert seen is not None
        for name, d, b in (("precise", *_one(detect(ranges, hit, PRECISE))),
                           ("rough", *_one(detect(ranges, hit))), ("oracle", *seen)):
            worst[name][0] = max(worst[name][0], abs(d - distance))
            worst[name][1] = max(worst[name][1], abs(b - bearing))
    assert worst["precise"][0] < 1e-4 and math.degrees(worst["precise"][1]) < 0.02
    assert worst["rough"][0] < 2e-3 and math.degrees(worst["rough"][1]) < 0.5
    assert math.degrees(worst["rough"][1]) < math.degrees(worst["oracle"][1])


def _one(found: Detections) -> tuple[float, float]:
    assert len(found) == 1
    return float(found.ranges[0]), float(found.bearings[0])


def test_a_pole_in_front_of_a_wall_is_found_and_the_wall_is_not_a_pole():
    ranges, hit, _ = cast([pole(0.3, 5.0)], [((0.45, -1.0), (0.45, 1.0))])
    found = detect(ranges, hit)
    assert len(found) == 1
    assert found.ranges[0] == pytest.approx(0.3, abs=2e-3)
    assert math.degrees(found.bearings[0]) == pytest.approx(5.0, abs=0.3)


def test_a_pole_too_close_to_the_wall_behind_it_merges_with_it():
    """Its front 5 cm or less before the wall: no range jump cuts it out of the wall."""
    ranges, hit, _ = cast([pole(0.42, 5.0)], [((0.45, -1.0), (0.45, 1.0))])
    assert len(detect(ranges, hit)) == 0
    ranges, hit, _ = cast([pole(0.38, 5.0)], [((0.45, -1.0), (0.45, 1.0))])
    assert len(detect(ranges, hit)) == 1


def test_a_pole_whose_edge_ray_dropped_out():
    """Its segment is a ray short (7.6 degrees wide, it stops 6 rays): a ray beside it was
    its own. In front of a wall, only the ray that returned nothing can have been: the
    bearing is moved half a spacing that way. In the open, either could have: the bearing
    stays in the middle, and its variance says it may be half a spacing either way."""
    for walls, sd_at_least in (([wall(0.45, 0.0)], 0.0), ([], 0.4)):
        ranges, hit, which = cast([pole(0.3, 0.0)], walls)
        edge = np.flatnonzero(which == 0)[-1]
        hit[edge], ranges[edge] = False, MAX_RANGE
        found = detect(ranges, hit)
        assert len(found) == 1
        error = math.degrees(found.bearings[0])
        sd = math.degrees(math.sqrt(found.covariances[0][1, 1]))
        assert sd >= sd_at_least
        assert abs(error) <= max(0.3, 2.0 * sd)
        assert found.ranges[0] == pytest.approx(0.3, abs=3e-3)


def test_a_pole_at_the_range():
    """A pole whose front is at 0.47 m (2 cm from the range) is found; a wall grazing the
    range, which shows a piece as wide as a pole and as far, is not (a pole's front within 2
    ray sds of the range, beside rays that returned nothing, is not reported)."""
    ranges, hit, _ = cast([pole(0.49, 3.0)])
    assert len(detect(ranges, hit)) == 1
    ranges, hit, _ = cast([pole(0.505, 3.0)])
    assert hit.sum() >= 4 and len(detect(ranges, hit)) == 0


def test_two_poles_side_by_side_are_found_separately():
    half = math.degrees(math.atan2(0.05, 0.3))
    distance = math.hypot(0.3, 0.05)
    ranges, hit, _ = cast([pole(distance, -half), pole(distance, half)])
    for config in (DEFAULT, PRECISE):
        found = detect(ranges, hit, config)
        assert len(found) == 2
        np.testing.assert_allclose(found.ranges, distance, atol=2e-3)
        np.testing.assert_allclose(np.degrees(found.bearings), [-half, half], atol=0.5)
        assert found.last[0] < found.first[1]


# -- what is not a pole -----------------------------------------------------------------------


@pytest.mark.parametrize("config", [DEFAULT, PRECISE], ids=["rough", "precise"])
@pytest.mark.parametrize("walls", [
    [wall(0.3, 0.0)],  # across the whole field of view
    [wall(0.45, 0.0)],  # 51 rays of it in range, nothing beside
    [wall(0.499, 10.0)],  # grazing the range: 5 rays of it in range
    [wall(0.2, 50.0)],  # oblique
    [((0.3, 0.0), (0.3 + 0.25 / math.sqrt(2), 0.25 / math.sqrt(2))),  # a box's corner
     ((0.3, 0.0), (0.3 + 0.25 / math.sqrt(2), -0.25 / math.sqrt(2)))],  # at 45 degrees
    [((0.3, 0.1), (0.3, 0.4)), ((0.3, 0.1), (0.6, 0.1))],  # a box's corner, off to the side
], ids=["wall", "wall-in-range", "wall-at-the-range", "oblique", "corner", "corner-side"])
def test_walls_and_corners_are_not_poles(walls, config):
    ranges, hit, _ = cast([], walls)
    assert hit.sum() >= 5
    assert len(detect(ranges, hit, config)) == 0


@pytest.mark.parametrize("config", [DEFAULT, PRECISE], ids=["rough", "precise"])
@pytest.mark.parametrize("distance", [0.3, 0.45, 0.6])
def test_a_pillar_is_not_a_pole(distance, config):
    ranges, hit, _ = cast([pole(distance, 3.0, 0.2)])
    assert hit.sum() > 20
    assert len(detect(ranges, hit, config)) == 0


def test_a_pole_cut_by_the_edge_of_the_field_of_view_is_not_reported():
    for bearing in (44.0, 42.0, -43.5):
        ranges, hit, which = cast([pole(0.3, bearing)])
        assert hit.sum() >= 2 and oracle(ranges, hit, which) is None
        assert len(detect(ranges, hit)) == 0
    ranges, hit, which = cast([pole(0.3, 39.0)])  # whole, a ray inside the edge
    assert oracle(ranges, hit, which) is not None and len(detect(ranges, hit)) == 1


def test_a_pole_partly_hidden_behind_a_nearer_object_is_not_reported():
    hidden = pole(0.35, 0.0)  # its rays: -3 to 3 degrees
    for scene in ([[hidden], [((0.2, -0.2), (0.2, 0.005))]],  # a box's face hides -3 to 1
                  [[hidden, pole(0.2, -4.0)], []]):  # a nearer pole hides -3 to 1
        ranges, hit, which = cast(*scene)
        assert (which == 0).sum() == 2  # two of its rays reach it
        assert oracle(ranges, hit, which) is None
        found = detect(ranges, hit)
        assert not np.any(np.abs(found.ranges - 0.35) < 0.02)
    # the nearer pole hiding it is a pole, in full view
    found = detect(*cast([hidden, pole(0.2, -4.0)])[:2])
    assert len(found) == 1 and found.ranges[0] == pytest.approx(0.2, abs=2e-3)


def test_a_thin_leg_at_0_25_m():
    """A 1.2 cm furniture leg at 0.25 m spans 5.5 degrees, a pole of the tolerance's smallest
    radius (1.6 cm) 7.2: told the rays have 1 cm noise, the detector takes it for a pole
    where it stops 6 rays (a 1.6 cm pole could just stop 6) and not where it stops 5 (centred
    on a ray). Told the rays are precise it never does: they fix its radius, 1.2 cm."""
    for offset, rays, rough in ((0.0, 5, 0), (0.25, 6, 1), (0.5, 6, 1)):
        ranges, hit, _ = cast([pole(0.25, offset, 0.012)])
        assert hit.sum() == rays
        assert len(detect(ranges, hit)) == rough
        assert len(detect(ranges, hit, PRECISE)) == 0


@pytest.mark.parametrize("radius", [0.03, 0.04, 0.05])
def test_peoples_legs_are_not_poles(radius):
    """Legs of 4-5 cm never; of 3 cm, told the rays have 1 cm noise, not within 0.3 m, but
    farther some: at 0.45 m one ray spacing is 0.8 cm of a half-width, and a 3 cm leg that
    stops 7 rays could be a 2.4 cm pole. Told the rays are precise, never."""
    for distance in (0.2, 0.3, 0.45):
        for offset in np.linspace(0.0, 1.0, 10, endpoint=False):
            ranges, hit, _ = cast([pole(distance, offset, radius)])
            if radius > 0.03 or distance <= 0.3:
                assert len(detect(ranges, hit)) == 0
            assert len(detect(ranges, hit, PRECISE)) == 0


# -- noisy scans ------------------------------------------------------------------------------


def test_noisy_scans_of_one_pole_find_it_unbiased_with_a_consistent_covariance():
    """200 scans of a pole at 0.3 m (bearing uniform over +-20 degrees), the shipped lidar's
    noise. Measured: found in 198 of 200; range error mean +0.5 mm, sd 3.3 mm (the oracle's
    on the same scans: +0.7 mm, 4.2 mm); bearing error mean -0.01 degree, sd 0.16 (the
    oracle's 0.18); the NEES of (range, bearing) against the reported covariance, per
    dimension, 0.93. (Over 2000 scans at each of 0.2-0.45 m: range bias within 0.2 mm, NEES
    per dimension 0.96-1.12.)"""
    rng = np.random.default_rng(2024)
    errors, nees, oracle_errors = [], [], []
    found_in = 0
    for _ in range(200):
        bearing = math.radians(rng.uniform(-20, 20))
        truth, hit0, which = cast([pole(0.3, math.degrees(bearing))])
        ranges, hit = noisy(truth, hit0, rng)
        found = detect(ranges, hit)
        assert len(found) <= 1
        if len(found):
            found_in += 1
            e = np.array([found.ranges[0] - 0.3, found.bearings[0] - bearing])
            errors.append(e)
            nees.append(float(e @ np.linalg.solve(found.covariances[0], e)) / 2.0)
        seen = oracle(ranges, hit, which)
        if seen is not None:
            oracle_errors.append([seen[0] - 0.3, seen[1] - bearing])
    errors, oracle_errors = np.array(errors), np.array(oracle_errors)
    assert found_in >= 0.95 * 200
    assert abs(np.mean(errors[:, 0])) < 1e-3  # [m]
    assert abs(math.degrees(np.mean(errors[:, 1]))) < 0.05
    assert np.std(errors[:, 0]) < 4.5e-3
    assert np.sqrt(np.mean(errors[:, 0] ** 2)) < np.sqrt(np.mean(oracle_errors[:, 0] ** 2))
    assert math.degrees(np.std(errors[:, 1])) < 0.25
    assert 0.5 < np.mean(nees) < 2.0


@pytest.mark.parametrize("distance", [0.2, 0.45])
def test_noisy_scans_find_near_and_far_poles(distance):
    rng = np.random.default_rng(7)
    found_in, errors = 0, []
    for _ in range(200):
        bearing = rng.uniform(-20, 20)
        truth, hit0, _ = cast([pole(distance, bearing)])
        found = detect(*noisy(truth, hit0, rng))
        found_in += len(found) == 1
        errors += [d - distance for d in found.ranges]
    assert found_in >= 0.95 * 200
    assert abs(np.mean(errors)) < 1.5e-3


def test_noisy_scans_of_walls_and_boxes_show_no_poles():
    """250 scans each of a wall at a random distance (0.1-0.5 m) and angle, of a wall grazing
    the range (0.48-0.5 m), and of a 0.2-0.3 m box at a random pose: measured, no false pole
    in the 750. Over 2000 scans of each (other seeds): none on the walls, 1 on the boxes (a
    noise jump cutting a pole-wide piece off a face beside its corner, where the box ends).
    The bound, 2 in 1000 scans, is 4 times the boxes' rate."""
    rng = np.random.default_rng(99)
    false = 0
    scans = 0
    for _ in range(250):
        for walls in ([wall(rng.uniform(0.1, 0.5), rng.uniform(-80, 80))],
                      [wall(rng.uniform(0.48, 0.5), rng.uniform(-40, 40))],
                      _box(rng)):
            truth, hit0, _ = cast([], walls)
            false += len(detect(*noisy(truth, hit0, rng)))
            scans += 1
    assert false <= 2 * scans / 1000


def _box(rng: np.random.Generator) -> list[Segment]:
    """A square box 0.2-0.3 m a side, its centre 0.25-0.45 m ahead, turned at random."""
    centre = np.array([rng.uniform(0.25, 0.45), rng.uniform(-0.15, 0.15)])
    half = rng.uniform(0.2, 0.3) / 2
    a = rng.uniform(0, math.pi / 2)
    turn = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    corners = [centre + turn @ np.array(c) for c in
               ((-half, -half), (half, -half), (half, half), (-half, half))]
    return [(tuple(corners[i]), tuple(corners[(i + 1) % 4])) for i in range(4)]


def test_noisy_scans_of_a_pole_in_front_of_a_wall():
    rng = np.random.default_rng(5)
    found_in, false = 0, 0
    for _ in range(200):
        truth, hit0, _ = cast([pole(0.3, rng.uniform(-15, 15))], [wall(0.45, 0.0)])
        found = detect(*noisy(truth, hit0, rng))
        near = np.abs(found.ranges - 0.3) < 0.015
        found_in += int(near.sum() == 1)
        false += int((~near).sum())
    assert found_in >= 0.95 * 200
    assert false == 0


def test_the_detector_is_deterministic():
    rng = np.random.default_rng(3)
    truth, hit0, _ = cast([pole(0.3, 4.0), pole(0.25, -20.0)], [wall(0.45, 0.0)])
    ranges, hit = noisy(truth, hit0, rng)
    a, b = detect(ranges, hit), detect(ranges.copy(), hit.copy())
    for name in ("ranges", "bearings", "radii", "residuals", "covariances", "first", "last"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
