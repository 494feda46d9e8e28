"""AMCL: adaptive Monte Carlo localisation on the whole scan against an occupancy map, as Nav2's
``nav2_amcl`` does it, by its names (docs/model/filters.md, "AMCL").

- **Motion** (:func:`sample_odometry_motion`): the odometry motion model of Thrun, Burgard and
  Fox, as Nav2's differential model draws it. The odometry's move since the last weighed scan
  is a turn ``rot1``, a translation ``trans`` and a turn ``rot2``; each particle moves by them
  less Gaussian noise of variance ``alpha1 rot^2 + alpha2 trans^2`` on each turn and
  ``alpha3 trans^2 + alpha4 (rot1^2 + rot2^2)`` on the translation (a turn counted the short
  way round from forward or backward).
- **Scan** (:func:`scan_weights`): the likelihood-field model. Each beam's end point, from each
  particle, is ``z`` from the nearest obstacle of the map (the field, :mod:`testbed.worlds.grid`);
  its likelihood is ``pz = z_hit exp(-z^2 / 2 sigma_hit^2) + z_rand / range_max``. Nav2's
  ``likelihood_field`` weighs a particle by ``1 + sum(pz^3)``, ``likelihood_field_prob`` by
  ``prod(pz)``. Beams that returned nothing are skipped.
- **Resampling** (:func:`resample`): multinomial, with KLD sampling's count
  (:func:`kld_limit`): drawn one by one until their number exceeds the bound for the
  histogram bins they fill. With ``recovery_alpha_slow`` and ``_fast``, a share
  ``max(0, 1 - w_fast / w_slow)`` of them is drawn uniformly over the map's free cells instead:
  the short-term average likelihood has fallen below the long-term one, and the robot may be
  somewhere else.
- **When**: a scan is weighed once the odometry moved ``update_min_d`` along x or y or turned
  ``update_min_a`` since the last one (the first scan always), and the particles resampled
  every ``resample_interval`` weighed scans.
- **The estimate**: ``x`` is the particles' weighted mean (the heading's circular) at the last
  weighed scan, carried since by the odometry, and ``P`` their weighted covariance (the
  heading's deviations wrapped). Landmark observations are not fused; their innovations
  against ``x`` and ``P`` (none gated) give AMCL a NIS as the Kalman filters have one.

Where ours differs from Nav2: ``max_beams`` beams are evenly spaced over the scan (Nav2's
integer step takes all rays of a scan of fewer than ``2 max_beams - 1``); x and P are the whole
cloud's, not the heaviest cluster's (with the full covariance, not -2 ln R for the heading and
no cross terms); KLD's bins have settable sizes (Nav2's are 0.5 m and 10 deg); the headings are
wrapped; random draws come from numpy's generator (:func:`numpy.random.Generator`), one
stream per estimator.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import AmclParams
from testbed.core import palette
from testbed.estimators.base import EstimatorBase
from testbed.estimators.common import Array, block_diagonal, sound_covariance
from testbed.models import LaserScan, Measurement, wrap, wrap_angle
from testbed.worlds.grid import LikelihoodField, OccupancyGrid

DRAWN_SUBSAMPLE = 500  # particles the recording shows at most


def odometry_move(before: Array, after: Array) -> tuple[float, float, float]:
    """The odometry's move from pose ``before`` to ``after`` (odom frame) as ``(rot1, trans,
    rot2)``: turn to face the way it went, go straight, turn to the final heading. Below 1 cm
    of travel, rot1 is 0 (the direction is noise), as in Nav2."""
    dx, dy = float(after[0] - before[0]), float(after[1] - before[1])
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < 0.01 else wrap(math.atan2(dy, dx) - float(before[2]))
    rot2 = wrap(wrap(float(after[2]) - float(before[2])) - rot1)
    return rot1, trans, rot2


def _short_turn(rot: float) -> float:
    """A turn's size counted from forward or backward, whichever is nearer (so that driving
    backwards is not a half turn)."""
    return min(abs(wrap(rot)), abs(wrap(rot - math.pi)))


def sample_odometry_motion(particles: Array, move: tuple[float, float, float],
                           alphas: tuple[float, float, float, float],
                           rng: np.random.Generator) -> Array:
    """Each particle (n, 3) moved by the odometry's ``move`` (:func:`odometry_move`) less the
    motion model's noise, three normal draws a particle (Nav2's differential model)."""
    rot1, trans, rot2 = move
    a1, a2, a3, a4 = alphas
    turn1, turn2 = _short_turn(rot1), _short_turn(rot2)
    sigma = np.sqrt([a1 * turn1**2 + a2 * trans**2,
                     a3 * trans**2 + a4 * turn1**2 + a4 * turn2**2,
                     a1 * turn2**2 + a2 * trans**2])
    noise = rng.standard_normal((len(particles), 3)) * sigma
    rot1_hat = rot1 - noise[:, 0]
    trans_hat = trans - noise[:, 1]
    rot2_hat = rot2 - noise[:, 2]
    moved = np.empty_like(particles)
    heading = particles[:, 2] + rot1_hat
    moved[:, 0] = particles[:, 0] + trans_hat * np.cos(heading)
    moved[:, 1] = particles[:, 1] + trans_hat * np.sin(heading)
    moved[:, 2] = wrap_angle(heading + rot2_hat)
    return moved


def beam_indices(rays: int, max_beams: int) -> NDArray[np.int64]:
    """``max_beams`` ray indices evenly spaced over a scan of ``rays`` (all, if fewer), the
    first and the last among them."""
    if rays <= max_beams:
        return np.arange(rays, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, rays - 1, max_beams)).astype(np.int64))


def usable_beams(scan: LaserScan, params: AmclParams) -> NDArray[np.int64]:
    """The rays of ``scan`` weighed: ``max_beams`` evenly spaced, of which those that returned
    a range above ``laser_min_range`` and below the range limit (Nav2 reads a range at or
    below the minimum as the maximum, and skips the maximum)."""
    range_max = range_limit(scan, params)
    chosen = beam_indices(len(scan), params.max_beams)
    r = scan.ranges[chosen]
    keep = scan.returned[chosen] & np.isfinite(r) & (r < range_max)
    if params.laser_min_range > 0.0:
        keep &= r > params.laser_min_range
    return chosen[keep]


def range_limit(scan: LaserScan, params: AmclParams) -> float:
    """The range [m] beyond which a beam is skipped: the lidar's, or ``laser_max_range`` if
    that is positive and less."""
    if params.laser_max_range > 0.0:
        return min(scan.range_max, params.laser_max_range)
    return scan.range_max


def beam_likelihoods(field: LikelihoodField, particles: Array, scan: LaserScan,
                     beams: NDArray[np.int64], params: AmclParams) -> Array:
    """``pz`` (n, b) of each of the ``beams`` of ``scan`` from each particle: the hit term of
    the distance from its end point to the nearest obstacle, plus the random term."""
    z = field.at(*_endpoints(particles, scan, beams))
    rand = params.z_rand / range_limit(scan, params)
    result: Array = params.z_hit * np.exp(-(z * z) / (2.0 * params.sigma_hit**2)) + rand
    return result


def _endpoints(particles: Array, scan: LaserScan, beams: NDArray[np.int64],
               ) -> tuple[Array, Array]:
    """Where each beam ends from each particle: x and y [m], each (n, b)."""
    pose = scan.poses[beams]
    a = pose[:, 2] + scan.angles[beams]
    r = scan.ranges[beams]
    ex, ey = pose[:, 0] + r * np.cos(a), pose[:, 1] + r * np.sin(a)  # the base frame
    c, s = np.cos(particles[:, 2:3]), np.sin(particles[:, 2:3])
    return particles[:, 0:1] + c * ex - s * ey, particles[:, 1:2] + s * ex + c * ey


def beam_segments(x: Array, scan: LaserScan, beams: NDArray[np.int64]) -> Array:
    """The ``beams`` of ``scan`` from the pose ``x``: each from where the lidar was to where
    it ended, (b, 2, 2) [m]."""
    pose = scan.poses[beams]
    c, s = math.cos(float(x[2])), math.sin(float(x[2]))
    starts = np.column_stack([x[0] + c * pose[:, 0] - s * pose[:, 1],
                              x[1] + s * pose[:, 0] + c * pose[:, 1]])
    ex, ey = _endpoints(np.asarray(x, dtype=float)[None, :], scan, beams)
    return np.stack([starts, np.column_stack([ex[0], ey[0]])], axis=1)


def scan_log_weights(pz: Array, model: str) -> Array:
    """The log of each particle's scan factor (n,) from its beams' ``pz`` (n, b):
    ``log(1 + sum(pz^3))`` (``likelihood_field``) or ``sum(log pz)``
    (``likelihood_field_prob``)."""
    if model == "likelihood_field":
        return np.log1p(np.sum(pz * pz * pz, axis=1))
    with np.errstate(divide="ignore"):
        return np.sum(np.log(pz), axis=1)


def kld_limit(bins: int, pf_err: float, pf_z: float, min_particles: int,
              max_particles: int) -> int:
    """KLD sampling's particle count for ``bins`` occupied histogram bins (Fox 2003; Nav2's
    ``pf_resample_limit``): ``ceil((k - 1) / (2 err) (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k -
    1))) z)^3)``, within ``[min_particles, max_particles]``; ``max_particles`` for one bin."""
    if bins <= 1:
        return max_particles
    b = 2.0 / (9.0 * (bins - 1))
    x = 1.0 - b + math.sqrt(b) * pf_z
    n = math.ceil((bins - 1) / (2.0 * pf_err) * x**3)
    return max(min_particles, min(n, max_particles))


def histogram_bins(particles: Array, bin_m: float, bin_rad: float) -> NDArray[np.int64]:
    """Each particle's KLD histogram bin (n,): one integer per distinct (x, y, heading) cell."""
    keys = np.floor(particles / np.array([bin_m, bin_m, bin_rad])).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    return (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]


