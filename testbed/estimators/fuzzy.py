"""A small Mamdani fuzzy inference system: one input, one output, one rule per input set.

Input set ``i`` fires output set ``i`` with the input's membership in it (min implication),
the clipped output sets are combined by max, and the result is defuzzified by its centroid.

The output sets are sampled on a universe of given resolution; before aggregating, the points
where each sampled set crosses its clip level are added to the universe, and the centroid of
the piecewise-linear result is integrated exactly. This is what scikit-fuzzy's control API does
(``tests/test_fuzzy.py`` checks the agreement), at about 5 ms an evaluation there
(docs/model/filters.md). Here each sampled set is kept as its few breakpoints, the result
is evaluated only where it can bend (the sets' breakpoints, and the samples on either side of
a point where one set overtakes another), and integrated in plain floats: about 15
microseconds an evaluation, and the same centroid to rounding (``tests/test_fuzzy.py`` checks
it against the integral over every sample, 1e-12 on random systems).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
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


def _sampled_outline(samples: Array, universe: Array, corners: Sequence[float],
                     ) -> tuple[list[float], list[float]]:
    """The breakpoints (x, y) of a set's samples joined by straight lines: the ends of the
    universe, and each of the set's corners that is a sample, or else the samples on either
    side of it. Between two consecutive breakpoints the joined samples are one straight line,
    since the set is straight between its corners."""
    last = len(universe) - 1
    keep = {0, last}
    for corner in corners:
        k = int(np.searchsorted(universe, corner))
        on_sample = k <= last and universe[k] == corner
        keep.update(i for i in ((k,) if on_sample else (k - 1, k)) if 0 <= i <= last)
    index = sorted(keep)
    return [float(universe[i]) for i in index], [float(samples[i]) for i in index]


def _clipped(xs: list[float], ys: list[float], level: float) -> tuple[list[float], list[float]]:
    """The outline ``xs, ys`` clipped at ``level``, with the points where it crosses it."""
    out_x, out_y = [xs[0]], [min(ys[0], level)]
    for x0, y0, x1, y1 in zip(xs, ys, xs[1:], ys[1:], strict=False):
        if (y0 >= level) != (y1 >= level):
            out_x.append(x0 + (level - y0) * (x1 - x0) / (y1 - y0))
            out_y.append(level)
        out_x.append(x1)
        out_y.append(min(y1, level))
    return out_x, out_y


def _values(xs: list[float], ys: list[float], points: list[float]) -> list[float]:
    """The outline's values at ``points`` (ascending, within its ends)."""
    values = []
    k, last = 1, len(xs) - 1
    for x in points:
        while k < last and xs[k] < x:
            k += 1
        x0, x1 = xs[k - 1], xs[k]
        values.append(ys[k] if x1 == x0 else ys[k - 1] + (ys[k] - ys[k - 1]) * (x - x0) / (x1 - x0))
    return values


def _value_at(xs: list[float], ys: list[float], x: float) -> float:
    """The outline's value at ``x`` (within its ends), as :func:`_values` finds it."""
    k = bisect_left(xs, x, 1, len(xs) - 1)
    x0, x1 = xs[k - 1], xs[k]
    return ys[k] if x1 == x0 else ys[k - 1] + (ys[k] - ys[k - 1]) * (x - x0) / (x1 - x0)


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
        self._outlines = [_sampled_outline(samples, self.universe, (s.a, s.b, s.c, s.d))
                          for s, samples in zip(self.output_sets, self._samples, strict=True)]
        self._grid = self.universe.tolist()
        self._corners = [(s.a, s.b, s.c, s.d) for s in self.input_sets]

    def memberships(self, value: float) -> Array:
        """Membership of ``value`` (clamped to the input range) in each input set."""
        return np.array(self._degrees(value))

    def _degrees(self, value: float) -> list[float]:
        v = min(max(value, self.input_range[0]), self.input_range[1])
        degrees = []
        for a, b, c, d in self._corners:  # plain floats: a handful of sets, every update
            if not a <= v <= d:
                degrees.append(0.0)
                continue
            up = 1.0 if v >= b else (v - a) / (b - a)
            down = 1.0 if v <= c else (d - v) / (d - c)
            degrees.append(min(max(min(up, down), 0.0), 1.0))
        return degrees

    def __call__(self, value: float) -> float:
        cuts = self._degrees(value)
        active = [i for i, cut in enumerate(cuts) if cut > 0.0]  # clipped at 0, it adds nothing
        if not active:
            return 0.0
        if self.defuzzify == "weighted_average":  # eq. 37: sum(alpha_j mu_j) / sum(mu_j)
            return float(np.dot([cuts[i] for i in active], self._peaks[active])
                         / sum(cuts[i] for i in active))
        return self._centroid([_clipped(*self._outlines[i], cuts[i]) for i in active])

    def _centroid(self, outlines: list[tuple[list[float], list[float]]]) -> float:
        """The centroid of the largest of the clipped sets' outlines, joined between the
        samples of the universe and the points where each crosses its clip level."""
        # every breakpoint of every clipped set: between two neighbours, each set is straight
        points = sorted({x for xs, _ in outlines for x in xs})
        each = [_values(xs, ys, points) for xs, ys in outlines]
        if len(outlines) > 1:
            for x in sorted(set(self._around_switches(points, each))):
                k = bisect_left(points, x)
                if k < len(points) and points[k] == x:
                    continue
                points.insert(k, x)
                for (xs, ys), values in zip(outlines, each, strict=True):
                    values.insert(k, _value_at(xs, ys, x))
        values = each[0] if len(each) == 1 else list(map(max, *each))
        total = moment = 0.0
        for x0, m0, x1, m1 in zip(points, values, points[1:], values[1:], strict=False):
            dx = x1 - x0
            total += dx * (m0 + m1)
            moment += dx * (x0 * (2 * m0 + m1) + x1 * (m0 + 2 * m1))
        if total <= 0.0:
            return 0.0
        return (moment / 6.0) / (total / 2.0)

    def _around_switches(self, points: list[float], each: list[list[float]]) -> list[float]:
        """The samples on either side of every point where one clipped set overtakes another
        (``each``: every set's values at ``points``): the sampled result is straight between
        those two samples (the largest set at each sample, joined by a line), not bent where
        the sets cross."""
        grid = self._grid
        extra: list[float] = []
        for i in range(len(each)):
            for j in range(i + 1, len(each)):
                vi, vj = each[i], each[j]
                for k in range(len(points) - 1):
                    d0, d1 = vi[k] - vj[k], vi[k + 1] - vj[k + 1]
                    if d0 * d1 < 0.0:  # they cross strictly between two breakpoints
                        x0, x1 = points[k], points[k + 1]
                        switch = x0 + d0 / (d0 - d1) * (x1 - x0)
                        g = min(max(bisect_right(grid, switch), 1), len(grid) - 1)
                        extra.extend((max(grid[g - 1], x0), min(grid[g], x1)))
        return extra
