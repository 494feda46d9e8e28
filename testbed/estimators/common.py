"""Pieces every filter shares: noise models, innovation gating, keeping covariances sound."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from testbed.linalg import floor_eigenvalues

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

    def __post_init__(self) -> None:
        half = 0.5 * self.wheel_base
        to_wheels = np.array([[1.0, -half], [1.0, half]])  # [ds, dtheta] -> [ds_l, ds_r]
        body = np.diag([(self.sigma_v * self.dt) ** 2, self.sigma_gamma**2])
        object.__setattr__(self, "_covariance", to_wheels @ body @ to_wheels.T)

    def input_covariance(self, u: Array, u_previous: Array, friction: float) -> Array:
        """Covariance (2, 2) of ``u = [ds_l, ds_r]`` (the same for every tick)."""
        return self._covariance  # type: ignore[attr-defined, no-any-return]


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

    def input_covariance(self, u: Array, u_previous: Array, friction: float) -> Array:
        # plain floats: this runs at every predict of every filter, and a 2x2 in numpy costs
        # more in call overhead than in arithmetic
        left, right = float(u[0]), float(u[1])
        k2, floor2, common2 = self.k**2, self.floor**2, self.common**2
        slip_l = k2 * abs(left) + (self.c * (left - float(u_previous[0]))) ** 2
        slip_r = k2 * abs(right) + (self.c * (right - float(u_previous[1]))) ** 2
        if self.per_friction:
            mu = max(friction, 1e-3)
            slip_l, slip_r = slip_l / mu, slip_r / mu
        shared = common2 * (left * right)
        return np.array([[floor2 + slip_l + common2 * (left * left), shared],
                         [shared, floor2 + slip_r + common2 * (right * right)]])


InputNoise = SpeedTurnNoise | WheelNoise


def friction_unknown(x: float, y: float) -> float:
    """For a robot told nothing of its floor: 1 everywhere."""
    return 1.0


def process_covariance(noise: InputNoise, jacobians: MotionJacobians, wheel_base: float,
                       friction: Friction = friction_unknown) -> ProcessCovariance:
    """``Q(x, u, u_previous) = G Sigma_u G^T``: the input noise carried through the motion
    model. ``friction`` is the floor's friction the robot is told it has at a point (for a
    model that grows with 1/mu)."""

    scaled = isinstance(noise, WheelNoise) and noise.per_friction

    def q(x: Array, u: Array, u_previous: Array) -> Array:
        _, G = jacobians(x, u, wheel_base)
        mu = friction(float(x[0]), float(x[1])) if scaled else 1.0
        return G @ noise.input_covariance(u, u_previous, mu) @ G.T

    return q


@functools.cache
def gate_threshold(probability: float | None, dof: int = 2) -> float:
    """Squared Mahalanobis distance below which an innovation is accepted (None: no gate)."""
    return np.inf if probability is None else float(chi2.ppf(probability, dof))


def blocks(matrix: Array, m: int, dim: int = 2) -> Array:
    """The m diagonal dim x dim blocks of a (m dim, m dim) matrix: (m, dim, dim)."""
    idx = np.arange(m)
    return matrix.reshape(m, dim, m, dim)[idx, :, idx, :]


def _clearly_positive_definite(P: Array) -> bool:
    """Sylvester's criterion with a margin, written out for the 3x3 case that runs every tick
    (numpy's Cholesky costs more in its call overhead than in the arithmetic)."""
    if P.shape != (3, 3):
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return False
        return bool(P.diagonal().min() >= COVARIANCE_FLOOR)
    (a, b, c), (_, d, e), (_, _, f) = P.tolist()
    minor2 = a * d - b * b
    det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    return a >= COVARIANCE_FLOOR and d >= COVARIANCE_FLOOR and f >= COVARIANCE_FLOOR and (
        minor2 > 0.0 and det > 0.0)


def sound_covariance(P: Array) -> Array:
    """Symmetric, with every eigenvalue at least COVARIANCE_FLOOR and all entries finite."""
    P = 0.5 * (P + P.T)
    if not np.isfinite(P).all():
        raise FloatingPointError("a covariance became infinite or NaN")
    if _clearly_positive_definite(P):
        return P
    return floor_eigenvalues(P, COVARIANCE_FLOOR)


def flat_indices(accepted: NDArray[np.bool_], dim: int = 2) -> NDArray[np.int64]:
    """Rows of a flattened (m dim,) measurement vector that belong to the accepted items."""
    rows = np.flatnonzero(accepted)
    return (rows[:, None] * dim + np.arange(dim)).ravel()