def kld_limits(bins: NDArray[np.int64], pf_err: float, pf_z: float, min_particles: int,
               max_particles: int) -> NDArray[np.int64]:
    """:func:`kld_limit` of each count of occupied bins in ``bins`` at once."""
    k = bins.astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        b = 2.0 / (9.0 * (k - 1.0))
        x = 1.0 - b + np.sqrt(b) * pf_z
        n = np.ceil((k - 1.0) / (2.0 * pf_err) * x**3)
    n = np.where(k <= 1, max_particles, np.clip(n, min_particles, max_particles))
    return n.astype(np.int64)


def kld_count(bins: NDArray[np.int64], params: AmclParams) -> int:
    """How many of the particles drawn in order, whose bins are ``bins``, KLD sampling keeps:
    it stops at the first count that exceeds the limit for the bins filled so far (Nav2's
    loop), or at the last."""
    first_seen = np.zeros(len(bins), dtype=bool)
    _, first = np.unique(bins, return_index=True)
    first_seen[first] = True
    filled = np.cumsum(first_seen)  # bins occupied by the first 1, 2, ... particles
    count = np.arange(1, len(bins) + 1)
    over = count > kld_limits(filled, params.pf_err, params.pf_z, params.min_particles,
                              params.max_particles)
    return int(np.argmax(over)) + 1 if over.any() else len(bins)


