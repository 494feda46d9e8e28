"""Landmark poles found in a planar lidar scan from its ranges and angles alone, as a real robot
must find them: no ray says which object it hit.

The steps (:func:`detect_poles`), all in the lidar's own frame (the lidar at the origin, angle
0 straight ahead, anticlockwise positive):

1. :func:`segments`: the scan is cut into runs of neighbouring rays that returned something,
   wherever the range steps by more than ``jump`` from one ray to the next. A single ray that
   returned nothing (a dropout) between two rays whose ranges agree within ``jump`` does not
   cut a run: it stays inside the run's span, and gives no point.
2. A run is a candidate only if its whole outline is in view: it stands in front of what is
   beside it (each neighbouring ray farther, or returning nothing), does not touch the edge of
   the field of view, is not cut off by the lidar's range, and has at least ``min_points``
   rays that returned something: the rules the oracle (:func:`testbed.models.poles_reported`)
   applies to a pole's rays, so that a pole cut short by the edge or by something nearer is
   not reported (its centre would be pulled off).
3. :func:`locate_pole`: the centre of a circle of the poles' radius, from which rays the run
   has (its bearing: a pole of half-width ``h`` stops exactly the rays within ``h`` of its
   centre's bearing) and their ranges (its distance, and its bearing too where they are
   precise).
4. The run is a pole if its angular width is what a pole of a radius within
   ``radius_tolerance`` spans at that distance at the scan's ray spacing, its points lie on
   the circle (``max_residual``), and, where the rays would determine a free radius
   (:func:`fit_circle`), that radius is a pole's and its centre lies beyond the points (the
   surface convex towards the lidar). With 1 degree rays and 1 cm range noise it is the
   width, not a fitted radius, that tells a 2 cm pole from a 1 cm leg or a 3 cm one: it does
   not depend on the ranges' noise, while a free radius fitted to a few points each 1 cm off
   hardly is determined. Legs of 1.5 and 2.5 cm pass for poles, at 1 degree rays, mostly.

A detection is the centre as a range [m] and bearing [rad] from the lidar, with its covariance
from the rays' stated range noise (``ray_sigma``) and the spacing of the rays. Against the
oracle's way (:func:`testbed.sensors.lidar.centre_distance` of the rays a pole's body stopped,
on their mean bearing) on 2 cm poles at 0.2-0.45 m with the shipped lidar's noise, the
range's sd is about 15% smaller, the bearing's as good (both are set by the 1 degree rays),
neither biased by more than 0.3 mm. The module is pure numpy: no simulator, no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import PoleDetectorConfig

Array = NDArray[np.float64]

MAX_DROPOUTS = 2  # rays in a row that may all have dropped out beside a segment (3 in a row,
# at the shipped lidar's 1%: one in a million)
MIN_FREE_POINTS = 4  # points a free-radius fit needs (3 for a circle, 1 more for a residual)
MAX_CURVATURE_SD = 0.1  # a free radius is determined if its curvature's sd is at most this
# share of the expected radius' curvature, 1/radius_guess (see fit_circle)
MAX_RADIUS_SD = 0.1  # a pole's radius is checked where the rays would fix it to this share
_ITERATIONS = 30  # Gauss-Newton steps at most
_TOLERANCE = 1e-10  # [m] a step smaller than this ends the iterations


_SCENARIO = PoleDetectorConfig()  # what a scenario's [lidar.pole_detector] holds by default


@dataclass(frozen=True)
class DetectorConfig:
    """What the detector takes for a landmark pole, and how it reads the scan.

    Defaults for the shipped lidar (1 degree rays, 0.5 m range, 1 cm range noise, 1% of rays
    lost) and 2 cm poles:

    - ``radius_tolerance`` 0.2: poles of 1.6-2.4 cm, to within the rays' spacing. At 0.2-0.45
      m one ray spacing is 0.35-0.8 cm of a pole's half-width, so a narrower band would only
      reject true poles on where the rays happen to fall; a wider one takes in more furniture
      legs (1-1.5 cm) and people's (3 cm and more). Noisy scans of a leg at 0.2-0.45 m that
      show a pole, with 0.2: 7% of 1 cm legs, 38% of 1.2 cm, 98% of 1.5 and 2.5 cm, 7% of
      3 cm, none of 4-5 cm; with 0.5: 99% of 1-1.5 cm, 98% of 3 cm, 0.2% of 4 cm.
    - ``jump`` 0.05 m: the range difference of two neighbouring rays on the same surface has
      an sd of sqrt(2) x 1 cm, so 5 cm is 3.5 sd (a false cut at about 1 pair in 2000); on a
      pole's edge, where its surface turns away from the rays, neighbouring rays' true ranges
      differ by up to 1.3 cm more, still 2.6 sd short of a cut. A pole is cut out of a wall
      behind it if the wall is about 7 cm or more behind its centre (97% of noisy scans; at 5
      cm, 62%).
    - ``max_residual`` 0.02 m: twice the ray noise. The RMS distance of a true pole's points
      from its circle is at most the ray noise (less at its edges, where the noise is along
      its surface): 1.5 cm in 1 scan in 1000; what this rejects is runs that are not round.
    - ``lost_ray`` 0.01: the shipped lidar's dropout rate.
    """

    radius: float = 0.02  # [m] the poles' radius the robot looks for
    radius_tolerance: float = _SCENARIO.radius_tolerance  # a fitted radius may differ from
    # `radius` by this share
    jump: float = _SCENARIO.jump  # [m] a range step between neighbouring rays beyond this cuts
    # the scan
    min_points: int = _SCENARIO.min_points  # rays that returned something a pole's segment has
    max_residual: float = _SCENARIO.max_residual  # [m] RMS distance of a segment's points from
    # the circle, at most
    ray_sigma: float = 0.01  # [m] the rays' range noise, as the lidar's datasheet states it
    lost_ray: float = 0.01  # the chance that a ray beside a pole that returned nothing (or
    # that the jump may have cut off) was the pole's own: the rays' dropout rate


@dataclass(frozen=True)
class Detections:
    """The poles found in one scan, in the lidar's frame, in the order of their rays."""

    ranges: Array  # (m,) [m] from the lidar to each pole's fitted centre
    bearings: Array  # (m,) [rad] in the lidar's frame (0 straight ahead, anticlockwise positive)
    radii: Array  # (m,) [m] the fitted radius (the poles' radius where the rays fix none)
    residuals: Array  # (m,) [m] RMS distance of the segment's points from the reported circle
    covariances: Array  # (m, 2, 2) [m^2, m rad; m rad, rad^2] of (range, bearing) from the
    # ray noise
    first: NDArray[np.int64]  # (m,) index of the segment's first ray
    last: NDArray[np.int64]  # (m,) index of its last ray (inclusive)

    def __len__(self) -> int:
        return len(self.ranges)


