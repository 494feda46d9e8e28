"""The FAUKF's fuzzy system against scikit-fuzzy, and the adaptation of R it drives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import skfuzzy
from skfuzzy import control

from testbed import models
from testbed.config.types import FuzzyParams
from testbed.estimators import fuzzy_system
from testbed.estimators.fuzzy import MamdaniFIS, Trapezoid
from testbed.loop.estimation import build_estimators
from testbed.scenario.loading import find_scenario, load_scenario

from .test_estimators import DT, LANDMARKS, L, landmark_measurement

PAPER = load_scenario(find_scenario("paper"))
FUZZY = next(spec.params for spec in PAPER.estimators.run if spec.name == "faukf")


def _skfuzzy_system(input_step: float):
    lo, hi = FUZZY.input_range
    dom = control.Antecedent(np.round(np.arange(lo, hi + input_step / 2, input_step), 12), "dom")
    alpha = control.Consequent(np.linspace(*FUZZY.output_range, FUZZY.output_points), "alpha",
                               defuzzify_method="centroid")
    names_in, names_out = ("S", "MS", "ZE", "MB", "B"), ("RL", "R", "M", "I", "IL")
    for name, corners in zip(names_in, FUZZY.input_sets, strict=True):
        dom[name] = skfuzzy.trapmf(dom.universe, list(corners))
    for name, corners in zip(names_out, FUZZY.output_sets, strict=True):
        alpha[name] = skfuzzy.trapmf(alpha.universe, list(corners))
    rules = [control.Rule(dom[i], alpha[o]) for i, o in zip(names_in, names_out, strict=True)]
    return control.ControlSystemSimulation(control.ControlSystem(rules), cache=False)


# scikit-fuzzy 0.5 calls np.maximum with an output as third positional argument
@pytest.mark.filterwarnings("ignore:Passing more than 2 positional arguments:DeprecationWarning")
@pytest.mark.slow
def test_fuzzy_system_agrees_with_scikit_fuzzy_on_a_dense_grid():
    ours = fuzzy_system(FUZZY)
    theirs = _skfuzzy_system(0.01)
    values = np.concatenate([np.linspace(0.0, 4.0, 397), [0.6, 1.0, 1.6, 2.5, 3.999, 4.0]])
    worst = 0.0
    for value in values:
        theirs.input["dom"] = float(value)
        theirs.compute()
        worst = max(worst, abs(ours(float(value)) - theirs.output["alpha"]))
    assert worst < 1e-9


def _centroid_over_every_sample(fis: MamdaniFIS, value: float) -> float:
    """The centroid as the sampled definition states it, over the whole universe: every sample
    and every point where a sampled set crosses its clip level, the largest clipped set at
    each, joined by straight lines and integrated exactly."""
    cuts = fis.memberships(value)
    active = np.flatnonzero(cuts > 0.0)
    if active.size == 0:
        return 0.0
    universe = fis.universe
    samples = np.stack([s(universe) for s in fis.output_sets])[active]
    level = cuts[active][:, None]
    y0, y1 = samples[:, :-1], samples[:, 1:]
    rows, cols = np.nonzero((y0 >= level) != (y1 >= level))
    x0, x1 = universe[:-1][cols], universe[1:][cols]
    a, b = y0[rows, cols], y1[rows, cols]
    xs = np.sort(np.concatenate([universe, x0 + (level[rows, 0] - a) * (x1 - x0) / (b - a)]))
    mf = np.max([np.minimum(cut, np.interp(xs, universe, row))
                 for cut, row in zip(cuts[active], samples, strict=True)], axis=0)
    dx, m0, m1 = np.diff(xs), mf[:-1], mf[1:]
    total = float(dx @ (m0 + m1)) / 2.0
    if total <= 0.0:
        return 0.0
    return float(dx @ (xs[:-1] * (2 * m0 + m1) + xs[1:] * (m0 + 2 * m1))) / 6.0 / total


def test_the_centroid_is_the_integral_over_every_sample():
    ours = fuzzy_system(FUZZY)
    for value in np.concatenate([np.linspace(-0.5, 4.5, 1001), [0.3, 0.6, 1.0, 1.6, 2.5]]):
        assert ours(float(value)) == pytest.approx(_centroid_over_every_sample(ours, value),
                                                   abs=1e-12)
    # random systems: corners between the samples, sets that overlap by three, coarse and fine
    # universes, sets that reach beyond the universe
    rng = np.random.default_rng(5)
    for _ in range(200):
        k = int(rng.integers(2, 6))
        fis = MamdaniFIS([Trapezoid(*np.sort(rng.uniform(0, 4, 4))) for _ in range(k)],
                         [Trapezoid(*np.sort(rng.uniform(-0.7, 0.7, 4))) for _ in range(k)],
                         (0.0, 4.0), np.linspace(-0.6, 0.6, int(rng.integers(3, 400))))
        for value in rng.uniform(-0.5, 4.5, 20):
            assert fis(float(value)) == pytest.approx(_centroid_over_every_sample(fis, value),
                                                      abs=1e-12)


def test_fuzzy_system_shape():
    fis = fuzzy_system(FUZZY)
    assert fis(1.0) == pytest.approx(0.0, abs=1e-12)  # matched: maintain R
    assert fis(0.1) < -0.4 and fis(3.5) > 0.4  # far off: large changes
    outputs = [fis(v) for v in np.linspace(0, 4, 81)]
    assert np.all(np.diff(outputs) >= -1e-12)  # more mismatch, never less correction
    lo, hi = FUZZY.output_range
    assert lo <= min(outputs) and max(outputs) <= hi


def test_the_paper_scenario_uses_the_documented_fuzzy_defaults():
    assert FuzzyParams() == FUZZY
    assert FUZZY.window == 20 and FUZZY.dom == "trace"
    assert FUZZY.ZE == (0.6, 1.0, 1.0, 1.6) and FUZZY.output_range == (-0.6, 0.6)


def test_trapezoid_corners_and_shoulders():
    t = Trapezoid.triangle(0.0, 1.0, 3.0)
    np.testing.assert_allclose(t(np.array([-1, 0, 0.5, 1, 2, 3, 4])), [0, 0, 0.5, 1, 0.5, 0, 0])
    shoulder = Trapezoid(1.0, 2.0, 4.0, 4.0)
    np.testing.assert_allclose(shoulder(np.array([0.5, 1.5, 3.0, 4.0])), [0, 0.5, 1, 1])
    with pytest.raises(ValueError):
        Trapezoid(1.0, 0.5, 2.0, 3.0)


def _adapt(r_scale, dom: str, seconds: float = 60.0, final_r: list | None = None):
    """Run an FAUKF whose R is ``r_scale`` (a number, or one per component) times the true
    measurement noise's on a synthetic stream with exact odometry; returns its DOM history and
    tr(R) / tr(R_0) (and appends its last R's diagonal over R_0's to ``final_r``)."""
    sigma_r, sigma_b = 0.03, math.radians(0.5)
    spec = next(spec for spec in PAPER.estimators.run if spec.name == "faukf")
    config = dataclasses.replace(
        PAPER.estimators, in_loop="faukf",
        run=(dataclasses.replace(spec, params=dataclasses.replace(FUZZY, dom=dom)),))
    R = np.diag([sigma_r**2, sigma_b**2]) * r_scale  # what the filter is told
    x = np.array([0.0, 0.0, 0.0])
    faukf = build_estimators(config, x, L, DT, {models.RANGE_BEARING.name: R}, 0,
                             PAPER.path)["faukf"]
    trace0 = np.trace(faukf.R)
    rng = np.random.default_rng(11)
    doms, traces = [], []
    u = np.array([0.01 - 0.25 * L / 2 * DT, 0.01 + 0.25 * L / 2 * DT])
    for k in range(int(seconds / DT)):
        x = models.motion(x, u, L)
        faukf.predict(u)
        if k % 10 == 0:
            near = np.argsort(np.linalg.norm(LANDMARKS - x[:2], axis=1))[:2]
            z = models.measure(x, LANDMARKS[near])
            z += rng.normal(0, [sigma_r, sigma_b], z.shape)
            faukf.update(landmark_measurement(z, LANDMARKS[near], R))
            doms.append(faukf.adaptation.dom)
            traces.append(np.trace(faukf.R) / trace0)
    if final_r is not None:
        final_r.append(np.diag(faukf.R) / np.diag(R))
    return np.array(doms), np.array(traces)


@pytest.mark.parametrize("dom", ["trace", "nis"])
def test_fuzzy_adaptation_moves_r_towards_the_truth(dom):
    # R thirty times too small: the innovations are far larger than the filter expects, DOM
    # rises above 1 and R grows to within a factor of two of the truth (inside the clamps)
    doms, traces = _adapt(1 / 30, dom)
    assert np.nanmax(doms[:40]) > 1.6
    assert 15.0 < traces[-1] < 60.0
    # R thirty times too large: DOM falls and R shrinks
    doms, traces = _adapt(30.0, dom)
    assert np.nanmin(doms[:40]) < 0.3
    assert 1 / 60 < traces[-1] < 1 / 15
    # R right: it stays near where it started
    doms, traces = _adapt(1.0, dom)
    assert 0.5 < np.nanmedian(doms) < 1.5
    assert traces.min() > 0.5 and traces.max() < 2.0


def test_the_per_axis_variant_scales_range_and_bearing_apart_where_the_scalar_law_cannot():
    # the range variance the filter is told is 30 times too small, the bearing's is right
    per_axis, trace = [], []
    _adapt(np.array([1 / 30, 1.0]), "per_axis", final_r=per_axis)
    _adapt(np.array([1 / 30, 1.0]), "trace", final_r=trace)
    assert 15.0 < per_axis[0][0] < 60.0  # the range variance grows to near the truth
    assert 0.5 < per_axis[0][1] < 2.0  # and the bearing's stays where it was right
    # the paper's scalar law grows both alike: the bearing variance ends far too large
    assert trace[0][0] / trace[0][1] == pytest.approx(1.0)
    assert trace[0][1] > 5.0


def test_the_weighted_average_defuzzification_is_the_paper_s_eq_37():
    fis = fuzzy_system(dataclasses.replace(FUZZY, defuzzify="weighted_average"))
    # DOM 0.8 is half in MS (rule to R, peak -0.3) and half in ZE (to M, peak 0)
    np.testing.assert_allclose(fis.memberships(0.8), [0.0, 0.5, 0.5, 0.0, 0.0], atol=1e-12)
    assert fis(0.8) == pytest.approx((0.5 * -0.3 + 0.5 * 0.0) / 1.0)
    assert fis(1.0) == pytest.approx(0.0)  # all in ZE
    assert fis(4.0) == pytest.approx(0.6)  # all in B, to IL whose peak is 0.6
    # DOM 0.7: three quarters in MS, a quarter in ZE; here the centroid differs
    assert fis(0.7) == pytest.approx(0.75 * -0.3 + 0.25 * 0.0)
    assert abs(fuzzy_system(FUZZY)(0.7) - fis(0.7)) > 0.01