def weighted_estimate(particles: Array, weights: Array) -> tuple[Array, Array]:
    """The weighted mean (the heading's circular) and covariance (the heading's deviations
    wrapped) of a particle set."""
    w = weights / np.sum(weights)
    mean = np.array([w @ particles[:, 0], w @ particles[:, 1],
                     math.atan2(float(w @ np.sin(particles[:, 2])),
                                float(w @ np.cos(particles[:, 2])))])
    d = particles - mean
    d[:, 2] = wrap_angle(d[:, 2])
    P = (d * w[:, None]).T @ d
    return mean, sound_covariance(0.5 * (P + P.T))


def compose(a: Array, b: Array) -> Array:
    """Pose ``b`` (in the frame of pose ``a``) in ``a``'s frame's parent."""
    c, s = math.cos(float(a[2])), math.sin(float(a[2]))
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap(float(a[2] + b[2]))])


def relative(a: Array, b: Array) -> Array:
    """Pose ``b`` in the frame of pose ``a`` (both in one frame)."""
    c, s = math.cos(float(a[2])), math.sin(float(a[2]))
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap(float(b[2] - a[2]))])


class AMCL(EstimatorBase):
    """Adaptive Monte Carlo localisation (module docstring). It needs the run's occupancy
    grid; the scan reaches it through :meth:`update_scan`."""

    colour = palette.AMCL

    def __init__(self, x0: Array, P0: Array, wheel_base: float, grid: OccupancyGrid,
                 params: AmclParams, rng: np.random.Generator) -> None:
        super().__init__(x0, P0)
        self.wheel_base = wheel_base
        self.grid = grid
        self.params = params
        self.rng = rng
        self.field = grid.field(params.laser_likelihood_max_dist)
        self._free = np.flatnonzero(grid.free.ravel())
        self.odom = np.zeros(3)  # the odometry's pose, from the wheel distances alone
        self.scans_weighed = 0
        self.beams_weighed = 0  # in the last scan weighed
        self.injected = 0  # random particles drawn over the run
        self.last_beams = np.zeros((0, 2, 2))  # the last beams weighed, from x: lidar to end
        if params.initial == "global":
            self._start(self.uniform_poses(params.max_particles))
        else:  # drawn from the start every estimator has, which is its estimate till a scan
            self._start(self._drawn(self.x, self.P, params.max_particles))
            self.x, self.P = np.array(x0, dtype=float), sound_covariance(np.array(P0, dtype=float))
            self.anchor = self.x.copy()

    # -- the particle set --------------------------------------------------------------

    def _start(self, particles: Array) -> None:
        """A new particle set, equally weighted, at the odometry's pose now: the next scan is
        weighed however little the robot has moved since (the motion since applied first),
        as Nav2 weighs the first scan after an initial pose."""
        self.particles = particles
        self.weights = np.full(len(particles), 1.0 / len(particles))
        self.w_slow = self.w_fast = 0.0
        self.reference = self.odom.copy()  # the odometry at the particles' time
        self.since_resample = 0
        self.initialised = False
        self.x, self.P = weighted_estimate(particles, self.weights)
        self.anchor = self.x.copy()  # the estimate at the particles' time

    def _drawn(self, x: Array, P: Array, n: int) -> Array:
        """``n`` poses from N(x, P)."""
        L = np.linalg.cholesky(sound_covariance(np.asarray(P, dtype=float)))
        poses = np.asarray(x, dtype=float) + self.rng.standard_normal((n, 3)) @ L.T
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses

    def uniform_poses(self, n: int) -> Array:
        """``n`` poses uniform over the map's free cells (at their centres, as Nav2 draws
        them) with uniform headings."""
        if len(self._free) == 0:
            raise ValueError("the map has no free cell to spread the particles over")
        cells = self._free[np.minimum((self.rng.random(n) * len(self._free)).astype(np.int64),
                                      len(self._free) - 1)]
        xy = self.grid.centres(cells)
        return np.column_stack([xy, self.rng.random(n) * 2.0 * math.pi - math.pi])

    # -- the estimator's calls ---------------------------------------------------------

    def predict(self, u: Array) -> None:
        """Integrate the odometry (the midpoint model), and carry the estimate with it."""
        ds = 0.5 * (float(u[0]) + float(u[1]))
        dtheta = (float(u[1]) - float(u[0])) / self.wheel_base
        mid = float(self.odom[2]) + 0.5 * dtheta
        self.odom = np.array([self.odom[0] + ds * math.cos(mid), self.odom[1] + ds * math.sin(mid),
                              wrap(float(self.odom[2]) + dtheta)])
        self.x = compose(self.anchor, relative(self.reference, self.odom))
        self.remember_input(u)

    def update(self, measurement: Measurement) -> None:
        """Not fused: the landmark observations' innovations against x and P, every one (AMCL
        gates nothing, for it fuses nothing), for the NIS the Kalman filters have too."""
        self.innovation, self.innovation_cov = np.zeros(0), np.zeros((0, 0))
        model, m = measurement.model, len(measurement)
        if m == 0 or not measurement.identified:
            return
        e = model.residual(measurement.z, model.h(self.x, measurement.args))
        H = model.jacobian(self.x, measurement.args)
        self.innovation = e.ravel()
        self.innovation_cov = H @ self.P @ H.T + block_diagonal(measurement.R, m)

    def update_scan(self, scan: LaserScan) -> None:
        """Weigh the scan if the odometry has moved enough since the last one weighed (or it
        is the first), after moving the particles by the odometry; resample when due."""
        params = self.params
        dx, dy = self.odom[:2] - self.reference[:2]
        turn = abs(wrap(float(self.odom[2] - self.reference[2])))
        if self.initialised and not (abs(dx) > params.update_min_d
                                     or abs(dy) > params.update_min_d
                                     or turn > params.update_min_a):
            return
        if dx or dy or turn:  # (the first scan after a start too: the odometry since it)
            self.particles = sample_odometry_motion(
                self.particles, odometry_move(self.reference, self.odom),
                (params.alpha1, params.alpha2, params.alpha3, params.alpha4), self.rng)
        self.initialised = True
        self.reference = self.odom.copy()
        beams = usable_beams(scan, params)
        self.beams_weighed = len(beams)
        self.scans_weighed += 1
        if len(beams):
            log_factor = scan_log_weights(
                beam_likelihoods(self.field, self.particles, scan, beams, params),
                params.laser_model_type)
            log_w = np.log(self.weights) + log_factor
            top = float(np.max(log_w))
            if math.isfinite(top):
                scaled = np.exp(log_w - top)
                total = float(np.sum(scaled))
                self.weights = scaled / total
                self._follow_average(top + math.log(total / len(scaled)))
            else:
                self.weights = np.full(len(self.particles), 1.0 / len(self.particles))
        self.x, self.P = weighted_estimate(self.particles, self.weights)
        self.anchor = self.x.copy()
        self.last_beams = beam_segments(self.x, scan, beams)
        self.since_resample += 1
        if self.since_resample % params.resample_interval == 0:
            self._resample()

    def _follow_average(self, log_average: float) -> None:
        """Update the slow and fast averages of the weights' mean likelihood (Nav2's w_slow,
        w_fast) from this scan's, given as its log."""
        average = math.exp(min(log_average, 700.0))
        p = self.params
        self.w_slow = average if self.w_slow == 0.0 else (
            self.w_slow + p.recovery_alpha_slow * (average - self.w_slow))
        self.w_fast = average if self.w_fast == 0.0 else (
            self.w_fast + p.recovery_alpha_fast * (average - self.w_fast))

    def _resample(self) -> None:
        """Draw the next set (multinomial, with random particles when the fast average has
        fallen below the slow one), as many as KLD sampling keeps."""
        p = self.params
        n = p.max_particles
        inject = (max(0.0, 1.0 - self.w_fast / self.w_slow) if self.w_slow > 0.0 else 0.0)
        cumulative = np.cumsum(self.weights)
        cumulative /= cumulative[-1]
        picks = np.minimum(np.searchsorted(cumulative, self.rng.random(n), side="right"),
                           len(self.particles) - 1)
        drawn = self.particles[picks]
        random = self.rng.random(n) < inject
        if random.any() and len(self._free):
            drawn[random] = self.uniform_poses(int(random.sum()))
        keep = kld_count(histogram_bins(drawn, p.kld_bin_m, math.radians(p.kld_bin_deg)), p)
        self.injected += int(random[:keep].sum())
        if inject > 0.0:
            self.w_slow = self.w_fast = 0.0
        self.particles = drawn[:keep]
        self.weights = np.full(keep, 1.0 / keep)

    def reset(self, x: Array, P: Array) -> None:
        """Start again from ``x`` with covariance ``P``: ``max_particles`` drawn from
        N(x, P) (a relocalisation's fix)."""
        super().reset(x, P)
        self._start(self._drawn(self.x, self.P, self.params.max_particles))
        self.x, self.P = np.array(x, dtype=float), sound_covariance(np.array(P, dtype=float))
        self.anchor = self.x.copy()

    def diagnostics(self) -> dict[str, float]:
        """The particle count, the beams of the last scan weighed, and the share of the
        weights' fast average in the slow one (below 1: random particles are being drawn)."""
        found = {"particles": float(len(self.particles)), "beams": float(self.beams_weighed)}
        if self.w_slow > 0.0:
            found["w_fast_slow"] = self.w_fast / self.w_slow
        return found

    def cloud(self, limit: int = DRAWN_SUBSAMPLE) -> tuple[Array, Array, Array]:
        """For the recording: the particles (at most ``limit``, every k-th), their weights,
        and the beams of the last scan weighed, from the estimate then (b, 2, 2)."""
        step = max(1, math.ceil(len(self.particles) / limit))
        return self.particles[::step].copy(), self.weights[::step].copy(), self.last_beams
