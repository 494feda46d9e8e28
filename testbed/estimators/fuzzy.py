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
                 input_range: tuple[float, float], output_universe: Array,
                 defuzzify: str = "centroid") -> None:
        if len(input_sets) != len(output_sets) or not input_sets:
            raise ValueError("one output set per input set")
        if defuzzify not in ("centroid", "weighted_average"):
            raise ValueError(f"defuzzify must be 'centroid' or 'weighted_average', "
                             f"not {defuzzify!r}")
        self.defuzzify = defuzzify
        # the paper's eq. 37: each output set stands for its peak (the middle of its plateau)
        self._peaks = np.array([(s.b + s.c) / 2.0 for s in output_sets])
        self.input_sets = tuple(input_sets)
        self.output_sets = tuple(output_sets)
        self.input_range = input_range
        self.universe = np.asarray(output_universe, dtype=float)
        self._samples = np.stack([s(self.universe) for s in self.output_sets])  # (k, n)
        self._x0, self._x1 = self.universe[:-1], self.universe[1:]
        self._y0, self._y1 = self._samples[:, :-1], self._samples[:, 1:]
        self._corners = [(s.a, s.b, s.c, s.d) for s in self.input_sets]

    def memberships(self, value: float) -> Array:
        """Membership of ``value`` (clamped to the input range) in each input set."""
        v = min(max(value, self.input_range[0]), self.input_range[1])
        degrees = []
        for a, b, c, d in self._corners:  # plain floats: a handful of sets, every update
            if not a <= v <= d:
                degrees.append(0.0)
                continue
            up = 1.0 if v >= b else (v - a) / (b - a)
            down = 1.0 if v <= c else (d - v) / (d - c)
            degrees.append(min(max(min(up, down), 0.0), 1.0))
        return np.array(degrees)

    def __call__(self, value: float) -> float:
        cuts = self.memberships(value)
        active = np.flatnonzero(cuts > 0.0)  # a set clipped at zero adds nothing
        if active.size == 0:
            return 0.0
        if self.defuzzify == "weighted_average":  # eq. 37: sum(alpha_j mu_j) / sum(mu_j)
            return float(cuts[active] @ self._peaks[active] / cuts[active].sum())
        level = cuts[active][:, None]
        y0, y1 = self._y0[active], self._y1[active]
        # where each active sampled output set crosses its clip level, between two samples
        rows, cols = np.nonzero((y0 >= level) != (y1 >= level))
        x0 = self._x0[cols]
        a, b = y0[rows, cols], y1[rows, cols]
        points = x0 + (level[rows, 0] - a) * (self._x1[cols] - x0) / (b - a)
        xs = np.sort(np.concatenate([self.universe, points]))
        clipped = [np.minimum(cut, np.interp(xs, self.universe, self._samples[i]))
                   for i, cut in zip(active, cuts[active], strict=True)]
        mf = clipped[0] if len(clipped) == 1 else np.max(clipped, axis=0)
        dx = np.diff(xs)
        m0, m1 = mf[:-1], mf[1:]
        total = float(dx @ (m0 + m1)) / 2.0
        if total <= 0.0:
            return 0.0
        moment = float(dx @ (xs[:-1] * (2 * m0 + m1) + xs[1:] * (m0 + 2 * m1))) / 6.0
        return moment / total
