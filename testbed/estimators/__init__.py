"""State estimators. Each is valid from construction and exposes its estimate ``x``, its
covariance ``P``, and its last innovation and that innovation's covariance.

:func:`build_estimators` makes the ones a scenario asks for, all from the same pure model
functions of :mod:`testbed.models`.
"""

from __future__ import annotations

import numpy as np

from testbed import models
from testbed.estimators.adapt import FuzzyAdaptation, SageHusaAdaptation
from testbed.estimators.base import Estimator
from testbed.estimators.common import (
    Array,
    InputNoise,
    SpeedTurnNoise,
    WheelNoise,
    process_covariance,
)
from testbed.estimators.ekf import EKF
from testbed.estimators.fuzzy import MamdaniFIS, Trapezoid
from testbed.estimators.odometry import Odometry
from testbed.estimators.ukf import UKF, SigmaPoints
from testbed.scenario import EstimatorsConfig, FuzzyConfig

__all__ = ["EKF", "UKF", "Estimator", "Odometry", "build_estimators", "fuzzy_system"]


def fuzzy_system(config: FuzzyConfig) -> MamdaniFIS:
    """The FAUKF's inference system from its scenario settings."""
    return MamdaniFIS([Trapezoid(*c) for c in config.input_sets],
                      [Trapezoid(*c) for c in config.output_sets], config.input_range,
                      np.linspace(*config.output_range, config.output_points))


def input_noise(config: EstimatorsConfig, wheel_base: float, dt: float) -> InputNoise:
    noise = config.process_noise
    if noise.model == "wheel":
        return WheelNoise(noise.wheel_k, noise.wheel_floor)
    return SpeedTurnNoise(noise.sigma_v, noise.sigma_gamma, dt, wheel_base)


def build_estimators(config: EstimatorsConfig, x0: Array, wheel_base: float,
                     dt: float) -> list[Estimator]:
    """The estimators ``config.names``, in that order, all starting from ``x0``."""
    P0 = np.diag(np.square(config.initial_sigma))
    R = np.diag([config.range_sigma**2, config.bearing_sigma**2])
    q = process_covariance(input_noise(config, wheel_base, dt), models.motion_jacobians,
                           wheel_base)
    sigma = SigmaPoints(3, config.alpha, config.beta, config.kappa)
    gate = config.gate_probability

    def ukf(name: str, adaptation: FuzzyAdaptation | SageHusaAdaptation | None) -> UKF:
        return UKF(x0, P0, R, wheel_base, models.motion, models.measure, q, sigma, gate,
                   adaptation, name=name)

    diagonal = np.diag(R)
    made: dict[str, Estimator] = {}
    for name in config.names:
        if name == "odometry":
            made[name] = Odometry(x0, P0, wheel_base, models.motion, models.motion_jacobians, q)
        elif name == "ekf":
            made[name] = EKF(x0, P0, R, wheel_base, models.motion, models.motion_jacobians,
                             models.measure, models.measure_jacobian, q, gate)
        elif name == "ukf":
            made[name] = ukf(name, None)
        elif name == "faukf":
            f = config.fuzzy
            made[name] = ukf(name, FuzzyAdaptation(fuzzy_system(f), f.window, f.dom,
                                                   diagonal * f.r_min_factor,
                                                   diagonal * f.r_max_factor))
        elif name == "aukf":
            s = config.sage_husa
            made[name] = ukf(name, SageHusaAdaptation(s.fading, diagonal * s.r_min_factor,
                                                      diagonal * s.r_max_factor))
        else:
            raise ValueError(f"unknown estimator {name!r}")
    return [made[name] for name in config.names]