class CircleFit(NamedTuple):
    """A circle fitted to lidar points."""

    centre: Array  # (2,) [m] in the points' frame
    radius: float  # [m] fitted, or the radius it was fixed at
    rms: float  # [m] RMS distance of the points from the circle
    covariance: Array  # (2, 2) [m^2] of the centre, from the rays' range noise
    radius_sd: float  # [m] sd of the fitted radius from the noise; 0.0: the radius was fixed


def segments(ranges: Array, hit: NDArray[np.bool_], jump: float) -> list[tuple[int, int]]:
    """Runs of neighbouring rays that returned something, with no range step beyond ``jump``
    [m] between them, as (first, last) ray indices, last inclusive, in ray order.

    A single ray that returned nothing (a dropout, or nothing within range) between two rays
    whose ranges agree within ``jump`` does not cut a run: it lies inside the run's span (and
    gives no point). Two such rays in a row do cut it. Every run begins and ends on a ray that
    returned something."""
    index = np.flatnonzero(hit)
    if len(index) == 0:
        return []
    r = np.asarray(ranges, dtype=float)[index]
    cut = (np.diff(index) > 2) | (np.abs(np.diff(r)) > jump)
    starts = np.concatenate([[0], np.flatnonzero(cut) + 1])
    ends = np.concatenate([np.flatnonzero(cut), [len(index) - 1]])
    return [(int(index[s]), int(index[e])) for s, e in zip(starts, ends, strict=True)]


