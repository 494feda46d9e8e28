"""The FAUKF's fuzzy system against scikit-fuzzy, and the adaptation of R it drives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import skfuzzy
from skfuzzy import control

from testbed import models
from testbed.config import FuzzyParams
from testbed.estimators import fuzzy_system
from testbed.estimators.fuzzy import Trapezoid
from testbed.loop.estimation import build_estimators
from testbed.scenario import find_scenario, load_scenario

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


def _adapt(r_scale: float, dom: str, seconds: float = 60.0):
    """Run an FAUKF whose R is ``r_scale`` times the true measurement noise's on a synthetic
    stream with exact odometry; returns its DOM history and tr(R) / tr(R_0)."""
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
