"""Sage-Husa adaptation of R: the fading weights, convergence to the true R, positive
definiteness, and the diagonal clamp.

Expected values are worked out by hand, or come from the closed form of the fading-memory
recursion (a weighted mean with weights b^(n-1-j)), or from the distribution the innovations
are drawn from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.estimators.adapt import SageHusaAdaptation, clamp_diagonal

WIDE_MIN = np.array([1e-9, 1e-9])
WIDE_MAX = np.array([1e3, 1e3])


def adapt_one(adaptation, R, e, P):
    """One landmark innovation ``e`` (2,) with predicted-measurement covariance ``P``."""
    e = np.asarray(e, dtype=float)[None]
    P = np.asarray(P, dtype=float)[None]
    return adaptation.adapt(R, e, P + R, P)


def adapt_many(adaptation, R, es, Ps):
    es, Ps = np.asarray(es, dtype=float), np.asarray(Ps, dtype=float)
    return adaptation.adapt(R, es, Ps + R, Ps)


def assert_spd(R, floor=0.0):
    np.testing.assert_allclose(R, R.T, rtol=0.0, atol=1e-15 * np.abs(R).max())
    np.linalg.cholesky(R)  # raises unless positive definite
    assert np.linalg.eigvalsh(R).min() >= floor * (1.0 - 1e-9)


# hand-made samples: e e^T - P is positive definite for the first, indefinite for the others
E1, P1 = (2.0, 1.0), [[1.0, 0.5], [0.5, 0.2]]  # e e^T - P = [[3, 1.5], [1.5, 0.8]]
E2, P2 = (1.0, 0.0), [[0.5, 0.0], [0.0, 0.1]]  # e e^T - P = [[0.5, 0], [0, -0.1]]
E3, P3 = (0.0, 1.0), [[0.1, 0.0], [0.0, 0.5]]  # e e^T - P = [[-0.1, 0], [0, 0.5]]


# ---------------------------------------------------------------- fading weights


@pytest.mark.parametrize("b", [0.3, 0.9, 0.99])
def test_first_innovation_has_full_weight(b):
    adaptation = SageHusaAdaptation(b, WIDE_MIN, WIDE_MAX)
    R = adapt_one(adaptation, 7.0 * np.eye(2), E1, P1)  # the prior R is forgotten at once
    np.testing.assert_allclose(R, [[3.0, 1.5], [1.5, 0.8]], rtol=0.0, atol=1e-12)


@pytest.mark.parametrize(("b", "expected"), [
    # d_1 = 1/(1+b): b = 0.5 gives 2/3, R = 1/3 [[3, 1.5], [1.5, 0.8]] + 2/3 [[0.5, 0], [0, -0.1]]
    (0.5, [[4.0 / 3.0, 0.5], [0.5, 0.2]]),
    # b = 0.8 gives 5/9, R = 4/9 [[3, 1.5], [1.5, 0.8]] + 5/9 [[0.5, 0], [0, -0.1]]
    (0.8, [[29.0 / 18.0, 2.0 / 3.0], [2.0 / 3.0, 0.3]]),
])
def test_second_innovation_has_weight_one_over_one_plus_b(b, expected):
    one_by_one = SageHusaAdaptation(b, WIDE_MIN, WIDE_MAX)
    R = adapt_one(one_by_one, 7.0 * np.eye(2), E1, P1)
    R = adapt_one(one_by_one, R, E2, P2)
    np.testing.assert_allclose(R, expected, rtol=0.0, atol=1e-12)
    # the same two innovations in one update (two landmarks seen at once)
    together = SageHusaAdaptation(b, WIDE_MIN, WIDE_MAX)
    R = adapt_many(together, 7.0 * np.eye(2), [E1, E2], [P1, P2])
    np.testing.assert_allclose(R, expected, rtol=0.0, atol=1e-12)


def test_third_innovation_has_weight_one_over_one_plus_b_plus_b_squared():
    # b = 0.5: d_2 = 1/1.75 = 4/7; R = 3/7 [[4/3, 0.5], [0.5, 0.2]] + 4/7 [[-0.1, 0], [0, 0.5]]
    adaptation = SageHusaAdaptation(0.5, WIDE_MIN, WIDE_MAX)
    R = np.eye(2)
    for e, P in ((E1, P1), (E2, P2), (E3, P3)):
        R = adapt_one(adaptation, R, e, P)
    np.testing.assert_allclose(R, np.array([[3.6, 1.5], [1.5, 2.6]]) / 7.0, rtol=0.0,
                               atol=1e-12)


def test_fading_memory_is_the_exponentially_weighted_mean():
    # Unrolled, the recursion is R_n = sum_j b^(n-1-j) M_j / sum_j b^(n-1-j), M_j = e e^T - P
    b, n = 0.9, 60
    rng = np.random.default_rng(21)
    es = rng.normal(0.0, 1.0, size=(n, 2)) * [0.3, 0.05]
    P = np.array([[1e-3, 2e-4], [2e-4, 1e-4]])
    M = np.einsum("ki,kj->kij", es, es) - P
    w = b ** np.arange(n - 1, -1, -1)
    expected = np.einsum("k,kij->ij", w, M) / w.sum()
    assert np.linalg.eigvalsh(expected).min() > 1e-4  # no clipping involved

    adaptation = SageHusaAdaptation(b, WIDE_MIN, WIDE_MAX)
    R = adapt_many(adaptation, np.eye(2), es[:20], np.repeat(P[None], 20, axis=0))
    for e in es[20:]:
        R = adapt_one(adaptation, R, e, P)
    np.testing.assert_allclose(R, expected, rtol=1e-9, atol=1e-15)


# ---------------------------------------------------------------- convergence

R_TRUE = np.array([[0.04, 0.003], [0.003, 0.0025]])  # correlation 0.3
P_PRED = np.array([[0.01, 0.001], [0.001, 0.0006]])


def innovations(n, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, 2)) @ np.linalg.cholesky(R_TRUE + P_PRED).T


def relative_error(R):
    """Each entry's error relative to sqrt(R_ii R_jj) of the true R (for the off-diagonal:
    the error in the correlation coefficient)."""
    d = np.sqrt(np.diag(R_TRUE))
    return np.abs(R - R_TRUE) / np.outer(d, d)


def test_converges_to_the_true_r_with_b_0_99():
    # With b = 0.99 the memory is ~100 innovations, so one estimate of R[0, 0] scatters by
    # ~sqrt(1-b) (R+P)/R ~ 12 %; its average over the last 19 000 of 20 000 is within a few %.
    adaptation = SageHusaAdaptation(0.99, [1e-6, 1e-6], [1.0, 1.0])
    R = 0.5 * np.eye(2)
    total, count = np.zeros((2, 2)), 0
    for k, e in enumerate(innovations(20_000, seed=31)):
        R = adapt_one(adaptation, R, e, P_PRED)
        if k >= 1000:
            total += R
            count += 1
    assert relative_error(total / count).max() < 0.05
    assert relative_error(R).max() < 0.5  # the last estimate too, more loosely
    # R + P would be the answer had P_pred not been subtracted: it is 25 % off
    assert (total / count)[0, 0] < 0.95 * (R_TRUE + P_PRED)[0, 0]


def test_converges_to_the_true_r_with_a_long_memory():
    # b = 0.9999 weighs 20 000 innovations almost equally: the last R itself is within a few %
    adaptation = SageHusaAdaptation(0.9999, [1e-6, 1e-6], [1.0, 1.0])
    R = 0.5 * np.eye(2)
    P = np.repeat(P_PRED[None], 10, axis=0)
    for batch in innovations(20_000, seed=32).reshape(-1, 10, 2):
        R = adaptation.adapt(R, batch, P + R, P)
    assert relative_error(R).max() < 0.05


# ---------------------------------------------------------------- positive definiteness

P_BIG = np.array([[0.01, 0.004], [0.004, 0.002]])
R_MIN = np.array([1e-4, 2e-5])
R_MAX = np.array([0.1, 0.05])


def test_innovations_far_smaller_than_p_pred_keep_r_positive_definite():
    # e e^T - P is close to -P_BIG: the recursion alone would drive R negative definite
    floor = R_MIN.min()
    adaptation = SageHusaAdaptation(0.95, R_MIN, R_MAX)
    rng = np.random.default_rng(41)
    R = np.diag([0.01, 0.001])
    for _ in range(200):
        m = int(rng.integers(1, 4))
        es = rng.normal(0.0, 1e-4, size=(m, 2))
        R = adapt_many(adaptation, R, es, np.repeat(P_BIG[None], m, axis=0))
        assert_spd(R, floor)
        assert np.all(np.diag(R) >= R_MIN)
        assert np.all(np.diag(R) <= R_MAX)
    # both eigenvalues end at the floor, and the diagonal is then lifted to r_min
    np.testing.assert_allclose(R, np.diag(R_MIN), rtol=0.0, atol=1e-12)


def test_mixed_innovations_keep_r_positive_definite_within_the_clamps():
    # large in the first component, tiny in the second: e e^T - P is indefinite
    adaptation = SageHusaAdaptation(0.95, R_MIN, R_MAX)
    rng = np.random.default_rng(42)
    R = np.diag([0.01, 0.001])
    for _ in range(200):
        m = int(rng.integers(1, 4))
        es = rng.normal(0.0, 1.0, size=(m, 2)) * [0.5, 1e-4]
        R = adapt_many(adaptation, R, es, np.repeat(P_BIG[None], m, axis=0))
        assert_spd(R)
        assert np.all(np.diag(R) >= R_MIN)
        assert np.all(np.diag(R) <= R_MAX)


@pytest.mark.xfail(strict=True, reason="the eigenvalue floor is applied before "
                   "clamp_diagonal; when the clamp scales a diagonal down (after an outlier) "
                   "the correlation is kept, so R's smallest eigenvalue falls far below the "
                   "floor (here 1.5e-6 against 2e-5: R is nearly singular)")
def test_an_outlier_does_not_push_the_eigenvalues_below_the_floor():
    adaptation = SageHusaAdaptation(0.95, R_MIN, R_MAX)
    R = np.diag([0.01, 0.001])
    for _ in range(50):
        R = adapt_one(adaptation, R, (1e-4, -1e-4), P_BIG)
    np.testing.assert_allclose(R, np.diag(R_MIN), rtol=0.0, atol=1e-12)
    R = adapt_one(adaptation, R, (10.0, 3.0), P_BIG)  # one gross outlier in both components
    np.testing.assert_allclose(np.diag(R), R_MAX, rtol=0.0, atol=1e-15)
    assert_spd(R)
    assert np.linalg.eigvalsh(R).min() >= R_MIN.min()


# ---------------------------------------------------------------- clamp_diagonal


def test_clamp_diagonal_clips_the_diagonal_and_keeps_the_correlation():
    R = np.array([[4.0, 0.3], [0.3, 0.09]])  # sigmas 2 and 0.3, correlation 0.5
    original = R.copy()
    got = clamp_diagonal(R, np.array([0.1, 0.25]), np.array([1.0, 2.0]))
    # diagonal to 1 (clipped down) and 0.25 (up); off-diagonal 0.5 * sqrt(1 * 0.25)
    np.testing.assert_allclose(got, [[1.0, 0.25], [0.25, 0.25]], rtol=0.0, atol=1e-15)
    np.testing.assert_array_equal(R, original)  # the input is left alone

    R = np.array([[0.01, -0.006], [-0.006, 9.0]])  # sigmas 0.1 and 3, correlation -0.02
    got = clamp_diagonal(R, np.array([0.04, 0.01]), np.array([1.0, 4.0]))
    np.testing.assert_allclose(got, [[0.04, -0.008], [-0.008, 4.0]], rtol=0.0, atol=1e-15)
    corr = got[0, 1] / math.sqrt(got[0, 0] * got[1, 1])
    assert corr == pytest.approx(-0.02, abs=1e-12)


def test_clamp_diagonal_leaves_a_matrix_within_the_bounds_unchanged_and_lifts_zeros():
    R = np.array([[0.5, 0.1], [0.1, 0.2]])
    np.testing.assert_allclose(clamp_diagonal(R, np.array([0.1, 0.1]), np.array([1.0, 1.0])),
                               R, rtol=0.0, atol=1e-15)
    zero = np.array([[0.0, 0.0], [0.0, 0.3]])
    np.testing.assert_allclose(clamp_diagonal(zero, np.array([0.1, 0.1]), np.array([1.0, 1.0])),
                               [[0.1, 0.0], [0.0, 0.3]], rtol=0.0, atol=1e-15)


# ---------------------------------------------------------------- arguments


@pytest.mark.parametrize("b", [0.0, 1.0, -0.5, 1.5, math.nan])
def test_fading_factor_outside_zero_one_is_rejected(b):
    with pytest.raises(ValueError, match="fading"):
        SageHusaAdaptation(b, R_MIN, R_MAX)