def _kasa(points: Array) -> tuple[Array, float] | None:
    """The algebraic (Kasa) circle through the points: minimises the residuals of
    ``x^2 + y^2 + A x + B y + C = 0``. Its centre (2,) [m] and radius [m]; None if the points
    fix no circle (fewer than 3, or all coincident)."""
    if len(points) < 3:
        return None
    M = np.column_stack([points, np.ones(len(points))])
    solution, _, rank, _ = np.linalg.lstsq(M, -np.sum(points**2, axis=1), rcond=None)
    if rank < 3:
        return None
    centre = -0.5 * solution[:2]
    squared = float(centre @ centre - solution[2])
    if not np.all(np.isfinite(centre)) or squared <= 0.0:
        return None
    return centre, math.sqrt(squared)


def _residuals(points: Array, centre: Array, radius: float) -> tuple[Array, Array]:
    """Each point's signed distance from the circle [m] (k,) and the unit vectors from the
    centre to the points (k, 2)."""
    d = points - centre
    norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
    return norm - radius, d / norm[:, None]


def _gauss_newton(points: Array, centre: Array, radius: float,
                  free: bool) -> tuple[Array, float]:
    """Least squares of the points' distances from the circle (centre, and radius if
    ``free``), by Gauss-Newton steps, each halved until it lowers the sum of squares."""
    cost = float(np.sum(_residuals(points, centre, radius)[0] ** 2))
    for _ in range(_ITERATIONS):
        e, n = _residuals(points, centre, radius)
        J = np.column_stack([-n, -np.ones(len(points))]) if free else -n
        step = np.linalg.lstsq(J, -e, rcond=None)[0]
        for _ in range(20):
            trial_centre = centre + step[:2]
            trial_radius = radius + float(step[2]) if free else radius
            trial = float(np.sum(_residuals(points, trial_centre, trial_radius)[0] ** 2))
            if trial <= cost and trial_radius > 0.0:
                break
            step = 0.5 * step
        else:
            break  # no step lowers the cost: at the minimum, as far as floats tell
        centre, radius, cost = trial_centre, trial_radius, trial
        if float(np.max(np.abs(step))) < _TOLERANCE:
            break
    return centre, radius


def _sandwich(points: Array, centre: Array, radius: float, free: bool,
              sigma: float) -> Array:
    """The covariance of the least-squares parameters (centre, and radius if ``free``) when
    each point's range along its ray from the origin has noise of sd ``sigma``:
    ``cov = (J'J)^-1 J' V J (J'J)^-1`` with ``V`` the variances of the points' distances
    from the circle. A point moved ``dr`` along its ray moves off the circle by ``dr c`` (``c``
    the cosine between the ray and the circle's normal there) and, as the ray slides along
    the surface, by ``dr^2 (1 - c^2) / (2 radius)`` more: so
    ``V = sigma^2 c^2 + sigma^4 (1 - c^2)^2 / (2 radius^2)``. The second term is what keeps a
    point on a pole's edge, where the ray grazes it, from seeming to fix the circle exactly
    (at 1 cm of noise on a 2 cm pole it is a third of the noise)."""
    _, n = _residuals(points, centre, radius)
    rays = points / np.maximum(np.hypot(points[:, 0], points[:, 1]), 1e-300)[:, None]
    c2 = np.sum(n * rays, axis=1) ** 2
    variance = sigma**2 * c2 + sigma**4 * (1.0 - c2) ** 2 / (2.0 * radius**2)
    J = np.column_stack([-n, -np.ones(len(points))]) if free else -n
    inverse = np.linalg.pinv(J.T @ J)
    return np.asarray(inverse @ (J.T * variance) @ J @ inverse, dtype=float)


