"""Linear algebra the estimators and the metrics share."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def mahalanobis2(e: Array, S: Array) -> Array:
    """Squared Mahalanobis distances ``e_k^T S_k^-1 e_k`` of vectors (k, n) with covariances
    (k, n, n): a NIS for innovations, a NEES for estimation errors."""
    return np.einsum("ki,ki->k", e, np.linalg.solve(S, e[..., None])[..., 0])


def floor_eigenvalues(M: Array, floor: float) -> Array:
    """The symmetric matrix ``M`` with every eigenvalue raised to at least ``floor``."""
    values, vectors = np.linalg.eigh(M)
    return (vectors * np.clip(values, floor, None)) @ vectors.T
