"""A small Mamdani fuzzy inference system: one input, one output, one rule per input set.

Input set ``i`` fires output set ``i`` with the input's membership in it (min implication),
the clipped output sets are combined by max, and the result is defuzzified by its centroid.

The output sets are sampled on a universe of given resolution; before aggregating, the points
where each sampled set crosses its clip level are added to the universe, and the centroid of
the piecewise-linear result is integrated exactly. This is what scikit-fuzzy's control API does
(``tests/test_fuzzy.py`` checks the agreement), in a few vectorised numpy calls instead of its
general machinery: about 5 ms an evaluation there (``../shared/MEASURED.md``), tens of
microseconds here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Trapezoid:
    """Membership 0 below ``a``, rising to 1 at ``b``, 1 up to ``c``, falling to 0 at ``d``.
    A triangle has ``b == c``; a shoulder has ``a == b`` or ``c == d``."""

    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        if not self.a <= self.b <= self.c <= self.d:
            raise ValueError(f"set corners must be ordered a <= b <= c <= d, not {self}")

    @classmethod
    def triangle(cls, a: float, b: float, c: float) -> Trapezoid:
        return cls(a, b, b, c)

    def __call__(self, x: Array | float) -> Array:
        x = np.asarray(x, dtype=float)
        rise = np.ones_like(x) if self.b == self.a else (x - self.a) / (self.b - self.a)
        fall = np.ones_like(x) if self.d == self.c else (self.d - x) / (self.d - self.c)
        inside = (x >= self.a) & (x <= self.d)
        return np.where(inside, np.clip(np.minimum(rise, fall), 0.0, 1.0), 0.0)


class MamdaniFIS:
    """``fis(value) -> output``: the rules ``input_sets[i] -> output_sets[i]``."""

    def __init__(self, input_sets: Sequence[Trapezoid], output_sets: Sequence[Trapezoid],
                 input_range: tuple[float, float], output_universe: Array) -> None:
        if len(input_sets) != len(output_sets) or not input_sets:
            raise ValueError("one output set per input set")
        self.input_sets = tuple(input_sets)
        self.output_sets = tuple(output_sets)
        self.input_range = input_range
        self.universe = np.asarray(output_universe, dtype=float)
        self._samples = np.stack([s(self.universe) for s in self.output_sets])  # (k, n)
        self._x0, self._x1 = self.universe[:-1], self.universe[1:]
        self._y0, self._y1 = self._samples[:, :-1], self._samples[:, 1:]

    def memberships(self, value: float) -> Array:
        """Membership of ``value`` (clamped to the input range) in each input set."""
        v = min(max(value, self.input_range[0]), self.input_range[1])
        return np.array([float(s(v)) for s in self.input_sets])

    def __call__(self, value: float) -> float:
        cuts = self.memberships(value)
        # where each sampled output set crosses its clip level, between two samples
        level = cuts[:, None]
        above0 = np.where(level > 0, self._y0 >= level, self._y0 > 0)  # a zero cut marks
        above1 = np.where(level > 0, self._y1 >= level, self._y1 > 0)  # where the set starts
        crossing = above0 != above1
        rows, cols = np.nonzero(crossing)
        y0, y1 = self._y0[rows, cols], self._y1[rows, cols]
        x0, x1 = self._x0[cols], self._x1[cols]
        points = x0 + (cuts[rows] - y0) * (x1 - x0) / (y1 - y0)
        xs = np.union1d(self.universe, points)
        mf = np.max(np.minimum(cuts[:, None], np.stack(
            [np.interp(xs, self.universe, s) for s in self._samples])), axis=0)
        dx = np.diff(xs)
        area = dx * (mf[:-1] + mf[1:]) / 2.0
        total = float(area.sum())
        if total <= 0.0:
            return 0.0
        moment = dx / 6.0 * (xs[:-1] * (2 * mf[:-1] + mf[1:]) + xs[1:] * (mf[:-1] + 2 * mf[1:]))
        return float(moment.sum() / total)
