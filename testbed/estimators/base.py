"""What every estimator exposes, and the bookkeeping they share."""

from __future__ import annotations

import numpy as np

from testbed.estimators.common import Array, sound_covariance


class Estimator:
    """A state estimate ``x`` (3,) with covariance ``P`` (3, 3), valid from construction.

    ``predict(u)`` takes one tick's wheel distances, ``update(z, landmarks)`` the range-bearing
    observations (m, 2) of the landmarks at ``landmarks`` (m, 2); m may be 0. After an update,
    ``innovation`` and ``innovation_cov`` hold the accepted part of the last innovation and its
    covariance; ``updates`` counts landmark observations used, ``rejected`` those the gate
    turned away.
    """

    name = "estimator"

    def __init__(self, x0: Array, P0: Array) -> None:
        self.x = np.array(x0, dtype=float)
        self.P = sound_covariance(np.array(P0, dtype=float))
        if self.x.shape != (3,) or self.P.shape != (3, 3):
            raise ValueError("x0 must have shape (3,) and P0 (3, 3)")
        self.innovation = np.zeros(0)
        self.innovation_cov = np.zeros((0, 0))
        self.updates = 0
        self.rejected = 0

    def predict(self, u: Array) -> None:
        raise NotImplementedError

    def update(self, z: Array, landmarks: Array) -> None:
        raise NotImplementedError

    @property
    def measurement_noise(self) -> Array | None:
        """The 2x2 per-landmark R in use, for filters that have one."""
        return None