def fit_circle(points: Array, radius_guess: float, sigma: float = 0.01, *,
               fixed: bool | None = None) -> CircleFit:
    """A geometric least-squares circle through lidar points: the circle that minimises the
    sum of squared distances of the points (k, 2) [m] from it, the lidar at the origin.

    ``fixed=True``: the radius is ``radius_guess`` [m] and only the centre is fitted, started
    a radius beyond the points' centroid along its bearing, so that it settles on the far side
    of the points from the lidar (with 2 points there are two circles through them; this is
    the one a pole the lidar sees would be). ``fixed=False``: the radius too, started from the
    algebraic (Kasa) fit; with fewer than 3 points, or points that fix no circle, the radius
    stays fixed. ``fixed=None`` (the default) chooses: the free fit if there are at least 4
    points and they determine its radius (the sd of its curvature ``1/radius``, from the
    noise, at most a tenth of ``1/radius_guess``: over a short arc, or with few points or
    noise not small against the radius, the free radius wanders), else the fixed one.

    ``sigma`` [m] is the sd of each point's range along its ray from the origin; the
    covariance of the centre is propagated from it (:func:`_sandwich`), for the radius the
    fit used (``radius_sd`` 0.0 says the radius was fixed).

    It is not what :func:`detect_poles` reports a pole's centre from (:func:`locate_pole`):
    through 1 cm of noise along the rays a geometric fit puts a 2 cm pole's centre 5 mm short
    (the points at its edges, their noise along its surface, fall outside the circle), and
    scatters its bearing 3 to 8 times as much as the rays it stopped do."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("fit_circle: no points")
    free_fit: CircleFit | None = None
    if fixed is not True and len(points) >= (3 if fixed is False else MIN_FREE_POINTS):
        start = _kasa(points)
        if start is not None:
            centre, radius = _gauss_newton(points, start[0], start[1], free=True)
            cov = _sandwich(points, centre, radius, True, sigma)
            e, _ = _residuals(points, centre, radius)
            free_fit = CircleFit(centre, radius, float(np.sqrt(np.mean(e**2))), cov[:2, :2],
                                 float(math.sqrt(max(cov[2, 2], 0.0))))
    if free_fit is not None and (fixed is False or (
            free_fit.radius_sd / free_fit.radius**2 <= MAX_CURVATURE_SD / radius_guess)):
        return free_fit
    mean = np.mean(points, axis=0)
    bearing = math.atan2(float(mean[1]), float(mean[0]))
    start_centre = mean + radius_guess * np.array([math.cos(bearing), math.sin(bearing)])
    centre, _ = _gauss_newton(points, start_centre, radius_guess, free=False)
    e, _ = _residuals(points, centre, radius_guess)
    return CircleFit(centre, radius_guess, float(np.sqrt(np.mean(e**2))),
                     _sandwich(points, centre, radius_guess, False, sigma), 0.0)


def _stands_in_front(ranges: Array, hit: NDArray[np.bool_], first: int, last: int,
                     jump: float) -> bool:
    """Whether a segment stands wholly in view in front of what is beside it. On each side,
    the neighbouring ray is farther than the segment's end ray next to it; or it returned
    nothing, and the first ray beyond it that returned something, within
    :data:`MAX_DROPOUTS` rays, is neither as near as the end ray (within ``jump`` [m]: the
    rays between may have dropped out on the same surface, going on) nor, right beyond the
    ray that returned nothing, nearer (that ray may have dropped out on a part of the
    segment or on what hides it); or no ray within :data:`MAX_DROPOUTS` returned something,
    or the edge of the field of view comes first. Not if the segment touches the edge, nor
    if the only ray between it and the edge returned nothing (it may have dropped out on
    it)."""
    n = len(ranges)
    for end, step in ((first, -1), (last, 1)):
        side = end + step
        if not 0 <= side < n or (not hit[side] and not 0 <= side + step < n):
            return False  # the edge of the field of view may cut it
        if hit[side]:
            if ranges[side] <= ranges[end]:
                return False  # something nearer beside it may hide part of it
            continue
        for gap in range(1, MAX_DROPOUTS + 1):
            beyond = side + gap * step
            if not 0 <= beyond < n:
                break
            if hit[beyond]:
                if gap == 1 and ranges[beyond] <= ranges[end]:
                    return False  # nearer, past a ray that may have dropped out on either
                if abs(ranges[beyond] - ranges[end]) <= jump:
                    return False  # the same surface, past rays that may have dropped out
                break
    return True


def locate_pole(angles: Array, ranges: Array, radius: float, spacing: float, sigma: float,
                lost: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, Array]:
    """Where the centre of a pole of known ``radius`` [m] is, from the rays that hit it: their
    ``angles`` (k,) [rad], increasing, the first and last the outermost rays of its segment,
    and ``ranges`` (k,) [m]; ``spacing`` [rad] between neighbouring rays, ``sigma`` [m] the
    rays' range noise. Returns its distance [m] and bearing [rad] from the lidar, and their
    covariance (2, 2).

    The bearing comes from which rays the pole stopped: a pole of half-width ``h`` (from its
    distance, ``asin(radius / distance)``) stops exactly the rays within ``h`` of its bearing,
    so given its outermost rays and the misses beside them the bearing is anywhere, evenly, in
    an interval about their middle, ``spacing - |2h - width - spacing|`` wide, over the
    uncertainty of ``h`` (from the distance's). That density times the likelihood of the
    rays' ranges given the bearing (:func:`_bearing_posterior`): the bearing is the mean and
    its variance the variance of that. With 1 cm of range noise the ranges add little (along
    a pole's edges the rays meet its surface at a glancing angle, so their noise slides a
    circle sideways) and the bearing is within half a spacing; with precise ranges they place
    it to a hundredth of a degree.

    ``lost`` is, for the side before the first ray and after the last, the chance that the
    pole's own outermost ray there was lost (it returned nothing: a dropout; or the jump cut
    it off): that puts the outline one ray farther out on that side, and the bearing half a
    spacing that way. Each such case is weighed by that chance and by how well it fits the
    half-width (:func:`_bearing_posterior`): a pole whose rays are too few for it has surely
    lost one.

    The distance is the mean, over the rays, of where each ray's range puts the centre of a
    circle of ``radius`` on that bearing: ``d cos(o) + sqrt(radius^2 - (d sin(o))^2)`` for
    a ray at range ``d`` and ``o`` off the bearing (the oracle's :func:`centre_distance`, which
    takes their median; the mean scatters less and is as unbiased). Its variance is
    propagated from ``sigma`` and from the bearing's: a ray near the edge puts the centre at
    a distance that hardly depends on its range and much on the bearing, with the opposite
    sign on the two sides, so the bearing's share mostly cancels."""
    angles = np.asarray(angles, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    bearing = 0.5 * (float(angles[0]) + float(angles[-1]))
    var_bearing = spacing**2 / 12.0
    distance, var_ranges, mean_k = _centre_distance(angles, ranges, bearing, radius, sigma)
    for _ in range(2):  # the bearing from the half-width at the distance, and back
        half = math.asin(min(radius / distance, 1.0))
        estimate = _bearing_posterior(angles, ranges, radius, spacing, sigma, half,
                                      _half_width_sd(distance, radius, var_ranges), lost)
        if estimate is None:
            break  # no pole of this radius stops just these rays: the middle, a spacing wide
        bearing, var_bearing = estimate
        distance, var_ranges, mean_k = _centre_distance(angles, ranges, bearing, radius,
                                                        sigma)
    cov = np.array([[var_ranges + mean_k**2 * var_bearing, mean_k * var_bearing],
                    [mean_k * var_bearing, var_bearing]])
    return distance, bearing, cov


def _bearing_posterior(angles: Array, ranges: Array, radius: float, spacing: float,
                       sigma: float, half: float, sd_half: float,
                       lost: tuple[float, float]) -> tuple[float, float] | None:
    """The mean and variance [rad, rad^2] of a pole's bearing given which rays it stopped and
    their ranges: ``angles`` (k,) [rad] and ``ranges`` (k,) [m] of the rays of its segment
    (the first and last its outermost), its half-width ``half`` [rad] with sd ``sd_half``,
    and, for each side, the chance ``lost`` that the ray beside it was the pole's own, lost.

    What the rays stopped: for a half-width ``h``, a pole stopping the rays ``first`` to
    ``last`` and not the rays a ``spacing`` beyond has its bearing in ``(last - h, first + h)``
    and in ``(first - spacing + h, last + spacing - h)``; if a side lost its ray, its
    outermost ray is a spacing farther out. The bearing is a priori evenly likely anywhere
    (the rays fall where they fall), so this gives it a density: over the cases, each by its
    chance, and over ``h``, by the normal density. What the ranges say: each ray's range
    against the range at which it would meet the pole on that bearing (at the distance the
    rays put it there), their squared differences over ``sigma^2``, the log-likelihood. The
    two multiplied, on a grid of bearings over the first's support. With noise of 1 cm the
    first decides it (the ranges of a pole's edge rays hardly place it sideways); with
    precise ranges the second does. None if no case has an interval (no pole of about this
    half-width stops just these rays)."""
    first, last = float(angles[0]), float(angles[-1])
    z = np.linspace(-4.0, 4.0, 33)
    h = half + sd_half * z
    density = np.exp(-0.5 * z**2)
    intervals = []  # (lo, hi, density) of each case and half-width
    for left, right, chance in ((0, 0, (1.0 - lost[0]) * (1.0 - lost[1])),
                                (1, 0, lost[0] * (1.0 - lost[1])),
                                (0, 1, (1.0 - lost[0]) * lost[1]),
                                (1, 1, lost[0] * lost[1])):
        if chance <= 0.0:
            continue
        lo_edge, hi_edge = first - left * spacing, last + right * spacing
        lo = np.maximum(hi_edge - h, lo_edge - spacing + h)
        hi = np.minimum(lo_edge + h, hi_edge + spacing - h)
        keep = hi > lo
        intervals.append(np.column_stack([lo[keep], hi[keep], chance * density[keep]]))
    cases = np.concatenate(intervals) if intervals else np.zeros((0, 3))
    if len(cases) == 0:
        return None
    grid = np.linspace(float(np.min(cases[:, 0])), float(np.max(cases[:, 1])), 161)
    step = float(grid[1] - grid[0])
    inside = (grid[:, None] >= cases[None, :, 0]) & (grid[:, None] <= cases[None, :, 1])
    prior = inside.astype(float) @ cases[:, 2]
    o = angles[None, :] - grid[:, None]  # (grid, k)
    sin_o, cos_o = np.sin(o), np.cos(o)
    across = np.minimum(np.abs(ranges * sin_o), radius)
    distance = np.mean(ranges * cos_o + np.sqrt(radius**2 - across**2), axis=1)
    reach = distance[:, None] * cos_o - np.sqrt(
        np.maximum(radius**2 - (distance[:, None] * sin_o) ** 2, 0.0))
    cost = np.sum((ranges - reach) ** 2, axis=1) / max(sigma, 1e-12) ** 2
    weight = prior * np.exp(-0.5 * (cost - float(np.min(cost[prior > 0.0]))))
    weight[prior <= 0.0] = 0.0
    total = float(np.sum(weight))
    if not total > 0.0:
        return None
    mean = float(weight @ grid) / total
    variance = float(weight @ (grid - mean) ** 2) / total + step**2 / 12.0
    return mean, variance


def _half_width_sd(distance: float, radius: float, var_distance: float) -> float:
    """The sd [rad] of a pole's angular half-width ``asin(radius / distance)`` from that of
    its distance."""
    ratio = min(radius / distance, 1.0)
    return ratio / math.sqrt(max(distance**2 - radius**2, 1e-300)) * math.sqrt(var_distance)


def _centre_distance(angles: Array, ranges: Array, bearing: float, radius: float,
                     sigma: float) -> tuple[float, float, float]:
    """The mean over the rays of where each puts the centre of a circle of ``radius`` [m] on
    ``bearing`` [rad] (:func:`locate_pole`): the distance [m], its variance [m^2] from the
    rays' range noise ``sigma`` [m], and its derivative by the bearing [m/rad]."""
    o = angles - bearing
    across = np.minimum(np.abs(ranges * np.sin(o)), radius)
    distance = float(np.mean(ranges * np.cos(o) + np.sqrt(radius**2 - across**2)))
    # first-order sensitivities of each ray's centre distance, at the circle found: to its
    # range (g) and to the bearing (k); multiplied through by S so that a ray grazing the
    # circle (S = 0) divides by nothing
    sin_o, cos_o = np.sin(o), np.cos(o)
    S = np.sqrt(np.maximum(radius**2 - (distance * sin_o) ** 2, 0.0))
    slope = S * cos_o + distance * sin_o**2
    g = S / slope
    k = -(distance * sin_o * S + distance**2 * sin_o * cos_o) / slope
    n = len(angles)
    return distance, sigma**2 * float(np.sum(g**2)) / n**2, float(np.mean(k))


def _radius_sd(angles: Array, distance: float, bearing: float, radius: float,
               sigma: float) -> float:
    """The sd [m] a free radius fitted to these rays would have from their range noise
    ``sigma`` [m] if they met a circle of ``radius`` [m] centred at ``distance`` [m] and
    ``bearing`` [rad] (each where it meets it, or at its tangent point if it misses it): what
    the rays can tell of a pole's radius there, whatever their noise this time."""
    centre = distance * np.array([math.cos(bearing), math.sin(bearing)])
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    along = u @ centre
    across = u[:, 0] * centre[1] - u[:, 1] * centre[0]
    reach = along - np.sqrt(np.maximum(radius**2 - across**2, 0.0))
    cov = _sandwich(reach[:, None] * u, centre, radius, True, sigma)
    return math.sqrt(max(float(cov[2, 2]), 0.0))


def _width_consistent(width: float, spacing: float, distance: float, sd_distance: float,
                      config: DetectorConfig) -> bool:
    """Whether a segment ``width`` [rad] wide (from its first ray to its last) spans the rays a
    pole of a radius within the tolerance would: a circle of radius ``rho`` at distance ``D``
    stops exactly the rays within ``h = asin(rho / D)`` of its bearing, so ``width < 2h`` and
    ``width + 2 spacing > 2h``. ``distance`` [m] is the centre's as a pole of ``radius`` puts
    it; a circle of radius ``rho`` with the same front is ``rho - radius`` farther. Each
    bound has an allowance of 2 sd of ``h`` from ``sd_distance`` [m]."""
    def half_width(rho: float) -> float:
        d = max(distance - config.radius + rho, rho)
        return math.asin(min(rho / d, 1.0))

    small = config.radius * (1.0 - config.radius_tolerance)
    large = config.radius * (1.0 + config.radius_tolerance)
    allowance = 2.0 * 2.0 * large / distance**2 * sd_distance
    return (width < 2.0 * half_width(large) + allowance
            and width + 2.0 * spacing > 2.0 * half_width(max(small, 0.0)) - allowance)


def _empty() -> Detections:
    none = np.zeros(0)
    return Detections(none, none, none, none, np.zeros((0, 2, 2)), np.zeros(0, dtype=np.int64),
                      np.zeros(0, dtype=np.int64))


def detect_poles(angles: Array, ranges: Array, hit: NDArray[np.bool_], config: DetectorConfig,
                 max_range: float) -> Detections:
    """The poles a planar scan shows, from its rays alone: ``angles`` (n,) [rad] in the
    lidar's frame, increasing and evenly spaced; ``ranges`` (n,) [m] (``max_range`` [m]
    where nothing returned); ``hit`` (n,) whether each ray returned something.

    The scan is cut into segments at range jumps (:func:`segments`). A segment is a candidate
    if its whole outline is in view: it stands in front of what is beside it (each
    neighbouring ray farther, or returning nothing, and no sign that a ray that returned
    nothing dropped out on the same surface or on something nearer: :func:`_stands_in_front`)
    and does not touch the edge of the field of view (its first ray index 0 or its last n - 1,
    or a single ray that returned nothing between it and the edge); and it has at least
    ``min_points`` rays that returned something. A circle of the poles' radius is placed on
    its rays (:func:`locate_pole`). It is a pole if that circle's front (its distance less
    its radius) is not within 2 ``ray_sigma`` of ``max_range`` beside a ray that returned
    nothing (what is beside it may be the same surface going on beyond the range: a wall
    grazing the range shows a piece a pole wide); if a ray beside it that returned
    something is farther than that front by more than ``jump`` (a jump beside a segment may be
    its end ray's noise, on a surface going on); if the rays it spans are those a pole of a
    radius within the tolerance would stop at that distance (:func:`_width_consistent`); if
    its points' RMS distance from the circle is at most ``max_residual``; and, where its rays
    would determine a free radius to a tenth of ``radius`` (:func:`_radius_sd`, from
    ``ray_sigma``: not with the shipped lidar's 1 cm noise, but with precise rays), if a free
    circle fitted to its points (:func:`fit_circle`) has a radius within ``radius_tolerance``
    of ``radius`` and its centre beyond the points' median range (convex towards the lidar).

    The range and bearing reported are the centre :func:`locate_pole` places, for a pole of
    ``radius``: the robot knows its poles' radius, and a free circle's centre is biased by the
    noise (a geometric fit of 2 cm poles through 1 cm noise along the rays puts their centre
    5 mm short, its bearing's sd 0.7-1.3 degrees where the rays' own give 0.2). Its covariance is
    :func:`locate_pole`'s. ``radii`` are the free radius where it was determined, else
    ``radius``; ``residuals`` the RMS distance of the points from the reported circle."""
    angles = np.asarray(angles, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    hit = np.asarray(hit, dtype=bool)
    if len(angles) < 3:
        return _empty()
    spacing = float(np.median(np.diff(angles)))
    found: list[tuple[float, float, float, float, Array, int, int]] = []
    reach = config.radius + 3.0 * math.sqrt(2.0) * config.ray_sigma
    for first, last in segments(ranges, hit, config.jump):
        if not _stands_in_front(ranges, hit, first, last, config.jump):
            continue
        rays = np.arange(first, last + 1)[hit[first:last + 1]]
        if len(rays) < config.min_points:
            continue
        # the ray beside each end may have been the pole's own, lost: it returned nothing
        # (a dropout), or a range no farther than a pole's grazing ray could be (the jump
        # cut it off)
        lost = (config.lost_ray if not hit[first - 1] or ranges[first - 1] < ranges[first]
                + reach else 0.0,
                config.lost_ray if not hit[last + 1] or ranges[last + 1] < ranges[last]
                + reach else 0.0)
        distance, bearing, cov = locate_pole(angles[rays], ranges[rays], config.radius,
                                             spacing, config.ray_sigma, lost)
        front = distance - config.radius
        if front > max_range - 2.0 * config.ray_sigma and not (hit[first - 1]
                                                               and hit[last + 1]):
            continue  # at the range: what is beside it may be the same, going on beyond it
        if any(hit[side] and ranges[side] <= front + config.jump
               for side in (first - 1, last + 1)):
            continue  # the jump beside it may be its end ray's noise, on a surface going on
        if not _width_consistent(float(angles[last] - angles[first]), spacing, distance,
                                 math.sqrt(cov[0, 0]), config):
            continue
        centre = distance * np.array([math.cos(bearing), math.sin(bearing)])
        points = np.column_stack([ranges[rays] * np.cos(angles[rays]),
                                  ranges[rays] * np.sin(angles[rays])])
        e, _ = _residuals(points, centre, config.radius)
        rms = float(np.sqrt(np.mean(e**2)))
        if not rms <= config.max_residual:
            continue
        radius = config.radius
        if len(rays) >= MIN_FREE_POINTS and (
                _radius_sd(angles[rays], distance, bearing, config.radius, config.ray_sigma)
                <= MAX_RADIUS_SD * config.radius):
            # the rays determine a pole's radius here: it, and its side, must be a pole's
            free = fit_circle(points, config.radius, config.ray_sigma, fixed=False)
            if (free.radius_sd == 0.0  # the points lie on a line: no circle through them
                    or abs(free.radius - config.radius) > config.radius_tolerance * config.radius
                    or math.hypot(*free.centre) <= float(np.median(ranges[rays]))):
                continue
            radius = free.radius
        found.append((distance, bearing, radius, rms, cov, first, last))
    if not found:
        return _empty()
    columns = list(zip(*found, strict=True))
    return Detections(np.array(columns[0]), np.array(columns[1]), np.array(columns[2]),
                      np.array(columns[3]), np.array(columns[4]).reshape(-1, 2, 2),
                      np.array(columns[5], dtype=np.int64), np.array(columns[6], dtype=np.int64))
