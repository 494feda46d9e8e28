"""The predict steps of the shipped filters for the shipped models, written out in plain floats.

Every control tick each filter predicts once. In numpy, a 3-state predict is a few dozen calls
on arrays of three to seven numbers, and it costs what the calls cost, not the arithmetic:
about 25 us for dead reckoning and 46 us for a UKF here. These kernels do the same arithmetic
in straight-line Python floats for the models the testbed ships: the midpoint motion model
(:func:`testbed.models.motion` and its Jacobians) with a process noise that carries a wheel
distance covariance through it (:class:`~testbed.estimators.common.InputProcessCovariance`).
A filter uses them when its models are those (:func:`fused`), and the generic numpy code for
any other: that code stays the reference, and ``tests/test_kernels.py`` requires both to
agree to 1e-12 on a recorded sensor stream.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from testbed import models
from testbed.estimators.common import Array, InputProcessCovariance, sound_covariance3
from testbed.models import wrap


def fused(motion: Any, process_cov: Any, jacobians: Any = models.motion_jacobians) -> bool:
    """Whether the kernels compute exactly what ``motion``, ``jacobians`` and
    ``process_cov`` would: they are the shipped midpoint model and an input-noise Q of it."""
    return (motion is models.motion and jacobians is models.motion_jacobians
            and isinstance(process_cov, InputProcessCovariance)
            and process_cov.jacobians is models.motion_jacobians)


def _process_noise(q: InputProcessCovariance, x: float, y: float, c: float, s: float,
                   ds: float, u_l: float, u_r: float, previous_l: float,
                   previous_r: float) -> tuple[float, float, float, float, float, float]:
    """``Q = G Sigma_u G^T`` (upper triangle) with ``G`` of the midpoint model at heading
    ``mid`` (``c, s`` its cosine and sine) for the distance ``ds`` [m]."""
    base = q.wheel_base
    ll, lr, rr = q.input_variances(x, y, u_l, u_r, previous_l, previous_r)
    turn = ds / (2.0 * base)
    g00, g01 = 0.5 * c + turn * s, 0.5 * c - turn * s
    g10, g11 = 0.5 * s - turn * c, 0.5 * s + turn * c
    g20, g21 = -1.0 / base, 1.0 / base
    h00, h01 = g00 * ll + g01 * lr, g00 * lr + g01 * rr  # rows of G Sigma_u
    h10, h11 = g10 * ll + g11 * lr, g10 * lr + g11 * rr
    h20, h21 = g20 * ll + g21 * lr, g20 * lr + g21 * rr
    return (h00 * g00 + h01 * g01, h00 * g10 + h01 * g11, h00 * g20 + h01 * g21,
            h10 * g10 + h11 * g11, h10 * g20 + h11 * g21, h20 * g20 + h21 * g21)


def midpoint_predict(x: Array, P: Array, u: Array, u_previous: Array, wheel_base: float,
                     q: InputProcessCovariance) -> tuple[Array, Array]:
    """Dead reckoning's and the EKF's predict: ``x <- f(x, u)``, ``P <- F P F^T + Q``."""
    x0, x1, heading = x.tolist()
    u_l, u_r = u.tolist()
    previous_l, previous_r = u_previous.tolist()
    ds = 0.5 * (u_l + u_r)
    dtheta = (u_r - u_l) / wheel_base
    mid = heading + 0.5 * dtheta
    c, s = math.cos(mid), math.sin(mid)
    q00, q01, q02, q11, q12, q22 = _process_noise(q, x0, x1, c, s, ds, u_l, u_r, previous_l,
                                                  previous_r)
    (a, b, cc), (_, d, e), (_, _, f) = P.tolist()
    f02, f12 = -ds * s, ds * c  # F = [[1, 0, f02], [0, 1, f12], [0, 0, 1]]
    r00, r01, r02 = a + f02 * cc, b + f02 * e, cc + f02 * f  # rows of F P
    r11, r12 = d + f12 * e, e + f12 * f
    moved = np.array([x0 + ds * c, x1 + ds * s, wrap(heading + dtheta)])
    return moved, sound_covariance3(r00 + f02 * r02 + q00, r01 + f12 * r02 + q01, r02 + q02,
                                    r11 + f12 * r12 + q11, r12 + q12, f + q22)


def cholesky3(scale: float, P: Array) -> tuple[tuple[float, float, float], ...] | None:
    """The lower Cholesky factor of ``scale P`` for a symmetric 3x3 ``P``, as rows of plain
    floats (``numpy.linalg.cholesky`` reads the lower triangle too); None if it has none."""
    (a, _, _), (b, d, _), (c, e, f) = P.tolist()
    pivot = scale * a
    if not pivot > 0.0:
        return None
    l00 = math.sqrt(pivot)
    l10, l20 = scale * b / l00, scale * c / l00
    pivot = scale * d - l10 * l10
    if not pivot > 0.0:
        return None
    l11 = math.sqrt(pivot)
    l21 = (scale * e - l20 * l10) / l11
    pivot = scale * f - l20 * l20 - l21 * l21
    if not pivot > 0.0:
        return None
    return (l00, 0.0, 0.0), (l10, l11, 0.0), (l20, l21, math.sqrt(pivot))


def unscented_midpoint_predict(x: Array, P: Array, u: Array, u_previous: Array,
                               wheel_base: float, q: InputProcessCovariance, scale: float,
                               Wm: list[float], Wc: list[float]) -> tuple[Array, Array] | None:
    """The UKF's predict: the scaled sigma points of ``(x, P)`` (``scale = n + lambda``, the
    weights ``Wm`` and ``Wc``) moved by the midpoint model, their mean (the heading's
    circular) and covariance plus Q. None if ``scale P`` has no Cholesky factor: the caller
    then repairs P as the generic code does."""
    x0, x1, heading = x.tolist()
    u_l, u_r = u.tolist()
    previous_l, previous_r = u_previous.tolist()
    factor = cholesky3(scale, P)
    if factor is None:
        return None
    (l00, _, _), (l10, l11, _), (l20, l21, l22) = factor
    ds = 0.5 * (u_l + u_r)
    dtheta = (u_r - u_l) / wheel_base
    mid = heading + 0.5 * dtheta
    q00, q01, q02, q11, q12, q22 = _process_noise(q, x0, x1, math.cos(mid), math.sin(mid), ds,
                                                  u_l, u_r, previous_l, previous_r)
    cos, sin = math.cos, math.sin
    points = ((x0, x1, heading),
              (x0 + l00, x1 + l10, heading + l20), (x0, x1 + l11, heading + l21),
              (x0, x1, heading + l22),
              (x0 - l00, x1 - l10, heading - l20), (x0, x1 - l11, heading - l21),
              (x0, x1, heading - l22))
    moved = [(p0 + ds * cos(p2 + 0.5 * dtheta), p1 + ds * sin(p2 + 0.5 * dtheta),
              wrap(p2 + dtheta)) for p0, p1, p2 in points]
    m0 = m1 = sines = cosines = 0.0
    for w, (y0, y1, y2) in zip(Wm, moved, strict=True):
        m0 += w * y0
        m1 += w * y1
        sines += w * sin(y2)
        cosines += w * cos(y2)
    m2 = math.atan2(sines, cosines)
    for w, (y0, y1, y2) in zip(Wc, moved, strict=True):
        d0, d1, d2 = y0 - m0, y1 - m1, wrap(y2 - m2)
        q00 += w * d0 * d0
        q01 += w * d0 * d1
        q02 += w * d0 * d2
        q11 += w * d1 * d1
        q12 += w * d1 * d2
        q22 += w * d2 * d2
    return np.array([m0, m1, m2]), sound_covariance3(q00, q01, q02, q11, q12, q22)
