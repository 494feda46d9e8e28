"""Where a time-series plot's legend goes so that it covers none of the data.

Rerun draws a plot's legend inside the plot, in one of its corners, over the lines. Which
corner is free depends on the data: a position error that climbs at the start has its free
corner on the right, one that climbs at the end on the left. :func:`place_legend` looks at
the series a plot will show and takes the legend's size in the plot at the viewer's default
window (1280 x 800, the smallest a person will look at it with). It then makes room for the
legend the cheaper of two ways: the y axis widened above or below the data, in the corner
where that takes least; or the time axis run on past the data's end, the legend in the empty
strip on the right. The cost of each is the share of the plot the data gives up; the ranges
go into the blueprint. A bigger window only makes the legend smaller against the plot, so its
box stays empty.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

# Measured on screenshots of the viewer at 1280 x 800 (logical pixels): the smallest plot of
# the recording's left column, and a legend's rows, padding and width per label character.
PLOT_HEIGHT_PX = 190.0
PLOT_WIDTH_PX = 390.0
LEGEND_ROW_PX = 22.0
LEGEND_PADDING_PX = 8.0
LEGEND_MARKER_PX = 32.0
LEGEND_CHAR_PX = 6.7
MARGIN = 0.04  # the data keeps this share of the plot clear of the legend and the edges

CORNERS = ("LeftTop", "RightTop", "LeftBottom", "RightBottom")  # rerun's Corner2D names


@dataclass(frozen=True)
class LegendPlace:
    """A legend's corner (a :data:`CORNERS` name) and the y range [lo, hi] and time range
    [t0, t1] [s] the plot should show so that the legend covers no data (None: the plot's
    own range will do)."""

    corner: str
    y_range: tuple[float, float] | None = None
    t_range: tuple[float, float] | None = None


def place_legend(series: Sequence[tuple[ArrayLike, ArrayLike]], labels: Sequence[str],
                 span: tuple[float, float], view_end: float | None = None) -> LegendPlace:
    """Where the legend of a plot of ``series`` ((times, values) pairs, one per line)
    labelled ``labels`` goes, and the ranges that keep its box empty. ``span`` [s] is the
    time the plot's data covers. With ``view_end`` the time axis runs to it (plots that share
    a time axis): the legend goes in the strip past the data if it fits, else in the corner
    that widens the y range least. Without, the cheaper of that corner and a time axis run on
    just far enough for the legend (then ``t_range`` says how far)."""
    times, values = _finite(series)
    t0, t1 = span
    if len(values) == 0 or not t1 > t0:
        return LegendPlace(CORNERS[0], None, None if view_end is None else (t0, view_end))
    tall = (len(labels) * LEGEND_ROW_PX + LEGEND_PADDING_PX) / PLOT_HEIGHT_PX + MARGIN
    wide = (LEGEND_MARKER_PX + LEGEND_CHAR_PX * max((len(s) for s in labels), default=0)) \
        / PLOT_WIDTH_PX + MARGIN
    lo, hi = float(values.min()), float(values.max())
    height = hi - lo if hi > lo else (abs(hi) or 1.0)
    lo, hi = lo - MARGIN * height, hi + MARGIN * height
    end = t1 if view_end is None else max(view_end, t1)
    if view_end is not None and (end - t1) / (end - t0) >= wide:  # it fits past the data
        return LegendPlace("RightTop", (lo, hi), (t0, end))
    run_on = t0 + (t1 - t0) / (1.0 - wide) if wide < 1.0 - MARGIN else None
    corner = _cheapest_corner(times, values, lo, hi, tall, wide, (t0, end))
    t_range = None if view_end is None else (t0, end)
    if corner is None:  # no y range leaves room for it
        if view_end is None and run_on is not None:
            return LegendPlace("RightTop", (lo, hi), (t0, run_on))
        return LegendPlace(_least_crossed(times, values, lo, hi, tall, wide, (t0, end)), None,
                           t_range)
    name, y_range = corner
    given_up = 1.0 - (hi - lo) / (y_range[1] - y_range[0])
    if view_end is None and run_on is not None and wide < given_up:
        return LegendPlace("RightTop", (lo, hi), (t0, run_on))
    return LegendPlace(name, y_range, t_range)


def place_legends(plots: Mapping[str, tuple[Sequence[tuple[ArrayLike, ArrayLike]],
                                             Sequence[str]]],
                  span: tuple[float, float]) -> dict[str, LegendPlace]:
    """:func:`place_legend` for plots that share one time axis (so that a moment is at the
    same place in each), ``plots`` mapping a name to (series, labels): the axis runs as far
    past ``span`` as the candidate (none, or the end one plot's legend needs on its own) that
    gives up least of the plots' area in total."""
    alone = {name: place_legend(series, labels, span) for name, (series, labels) in
             plots.items()}
    ends = sorted({place.t_range[1] for place in alone.values() if place.t_range is not None})
    if not ends:
        return alone
    best: tuple[float, dict[str, LegendPlace]] | None = None
    for end in ends:
        shared = {name: place_legend(series, labels, span, end)
                  for name, (series, labels) in plots.items()}
        cost = sum(given_up(shared[name], series, span) for name, (series, _) in plots.items())
        if best is None or cost < best[0] - 1e-12:
            best = (cost, shared)
    assert best is not None
    return best[1]


def given_up(place: LegendPlace, series: Sequence[tuple[ArrayLike, ArrayLike]],
             span: tuple[float, float]) -> float:
    """The share of the plot's area its data does not get, in the ranges ``place`` sets."""
    _, values = _finite(series)
    x = 1.0 if place.t_range is None else (span[1] - span[0]) / (place.t_range[1] -
                                                                 place.t_range[0])
    y = 1.0
    if place.y_range is not None and len(values):
        lo, hi = float(values.min()), float(values.max())
        height = hi - lo if hi > lo else (abs(hi) or 1.0)
        y = min(1.0, (1.0 + 2.0 * MARGIN) * height / (place.y_range[1] - place.y_range[0]))
    return 1.0 - x * y


def _cheapest_corner(times: np.ndarray, values: np.ndarray, lo: float, hi: float, tall: float,
                     wide: float, view: tuple[float, float]
                     ) -> tuple[str, tuple[float, float]] | None:
    """The corner whose legend box needs the y range [lo, hi] widened least to be empty, and
    that range; None if the box is too tall for any."""
    if tall >= 1.0 - MARGIN:
        return None
    t0, t1 = view
    best: tuple[float, str, tuple[float, float]] | None = None
    for corner in CORNERS:
        left, top = corner.startswith("Left"), corner.endswith("Top")
        under = values[times <= t0 + wide * (t1 - t0)] if left else \
            values[times >= t1 - wide * (t1 - t0)]
        if top:  # everything under the box: hi' - tall (hi' - lo) >= max(under)
            needed = (float(under.max()) - tall * lo) / (1.0 - tall) if len(under) else hi
            y_range = (lo, max(hi, needed))
        else:
            needed = (float(under.min()) - tall * hi) / (1.0 - tall) if len(under) else lo
            y_range = (min(lo, needed), hi)
        grown = y_range[1] - y_range[0]
        if best is None or grown < best[0] * (1.0 - 1e-9):
            best = (grown, corner, y_range)
    assert best is not None
    return best[1], best[2]


def _finite(series: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[np.ndarray, np.ndarray]:
    times = [np.asarray(t, dtype=float).ravel() for t, _ in series]
    values = [np.asarray(v, dtype=float).ravel() for _, v in series]
    t = np.concatenate(times) if times else np.zeros(0)
    v = np.concatenate(values) if values else np.zeros(0)
    keep = np.isfinite(t) & np.isfinite(v)
    return t[keep], v[keep]


def _least_crossed(times: np.ndarray, values: np.ndarray, lo: float, hi: float, tall: float,
                   wide: float, view: tuple[float, float]) -> str:
    """The corner whose legend box the data crosses at the fewest points."""
    t0, t1 = view
    x = (times - t0) / (t1 - t0)
    y = (values - lo) / (hi - lo)
    counts = []
    for corner in CORNERS:
        inside_x = x <= wide if corner.startswith("Left") else x >= 1.0 - wide
        inside_y = y >= 1.0 - tall if corner.endswith("Top") else y <= tall
        counts.append(int(np.sum(inside_x & inside_y)))
    return CORNERS[int(np.argmin(counts))]
