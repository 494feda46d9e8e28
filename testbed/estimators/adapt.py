"""Adapting the measurement noise R from the innovations: the fuzzy law of the paper's FAUKF,
and Sage-Husa covariance matching (the adaptive baseline the paper lacks)."""

from __future__ import annotations

from collections import deque

import numpy as np

from testbed.core.linalg import mahalanobis2
from testbed.estimators.common import Array
from testbed.estimators.fuzzy import MamdaniFIS


def diagonal_within(R: Array, low: list[float], high: list[float]) -> bool:
    """Whether R's diagonal lies within ``low``..``high``: the usual case, told apart in plain
    floats."""
    return all(lo <= v <= hi for v, lo, hi in zip(R.diagonal().tolist(), low, high,
                                                   strict=True))


def clamp_diagonal(R: Array, low: Array, high: Array) -> Array:
    """R with its diagonal held within ``low``..``high`` (d,), off-diagonals scaled so that
    the correlations stay as they were."""
    if diagonal_within(R, low.tolist(), high.tolist()):
        return R.copy()
    variances = np.diag(R)
    clamped_variances = np.minimum(np.maximum(variances, low), high)
    d = np.sqrt(variances)
    target = np.sqrt(clamped_variances)
    scale = np.where(d > 0, target / np.where(d > 0, d, 1.0), 1.0)
    clamped = R * np.outer(scale, scale)
    clamped[np.diag_indices(len(R))] = clamped_variances
    return clamped


class FuzzyAdaptation:
    """The FAUKF's adaptation of R (docs/model/index.md, the fuzzy adaptation of R).

    The last ``window`` landmark innovations ``e_j`` (2,) and their theoretical covariances
    ``S_j`` (2, 2) give ``C_A = mean(e e^T)`` and ``C_T = mean(S)``; the degree of match is
    ``DOM = tr(C_A) / tr(C_T)`` (``"trace"``, the paper's) or ``mean(e^T S^-1 e) / 2``
    (``"nis"``: unit-free, so bearings count as much as ranges). The fuzzy system maps DOM to
    alpha and ``R <- R (1 + alpha^3)``, its diagonal clamped to ``r_min``..``r_max``: one
    scalar law, which can make R larger or smaller but never change its shape (the ratio of
    range to bearing variance stays the initial R's). With ``"per_axis"`` each measurement
    component ``i`` has its own ``DOM_i = sum(e_i^2) / sum(S_ii)`` and its own inference, and
    ``R <- D R D`` with ``D = diag(sqrt(1 + alpha_i^3))``: the range and bearing variances are
    scaled separately. Until the window is full, R is left alone.
    """

    def __init__(self, fis: MamdaniFIS, window: int, dom: str, r_min: Array, r_max: Array) -> None:
        if dom not in ("trace", "nis", "per_axis"):
            raise ValueError(f"dom must be 'trace', 'nis' or 'per_axis', not {dom!r}")
        self.fis = fis
        self.window = window
        self.dom_kind = dom
        self.r_min = np.asarray(r_min, dtype=float)
        self.r_max = np.asarray(r_max, dtype=float)
        self._bounds = (self.r_min.tolist(), self.r_max.tolist())
        # the window, a series of floats each: e_i^2 and S_ii of each component i, and
        # e^T S^-1 e of each innovation (summed in the window's order by sum(), in C)
        dim = len(self.r_min)
        self._errors: list[deque[float]] = [deque(maxlen=window) for _ in range(dim)]
        self._variances: list[deque[float]] = [deque(maxlen=window) for _ in range(dim)]
        self._nis: deque[float] = deque(maxlen=window)
        self.dom = float("nan")  # the last degree of match
        self.alpha = 0.0  # the last tuning factor
        self.doms: Array = np.zeros(0)  # per_axis: the last degree of match of each component
        self.alphas: Array = np.zeros(0)

    def adapt(self, R: Array, innovations: Array, S: Array, P_pred: Array) -> Array:
        # plain floats: a few numbers an update, and numpy's overhead would be most of it
        for row, block in zip(innovations.tolist(), S.tolist(), strict=True):
            for i, (errors, variances) in enumerate(zip(self._errors, self._variances,
                                                        strict=True)):
                errors.append(row[i] * row[i])
                variances.append(block[i][i])
        if self.dom_kind == "nis":
            self._nis.extend(mahalanobis2(innovations, S).tolist())
        if len(self._variances[0]) < self.window:
            return R
        error_sums = [sum(errors) for errors in self._errors]
        variance_sums = [sum(variances) for variances in self._variances]
        if self.dom_kind == "per_axis":
            self.doms = np.array(error_sums) / np.array(variance_sums)
            self.alphas = np.array([self.fis(float(d)) for d in self.doms])
            scale = np.sqrt(1.0 + self.alphas**3)
            return self._clamp(R * np.outer(scale, scale))
        if self.dom_kind == "trace":
            self.dom = sum(error_sums) / sum(variance_sums)
        else:
            self.dom = sum(self._nis) / len(self._nis) / len(self._errors)
        self.alpha = self.fis(self.dom)
        return self._clamp(R * (1.0 + self.alpha**3))

    def _clamp(self, R: Array) -> Array:
        """:func:`clamp_diagonal` of a new R, which needs no copy when it is within the
        bounds (their lists made once)."""
        return R if diagonal_within(R, *self._bounds) else clamp_diagonal(R, self.r_min,
                                                                           self.r_max)

    def restart(self) -> None:
        """Forget the window: R is left alone until it has filled again."""
        for series in (*self._errors, *self._variances, self._nis):
            series.clear()
        self.dom = float("nan")
        self.alpha = 0.0
        self.doms, self.alphas = np.zeros(0), np.zeros(0)

    def diagnostics(self) -> dict[str, float]:
        """The last degree of match and tuning factor (per component with ``per_axis``:
        ``dom_0``, ``alpha_0``, ...), once the window has filled."""
        if self.dom_kind == "per_axis":
            return {**{f"dom_{i}": float(d) for i, d in enumerate(self.doms)},
                    **{f"alpha_{i}": float(a) for i, a in enumerate(self.alphas)}}
        if np.isnan(self.dom):
            return {}
        return {"dom": self.dom, "alpha": self.alpha}


