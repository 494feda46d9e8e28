"""State estimators, and the factories through which the registry (:mod:`testbed.config.registry`)
builds the shipped ones, exactly as it builds a plug-in's: ``factory(setup)`` or
``factory(setup, params)``.

Every filter is valid from construction and is handed the pure model functions of
:mod:`testbed.models`; see :mod:`testbed.estimators.base` for the protocol.
"""

from __future__ import annotations

import numpy as np

from testbed.config.types import AmclParams, FuzzyParams, SageHusaParams
from testbed.estimators.adapt import FuzzyAdaptation, SageHusaAdaptation
from testbed.estimators.amcl import AMCL
from testbed.estimators.base import Estimator, EstimatorBase, EstimatorSetup
from testbed.estimators.ekf import EKF
from testbed.estimators.fuzzy import MamdaniFIS, Trapezoid
from testbed.estimators.odometry import Odometry
from testbed.estimators.ukf import AUKF, FAUKF, UKF, SigmaPoints
from testbed.models import RANGE_BEARING

__all__ = ["AMCL", "AUKF", "EKF", "FAUKF", "UKF", "Estimator", "EstimatorBase", "EstimatorSetup",
           "Odometry", "amcl", "aukf", "ekf", "faukf", "fuzzy_system", "odometry", "ukf"]


def fuzzy_system(params: FuzzyParams) -> MamdaniFIS:
    """The FAUKF's inference system from its parameters."""
    return MamdaniFIS([Trapezoid(*c) for c in params.input_sets],
                      [Trapezoid(*c) for c in params.output_sets], params.input_range,
                      np.linspace(*params.output_range, params.output_points),
                      params.defuzzify)


def _sigma_points(setup: EstimatorSetup) -> SigmaPoints:
    s = setup.sigma_points
    return SigmaPoints(3, s.alpha, s.beta, s.kappa)


def odometry(setup: EstimatorSetup) -> Odometry:
    """Dead reckoning."""
    return Odometry(setup.x0, setup.P0, setup.wheel_base, setup.motion, setup.motion_jacobians,
                    setup.process_cov)


def ekf(setup: EstimatorSetup) -> EKF:
    """The extended Kalman filter."""
    return EKF(setup.x0, setup.P0, setup.wheel_base, setup.motion, setup.motion_jacobians,
               setup.process_cov, setup.gate_probability)


def ukf(setup: EstimatorSetup) -> UKF:
    """The unscented Kalman filter."""
    return UKF(setup.x0, setup.P0, setup.wheel_base, setup.motion, setup.process_cov,
               _sigma_points(setup), setup.gate_probability)


def faukf(setup: EstimatorSetup, params: FuzzyParams) -> FAUKF:
    """The UKF with the paper's fuzzy adaptation of the lidar's R."""
    R0 = setup.noise[RANGE_BEARING.name]
    adaptation = FuzzyAdaptation(fuzzy_system(params), params.window, params.dom,
                                 np.diag(R0) * params.r_min_factor,
                                 np.diag(R0) * params.r_max_factor)
    return FAUKF(setup.x0, setup.P0, setup.wheel_base, setup.motion, setup.process_cov,
                 _sigma_points(setup), setup.gate_probability, adaptation, RANGE_BEARING.name,
                 R0)


def aukf(setup: EstimatorSetup, params: SageHusaParams) -> AUKF:
    """The UKF with Sage-Husa covariance matching of the lidar's R."""
    R0 = setup.noise[RANGE_BEARING.name]
    adaptation = SageHusaAdaptation(params.fading, np.diag(R0) * params.r_min_factor,
                                    np.diag(R0) * params.r_max_factor, params.burn_in)
    return AUKF(setup.x0, setup.P0, setup.wheel_base, setup.motion, setup.process_cov,
                _sigma_points(setup), setup.gate_probability, adaptation, RANGE_BEARING.name,
                R0)


def amcl(setup: EstimatorSetup, params: AmclParams) -> AMCL:
    """Adaptive Monte Carlo localisation on the whole scan against the world's occupancy
    grid, Nav2's model by its names."""
    return AMCL(setup.x0, setup.P0, setup.wheel_base, setup.occupancy(), params, setup.rng)
