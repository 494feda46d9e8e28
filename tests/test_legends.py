"""A plot's legend covers none of its data: where :mod:`testbed.outputs.legends` puts it, and
the run's recording's plots (:func:`testbed.outputs.recording.plot_legends`)."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.outputs.legends import (
    LEGEND_CHAR_PX,
    LEGEND_MARKER_PX,
    LEGEND_PADDING_PX,
    LEGEND_ROW_PX,
    PLOT_HEIGHT_PX,
    PLOT_WIDTH_PX,
    LegendPlace,
    place_legend,
)


def covered(series, labels, place: LegendPlace, span) -> int:
    """How many data points lie inside the legend's box, in the plot ``place`` makes."""
    t = np.concatenate([np.asarray(s[0], dtype=float) for s in series])
    v = np.concatenate([np.asarray(s[1], dtype=float) for s in series])
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    t0, t1 = place.t_range or span
    lo, hi = place.y_range or (v.min(), v.max())
    x, y = (t - t0) / (t1 - t0), (v - lo) / (hi - lo)
    tall = (len(labels) * LEGEND_ROW_PX + LEGEND_PADDING_PX) / PLOT_HEIGHT_PX
    wide = (LEGEND_MARKER_PX + LEGEND_CHAR_PX * max(map(len, labels))) / PLOT_WIDTH_PX
    in_x = x <= wide if place.corner.startswith("Left") else x >= 1 - wide
    in_y = y >= 1 - tall if place.corner.endswith("Top") else y <= tall
    return int(np.sum(in_x & in_y))


T = np.linspace(0.0, 20.0, 1001)


def test_a_series_that_climbs_early_gets_its_legend_on_the_right():
    series = [(T, np.exp(-((T - 3.0) ** 2)))]  # a bump at 3 s, flat after
    place = place_legend(series, ["odometry"], (0.0, 20.0))
    assert place.corner.startswith("Right") and place.t_range is None
    assert covered(series, ["odometry"], place, (0.0, 20.0)) == 0
    # the y range is the data's own, with a margin: nothing was squashed
    assert place.y_range == pytest.approx((-0.04, 1.04), abs=1e-6)


def test_a_legend_goes_past_the_data_when_no_corner_is_free():
    labels = ["a", "b", "c", "d", "e"]
    series = [(T, np.sin(T * k) + 0.1 * k) for k in range(5)]  # the whole plot busy
    place = place_legend(series, labels, (0.0, 20.0))
    assert place.corner == "RightTop" and place.t_range is not None
    assert place.t_range[0] == 0.0 and place.t_range[1] > 20.0
    assert covered(series, labels, place, (0.0, 20.0)) == 0


def test_a_shared_time_axis_puts_a_legend_that_fits_in_the_strip_past_the_data():
    series = [(T, np.sin(T))]
    place = place_legend(series, ["ekf"], (0.0, 20.0), view_end=30.0)
    assert place == LegendPlace("RightTop", place.y_range, (0.0, 30.0))
    assert covered(series, ["ekf"], place, (0.0, 20.0)) == 0


def test_a_legend_too_wide_for_the_strip_takes_the_corner_that_costs_least():
    series = [(T, T)]  # rises: the bottom right is busy, the top left free
    labels = ["a rather long series name"]
    place = place_legend(series, labels, (0.0, 20.0), view_end=21.0)
    assert place.corner == "LeftTop" and place.t_range == (0.0, 21.0)
    assert covered(series, labels, place, (0.0, 20.0)) == 0


@pytest.mark.parametrize("values", [np.full(1001, np.nan), np.zeros(0)])
def test_no_data_leaves_the_plot_alone(values):
    times = T[:len(values)]
    assert place_legend([(times, values)], ["x"], (0.0, 20.0)) == LegendPlace("LeftTop")


def test_nan_and_constant_series_still_get_a_free_corner():
    values = np.where(T < 10, np.nan, 2.0)  # constant, and half missing
    place = place_legend([(T, values)], ["x"], (0.0, 20.0))
    assert place.y_range is not None and place.y_range[0] < 2.0 < place.y_range[1]
    assert covered([(T, values)], ["x"], place, (0.0, 20.0)) == 0


def test_many_random_plots_never_have_data_under_their_legend():
    rng = np.random.default_rng(7)
    placed = 0
    for _ in range(200):
        n = int(rng.integers(1, 6))
        labels = [f"s{i}" * int(rng.integers(1, 8)) for i in range(n)]
        series = [(T, np.cumsum(rng.normal(size=T.size)) * rng.uniform(0.01, 10.0))
                  for _ in range(n)]
        view_end = None if rng.random() < 0.5 else float(rng.uniform(20.0, 40.0))
        place = place_legend(series, labels, (0.0, 20.0), view_end)
        if place.y_range is None and place.t_range is None:
            continue  # no room anywhere: the least covered corner, nothing to assert
        assert covered(series, labels, place, (0.0, 20.0)) == 0, (labels, view_end, place)
        placed += 1
    assert placed >= 190  # only a legend taller than the plot finds no room


def test_the_run_s_plots_share_one_time_axis_and_no_legend_covers_data():
    from testbed.loop.run import run_scenario
    from testbed.outputs.recording import plot_legends
    from testbed.scenario.loading import load_scenario

    from .conftest import DATA

    result = run_scenario(load_scenario(DATA / "short.toml"))
    places = plot_legends(result)
    assert {"errors/position", "wheels", "encoders", "diagnostics/r_trace"} <= set(places)
    ends = {place.t_range for place in places.values() if place.t_range is not None}
    assert len(ends) <= 1  # one time axis for every plot
    span = (float(result.times[0]), float(result.times[-1]))
    t = result.times
    errors = [(t, np.hypot(*(result.estimates[name][:, :2] - result.truth[:, :2]).T))
              for name in result.estimates]
    assert covered(errors, list(result.estimates), places["errors/position"], span) == 0
    wheels = [(t, result.wheel_commands[:, 0]), (t, result.wheel_speeds[:, 0]),
              (t, result.wheel_commands[:, 1]), (t, result.wheel_speeds[:, 1])]
    assert covered(wheels, ["right commanded"] * 4, places["wheels"], span) == 0
