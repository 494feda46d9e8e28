"""Adapting the measurement noise R from the innovations: the fuzzy law of the paper's FAUKF,
and Sage-Husa covariance matching (the adaptive baseline the paper lacks)."""

from __future__ import annotations

from collections import deque

import numpy as np

from testbed.estimators.common import Array
from testbed.estimators.fuzzy import MamdaniFIS
from testbed.linalg import floor_eigenvalues, mahalanobis2


def clamp_diagonal(R: Array, low: Array, high: Array) -> Array:
    """R with its diagonal held within ``low``..``high`` (d,), off-diagonals scaled so that
    the correlations stay as they were."""
    d = np.sqrt(np.diag(R))
    target = np.sqrt(np.clip(np.diag(R), low, high))
    scale = np.where(d > 0, target / np.where(d > 0, d, 1.0), 1.0)
    clamped = R * np.outer(scale, scale)
    clamped[np.diag_indices(len(R))] = np.clip(np.diag(R), low, high)
    return clamped


class FuzzyAdaptation:
    """The FAUKF's adaptation of R (METHOD.md section 4).

    The last ``window`` landmark innovations ``e_j`` (2,) and their theoretical covariances
    ``S_j`` (2, 2) give ``C_A = mean(e e^T)`` and ``C_T = mean(S)``; the degree of match is
    ``DOM = tr(C_A) / tr(C_T)`` (``"trace"``, the paper's) or ``mean(e^T S^-1 e) / 2``
    (``"nis"``: unit-free, so bearings count as much as ranges). The fuzzy system maps DOM to
    alpha and ``R <- R (1 + alpha^3)``, its diagonal clamped to ``r_min``..``r_max``.
    Until the window is full, R is left alone.
    """

    def __init__(self, fis: MamdaniFIS, window: int, dom: str, r_min: Array, r_max: Array) -> None:
        if dom not in ("trace", "nis"):
            raise ValueError(f"dom must be 'trace' or 'nis', not {dom!r}")
        self.fis = fis
        self.window = window
        self.dom_kind = dom
        self.r_min = np.asarray(r_min, dtype=float)
        self.r_max = np.asarray(r_max, dtype=float)
        self._e: deque[Array] = deque(maxlen=window)
        self._S: deque[Array] = deque(maxlen=window)
        self.dom = float("nan")  # the last degree of match
        self.alpha = 0.0  # the last tuning factor

    def adapt(self, R: Array, innovations: Array, S: Array, P_pred: Array) -> Array:
        self._e.extend(innovations)
        self._S.extend(S)
        if len(self._e) < self.window:
            return R
        e = np.array(self._e)
        S_w = np.array(self._S)
        if self.dom_kind == "trace":
            self.dom = float(np.sum(e * e) / sum(S_w[:, i, i].sum() for i in range(e.shape[1])))
        else:
            self.dom = float(np.mean(mahalanobis2(e, S_w)) / e.shape[1])
        self.alpha = self.fis(self.dom)
        return clamp_diagonal(R * (1.0 + self.alpha**3), self.r_min, self.r_max)

    def diagnostics(self) -> dict[str, float]:
        """The last degree of match and tuning factor, once the window has filled."""
        if np.isnan(self.dom):
            return {}
        return {"dom": self.dom, "alpha": self.alpha}


class SageHusaAdaptation:
    """Covariance matching with a fading memory (Sage-Husa; METHOD.md section 4b).

    For each landmark innovation ``e`` with predicted-measurement covariance ``P_pred`` (R
    excluded): ``d_k = (1 - b) / (1 - b^(k+1))``,
    ``R <- (1 - d_k) R + d_k (e e^T - P_pred)``, then the eigenvalues are clipped so that R
    stays positive definite, and the diagonal clamped to ``r_min``..``r_max``.
    """

    def __init__(self, fading: float, r_min: Array, r_max: Array) -> None:
        if not 0.0 < fading < 1.0:
            raise ValueError("the fading factor b must lie in (0, 1)")
        self.b = fading
        self.r_min = np.asarray(r_min, dtype=float)
        self.r_max = np.asarray(r_max, dtype=float)
        self.k = 0

    def adapt(self, R: Array, innovations: Array, S: Array, P_pred: Array) -> Array:
        for e, P in zip(innovations, P_pred, strict=True):
            d = (1.0 - self.b) / (1.0 - self.b ** (self.k + 1))
            R = (1.0 - d) * R + d * (np.outer(e, e) - P)
            self.k += 1
        R = floor_eigenvalues(0.5 * (R + R.T), float(self.r_min.min()))
        return clamp_diagonal(R, self.r_min, self.r_max)

    def diagnostics(self) -> dict[str, float]:
        return {}