class SageHusaAdaptation:
    """Covariance matching of R's diagonal with a fading memory (Sage-Husa; docs/model/index.md,
    the adaptive baseline), as the AUKF uses it.

    For each landmark innovation ``e`` with predicted-measurement covariance ``P_pred`` (R
    excluded), each variance's estimate moves ``r <- b r + (1 - b) (e_i^2 - P_pred_ii)``,
    starting from the initial R (which so counts as the prior, its weight fading as ``b^n``),
    and is held within ``r_min``..``r_max``. R itself keeps its initial value for the first
    ``burn_in`` innovations, then is ``diag(r)``.

    Only the diagonal adapts: the cross term of ``e e^T`` is noise, and matched on the full 2x2
    R it drove the range-bearing correlation to +/-0.9-1.0. The fading factor applies from the
    first sample on: the classic weight ``d_k = (1 - b) / (1 - b^(k+1))`` gives the first
    innovation the weight 1, replacing the initial R by one noisy sample.
    """

    def __init__(self, fading: float, r_min: Array, r_max: Array, burn_in: int = 0) -> None:
        if not 0.0 < fading < 1.0:
            raise ValueError("the fading factor b must lie in (0, 1)")
        if burn_in < 0:
            raise ValueError("the burn-in must be at least 0 innovations")
        self.b = fading
        self.r_min = np.asarray(r_min, dtype=float)
        self.r_max = np.asarray(r_max, dtype=float)
        self.burn_in = burn_in
        self.k = 0  # innovations seen
        self._estimate: Array | None = None  # the variances' estimate

    def adapt(self, R: Array, innovations: Array, S: Array, P_pred: Array) -> Array:
        if self._estimate is None:
            self._estimate = np.diag(R).astype(float)
        estimate = self._estimate
        for e, P in zip(innovations, P_pred, strict=True):
            estimate = self.b * estimate + (1.0 - self.b) * (np.square(e) - np.diag(P))
            estimate = np.clip(estimate, self.r_min, self.r_max)
            self.k += 1
        self._estimate = estimate
        if self.k < self.burn_in:
            return R
        return np.diag(estimate)

    def restart(self) -> None:
        """Start again from the R the filter next passes in, burn-in included."""
        self._estimate = None
        self.k = 0

    def diagnostics(self) -> dict[str, float]:
        return {}
