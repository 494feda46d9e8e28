"""Pieces every filter shares: noise models, innovation gating, keeping covariances sound."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from testbed.core.linalg import floor_eigenvalues
from testbed.core.stats import chi2_quantile

Array = NDArray[np.float64]
MotionModel = Callable[[Array, Array, float], Array]
MotionJacobians = Callable[[Array, Array, float], tuple[Array, Array]]
ProcessCovariance = Callable[[Array, Array, Array], Array]  # (x, u, u_previous) -> Q (3, 3)
Friction = Callable[[float, float], float]  # tyre-floor friction coefficient at a point [m]

COVARIANCE_FLOOR = 1e-12  # smallest eigenvalue a covariance is allowed [state units^2]


@dataclass(frozen=True)
class SpeedTurnNoise:
    """Noise on the distance and heading change of each tick, in the paper's terms: the speed
    has standard deviation ``sigma_v`` [m/s] over the tick ``dt``, so ``sd(ds) = sigma_v dt``,
    and the heading change ``sd(dtheta) = sigma_gamma`` [rad] per tick (the paper's steering
    noise, read as heading change per control tick like its maximum steering angle)."""

    sigma_v: float
    sigma_gamma: float
    dt: float
    wheel_base: float
    # (var(ds_l), cov(ds_l, ds_r), var(ds_r)): the same every tick, so worked out once
    entries: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        half = 0.5 * self.wheel_base
        # [ds, dtheta] -> [ds_l, ds_r] is [[1, -half], [1, half]]
        v, g = (self.sigma_v * self.dt) ** 2, self.sigma_gamma**2
        object.__setattr__(self, "entries", (v + half * half * g, v - half * half * g,
                                             v + half * half * g))

    def input_variances(self, u_l: float, u_r: float, previous_l: float, previous_r: float,
                        friction: float) -> tuple[float, float, float]:
        """``(var(ds_l), cov(ds_l, ds_r), var(ds_r))`` (the same for every tick)."""
        return self.entries

    def input_covariance(self, u: Array, u_previous: Array, friction: float) -> Array:
        """Covariance (2, 2) of ``u = [ds_l, ds_r]`` (the same for every tick)."""
        ll, lr, rr = self.entries
        return np.array([[ll, lr], [lr, rr]])


@dataclass(frozen=True)
class WheelNoise:
    """Noise on each wheel's distance that follows the physics of slip: its variance grows with
    the distance rolled and with the acceleration asked of the tyre,

        ``var(ds_i) = floor^2 + (k^2 |ds_i| + (c (ds_i - ds_i_previous))^2) / mu``,

    independent between the wheels, plus an error common to both, ``common * ds_i``: the
    wheels' radius as the robot's own differs from the one the odometry uses (a robot of a
    batch against the batch's calibration), fully correlated between them.
    ``ds_i - ds_i_previous`` is the change of the wheel's increment from the tick before (its
    acceleration times dt^2). ``floor`` [m] is what the encoder's quantisation leaves, ``k``
    [sqrt(m)] the slip of rolling, ``c`` the slip per unit change of increment. ``mu`` is the
    floor's friction where the robot believes it is when ``per_friction`` (slip terms as at
    mu = 1), and 1 otherwise; ``c = common = 0`` and no ``per_friction`` is the older
    distance-only model."""

    k: float
    floor: float
    c: float = 0.0
    per_friction: bool = False
    common: float = 0.0

    def input_variances(self, u_l: float, u_r: float, previous_l: float, previous_r: float,
                        friction: float) -> tuple[float, float, float]:
        """``(var(ds_l), cov(ds_l, ds_r), var(ds_r))`` for the increments ``u_l, u_r`` after
        ``previous_l, previous_r`` [m] on a floor of ``friction``, in plain floats: this runs
        at every predict of every filter."""
        k2, floor2, common2 = self.k**2, self.floor**2, self.common**2
        slip_l = k2 * abs(u_l) + (self.c * (u_l - previous_l)) ** 2
        slip_r = k2 * abs(u_r) + (self.c * (u_r - previous_r)) ** 2
        if self.per_friction:
            mu = max(friction, 1e-3)
            slip_l, slip_r = slip_l / mu, slip_r / mu
        return (floor2 + slip_l + common2 * (u_l * u_l), common2 * (u_l * u_r),
                floor2 + slip_r + common2 * (u_r * u_r))

    def input_covariance(self, u: Array, u_previous: Array, friction: float) -> Array:
        """Covariance (2, 2) of ``u = [ds_l, ds_r]``."""
        ll, lr, rr = self.input_variances(float(u[0]), float(u[1]), float(u_previous[0]),
                                          float(u_previous[1]), friction)
        return np.array([[ll, lr], [lr, rr]])


InputNoise = SpeedTurnNoise | WheelNoise


def friction_unknown(x: float, y: float) -> float:
    """For a robot told nothing of its floor: 1 everywhere."""
    return 1.0


@dataclass(frozen=True)
class InputProcessCovariance:
    """``Q(x, u, u_previous) = G Sigma_u G^T``: the input noise ``noise`` carried through the
    motion model's input Jacobian ``G`` (from ``jacobians``). ``friction`` is the floor's
    friction the robot is told it has at a point (for a model that grows with 1/mu)."""

    noise: InputNoise
    jacobians: MotionJacobians
    wheel_base: float
    friction: Friction = friction_unknown

    @property
    def scaled(self) -> bool:
        """Whether the noise grows with 1/mu of the floor under the estimate."""
        return isinstance(self.noise, WheelNoise) and self.noise.per_friction

    def input_variances(self, x: float, y: float, u_l: float, u_r: float, previous_l: float,
                        previous_r: float) -> tuple[float, float, float]:
        """``Sigma_u`` of the input at the position ``x, y``, as its three entries."""
        mu = self.friction(x, y) if self.scaled else 1.0
        return self.noise.input_variances(u_l, u_r, previous_l, previous_r, mu)

    def __call__(self, x: Array, u: Array, u_previous: Array) -> Array:
        _, G = self.jacobians(x, u, self.wheel_base)
        ll, lr, rr = self.input_variances(float(x[0]), float(x[1]), float(u[0]), float(u[1]),
                                          float(u_previous[0]), float(u_previous[1]))
        return G @ np.array([[ll, lr], [lr, rr]]) @ G.T


def process_covariance(noise: InputNoise, jacobians: MotionJacobians, wheel_base: float,
                       friction: Friction = friction_unknown) -> InputProcessCovariance:
    """``Q(x, u, u_previous) = G Sigma_u G^T``: the input noise carried through the motion
    model. ``friction`` is the floor's friction the robot is told it has at a point (for a
    model that grows with 1/mu)."""
    return InputProcessCovariance(noise, jacobians, wheel_base, friction)


@functools.cache
def gate_threshold(probability: float | None, dof: int = 2) -> float:
    """Squared Mahalanobis distance below which an innovation is accepted (None: no gate)."""
    return np.inf if probability is None else chi2_quantile(probability, dof)


def blocks(matrix: Array, m: int, dim: int = 2) -> Array:
    """The m diagonal dim x dim blocks of a (m dim, m dim) matrix: (m, dim, dim)."""
    if m == 1:
        return matrix[None]
    idx = np.arange(m)
    return matrix.reshape(m, dim, m, dim)[idx, :, idx, :]


def block_diagonal(block: Array, m: int) -> Array:
    """``m`` copies of the square ``block`` along a diagonal, zeros elsewhere (the R of m
    independent items)."""
    if m == 1:
        return block
    dim = len(block)
    matrix = np.zeros((m, dim, m, dim))
    idx = np.arange(m)
    matrix[idx, :, idx, :] = block
    return matrix.reshape(m * dim, m * dim)


def clearly_positive_definite(a: float, b: float, c: float, d: float, e: float,
                              f: float) -> bool:
    """Sylvester's criterion with a margin for the symmetric 3x3 ``[[a, b, c], [b, d, e],
    [c, e, f]]``, written out for the case that runs every tick (numpy's Cholesky costs more
    in its call overhead than in the arithmetic); False for any NaN."""
    minor2 = a * d - b * b
    det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    return a >= COVARIANCE_FLOOR and d >= COVARIANCE_FLOOR and f >= COVARIANCE_FLOOR and (
        minor2 > 0.0 and det > 0.0)


def sound_covariance(P: Array) -> Array:
    """Symmetric, with every eigenvalue at least COVARIANCE_FLOOR and all entries finite."""
    P = 0.5 * (P + P.T)
    if not np.isfinite(P).all():
        raise FloatingPointError("a covariance became infinite or NaN")
    if P.shape == (3, 3):
        (a, b, c), (_, d, e), (_, _, f) = P.tolist()
        if clearly_positive_definite(a, b, c, d, e, f):
            return P
    else:
        try:
            np.linalg.cholesky(P)
            if P.diagonal().min() >= COVARIANCE_FLOOR:
                return P
        except np.linalg.LinAlgError:
            pass
    return floor_eigenvalues(P, COVARIANCE_FLOOR)


def sound_covariance3(a: float, b: float, c: float, d: float, e: float, f: float) -> Array:
    """:func:`sound_covariance` of the symmetric 3x3 ``[[a, b, c], [b, d, e], [c, e, f]]``
    given as its upper triangle in plain floats."""
    finite = (math.isfinite(a) and math.isfinite(b) and math.isfinite(c) and math.isfinite(d)
              and math.isfinite(e) and math.isfinite(f))
    P = np.array([[a, b, c], [b, d, e], [c, e, f]])
    if finite and clearly_positive_definite(a, b, c, d, e, f):
        return P
    return sound_covariance(P)


def flat_indices(accepted: NDArray[np.bool_], dim: int = 2) -> NDArray[np.int64]:
    """Rows of a flattened (m dim,) measurement vector that belong to the accepted items."""
    rows = np.flatnonzero(accepted)
    return (rows[:, None] * dim + np.arange(dim)).ravel()
