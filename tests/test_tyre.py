"""The brush tyre model and its implicit solve (testbed/sim/tyre.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from testbed.config.types import Tyre
from testbed.experiments.slip import launch, on_uniform_floor
from testbed.scenario.loading import load_scenario
from testbed.sim.tyre import brush_force, implicit_force, newton_root, slip_of_force

TYRE = Tyre()
LOAD = 1.2  # [N] about one wheel's share of this robot's weight


def test_the_brush_is_linear_at_small_slip_and_bends_into_the_friction_limit():
    for mu in (0.8, 0.4, 0.2):
        fx, fy = brush_force(1e-6, 0.0, mu, LOAD, TYRE)
        assert fx == pytest.approx(-TYRE.longitudinal * LOAD * 1e-6, rel=1e-4) and fy == 0.0
        slips = np.linspace(0.0, 0.5, 5001)
        force = np.array([-brush_force(s, 0.0, mu, LOAD, TYRE)[0] for s in slips])
        assert np.all(np.diff(force) >= -1e-15)  # never less force for more slip
        assert force.max() == pytest.approx(mu * LOAD)
        assert np.all(force <= mu * LOAD + 1e-15)
        # no cliff: the force's steps shrink smoothly to nothing at the limit
        assert np.max(np.abs(np.diff(force, 2))) < 1e-3 * mu * LOAD


def test_combined_slip_shares_one_friction_limit():
    fx, fy = brush_force(0.5, 0.5, 0.4, LOAD, TYRE)  # deep in sliding, both ways
    assert math.hypot(fx, fy) == pytest.approx(0.4 * LOAD)
    assert fx < 0 and fy < 0


@pytest.mark.parametrize("share", [0.0, 0.1, 0.5, 0.9, 0.99])
def test_the_analytic_slip_curve_inverts_the_brush(share):
    for mu in (0.8, 0.2):
        slip = slip_of_force(share, TYRE.longitudinal, mu)
        assert -brush_force(slip, 0.0, mu, LOAD, TYRE)[0] == pytest.approx(share * mu * LOAD,
                                                                           abs=1e-12)
    with pytest.raises(ValueError):
        slip_of_force(1.0, TYRE.longitudinal, 0.4)


def _settle(implicit: bool, dt: float, steps: int = 50) -> np.ndarray:
    """A contact of inverse mass 133 /kg (this robot's wheel) slipping at 0.1 m/s, nothing
    else acting: its slip velocity over the steps."""
    w, v, speed = 133.0, 0.1, 0.5
    history = [v]
    for _ in range(steps):
        if implicit:
            force, _ = implicit_force((v, 0.0), speed, 0.8, LOAD, (w, w), dt, TYRE)
        else:
            force, _ = brush_force(v / speed, 0.0, 0.8, LOAD, TYRE)
        v = v + dt * w * force
        history.append(v)
    return np.array(history)


def test_solved_implicitly_the_stiff_tyre_is_stable_at_250_hz_where_explicitly_it_is_not():
    implicit = _settle(True, 1 / 250)
    assert np.all(implicit >= 0.0) and np.all(np.diff(implicit) <= 0.0)  # it decays, never
    assert implicit[-1] < 1e-6  # overshooting
    explicit = _settle(False, 1 / 250)
    assert np.any(explicit < 0.0)  # the same force applied explicitly overshoots


def test_the_implicit_force_is_the_brush_s_at_the_slip_it_leaves():
    w, dt, speed = (133.0, 40.0), 1 / 250, 0.3
    for v in ((0.002, 0.0), (0.05, -0.01), (1.0, 0.3)):
        fx, fy = implicit_force(v, speed, 0.4, LOAD, w, dt, TYRE, iterations=50)
        after = (v[0] + dt * w[0] * fx, v[1] + dt * w[1] * fy)
        gx, gy = brush_force(after[0] / speed, after[1] / speed, 0.4, LOAD, TYRE)
        assert (fx, fy) == pytest.approx((gx, gy), abs=1e-9)


def _tread_cases():
    rng = np.random.default_rng(4)
    cases = [([(0.0, 0.0), (0.0, 0.0)], 0.3), ([(0.002, 0.0)], 0.3),
             ([(1.0, 0.3), (1.0, 0.31)], 0.2), ([(1e-12, -3e-13)], 0.3)]
    cases += [([tuple(p) for p in rng.normal(0, s, (k, 2))], float(rng.uniform(0.01, 1.0)))
              for s in (1e-4, 1e-2, 1.0) for k in (1, 2, 4)]
    return cases


def test_each_tread_point_s_force_is_the_brush_s_at_the_slip_the_step_leaves():
    # the solve writes the brush out with its derivative, for speed: its forces are
    # brush_force's at the slips they leave at the end of the step, through every branch (no
    # slip, the linear end, the sliding limit)
    from testbed.sim.tyre import implicit_tread_forces

    w, dt = (133.0, 40.0), 1 / 250
    for slips, speed in _tread_cases():
        load = LOAD / len(slips)
        fast = implicit_tread_forces(slips, [(0.0, 0.0)] * len(slips), speed, 0.4, load, w,
                                     dt, TYRE)
        speed = max(abs(speed), TYRE.rolling_floor_m_s)
        total_x, total_y = sum(f[0] for f in fast), sum(f[1] for f in fast)
        left = [(vx + dt * w[0] * total_x, vy + dt * w[1] * total_y) for vx, vy in slips]
        brush = [brush_force(lx / speed, ly / speed, 0.4, load, TYRE) for lx, ly in left]
        np.testing.assert_allclose(fast, brush, rtol=0, atol=1e-9 * 0.4 * load)


def test_newton_stops_at_the_root_and_halves_a_step_that_overshoots():
    calls = []

    def cubic(x, y):  # x^3 - 8 = 0 and y = 2 x: Newton from far overshoots at first
        calls.append((x, y))
        return x**3 - 8.0, y - 2.0 * x, 3.0 * x * x, 0.0, -2.0, 1.0

    x, y = newton_root(cubic, [(0.1, 0.0)], 1e-12, 60)
    assert x == pytest.approx(2.0, abs=1e-12) and y == pytest.approx(4.0, abs=1e-12)
    assert len(calls) < 60
    # a singular Jacobian stops it where it is
    assert newton_root(lambda x, y: (1.0, 1.0, 0.0, 0.0, 0.0, 0.0), [(3.0, 4.0)], 1e-12, 5) == (
        3.0, 4.0)
    # of two starts, it goes from the one with the smaller residual
    assert newton_root(lambda x, y: (x - 1.0, y, 1.0, 0.0, 0.0, 1.0), [(9.0, 0.0), (1.0, 0.0)],
                       1e-12, 0) == (1.0, 0.0)


LAUNCH = Path(__file__).parent / "data" / "launch.toml"


@pytest.fixture(scope="module")
def launch_scenario():
    return load_scenario(LAUNCH)


@pytest.mark.parametrize(("mu", "accelerations"), [(0.8, (2.0, 4.5)), (0.2, (0.5, 1.4))])
def test_a_launch_s_slip_follows_the_brush_curve_up_to_near_the_limit(launch_scenario, mu,
                                                                      accelerations):
    scenario = on_uniform_floor(launch_scenario, mu)
    shares = []
    for accel in accelerations:
        measured = launch(scenario, accel)
        model = slip_of_force(measured.share_of_limit, TYRE.longitudinal, measured.friction)
        assert measured.slip_ratio == pytest.approx(model, rel=0.1), accel
        shares.append(measured.share_of_limit)
    assert shares[-1] > 0.8  # near the limit (the rear caster takes load as the robot speeds up)


def test_the_same_launch_slips_more_on_a_slipperier_floor_and_slides_past_its_limit(
        launch_scenario):
    slips = [launch(on_uniform_floor(launch_scenario, mu), 2.0).slip_ratio
             for mu in (0.8, 0.4, 0.2)]
    assert slips[0] < slips[1] < slips[2]
    assert slips[1] < 0.05 < 0.2 < slips[2]  # 2 m/s^2 is 70% of mu 0.4's limit, past mu 0.2's


def test_a_launch_s_slip_is_the_same_at_twice_the_physics_rate(launch_scenario):
    scenario = on_uniform_floor(launch_scenario, 0.4)
    doubled = dataclasses.replace(scenario, rates=dataclasses.replace(
        scenario.rates, physics_hz=2 * scenario.rates.physics_hz))
    for accel in (1.0, 2.5):
        assert launch(doubled, accel).slip_ratio == pytest.approx(
            launch(scenario, accel).slip_ratio, rel=0.05)
