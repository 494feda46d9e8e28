"""The chi-square quantile the gates, the consistency checks and the tables share.

It is ``2 P^-1(k / 2, p)``, with ``P^-1`` the inverse of the regularised lower incomplete gamma
function, from ``scipy.special``: the formula ``scipy.stats.chi2.ppf`` evaluates, without
importing ``scipy.stats``, which a run otherwise needs for nothing else.
"""

from __future__ import annotations

from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import gammaincinv


@overload
def chi2_quantile(probability: float, dof: float) -> float: ...
@overload
def chi2_quantile(probability: ArrayLike, dof: ArrayLike) -> NDArray[np.float64]: ...
def chi2_quantile(probability: ArrayLike, dof: ArrayLike) -> float | NDArray[np.float64]:
    """The value a chi-square variable with ``dof`` degrees of freedom falls below with
    ``probability`` (each may be an array; they broadcast)."""
    value = 2.0 * gammaincinv(np.asarray(dof, dtype=float) / 2.0, probability)
    return float(value) if np.ndim(value) == 0 else np.asarray(value, dtype=float)
