"""What every estimator is and what the run gives it: the protocol a plug-in meets.

An estimator keeps a pose estimate ``x`` (3,) [m, m, rad] with covariance ``P`` (3, 3), valid
from construction. Each control tick the run calls ``predict(u)`` with the wheel distances
``u = [ds_l, ds_r]`` [m] rolled since the tick before; whenever a sensor reports, it calls
``update(measurement)`` with a :class:`~testbed.models.Measurement` (values, their model, their
noise R). ``diagnostics()`` reports whatever the estimator wants to show after an update (the
FAUKF: its degree of match, alpha and tr(R)); the recording, the results and the sweep show
every key. ``updates`` and ``rejected`` count the measurement items used and gated out.

The run builds each estimator through its factory, ``factory(setup)`` or
``factory(setup, params)`` (:mod:`testbed.config.registry`), with an :class:`EstimatorSetup`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from testbed import models
from testbed.config.types import SigmaPointsConfig
from testbed.core.palette import Colour
from testbed.estimators.common import (
    Array,
    MotionJacobians,
    MotionModel,
    ProcessCovariance,
    sound_covariance,
)
from testbed.models import Measurement


@dataclass(frozen=True)
class EstimatorSetup:
    """Everything the run gives an estimator: the same for every estimator of a run, but for
    ``name`` and ``rng``."""

    name: str  # what the results call it
    x0: Array  # (3,) the starting estimate [m, m, rad]
    P0: Array  # (3, 3) its covariance
    wheel_base: float  # [m] as the filters know the robot (nominal)
    dt: float  # [s] the control period: one predict per period
    process_cov: ProcessCovariance  # Q(x, u, u_previous) (3, 3): the scenario's process noise
    # model; u_previous is the u of the predict before (zeros at the first)
    noise: Mapping[str, Array]  # measurement model name -> R (dim, dim) the sensors state
    gate_probability: float | None  # per-item chi-square gate; None: no gate
    sigma_points: SigmaPointsConfig  # for unscented filters
    rng: np.random.Generator  # the estimator's own random stream (for sampling filters)
    motion: MotionModel = field(default=models.motion)  # the midpoint model, METHOD.md eq. 10
    motion_jacobians: MotionJacobians = field(default=models.motion_jacobians)


class Estimator:
    """The base of our estimators, and a convenient one for a plug-in's (which need only have
    ``x``, ``P``, ``predict`` and ``update``; the rest has defaults here)."""

    colour: Colour | None = None  # in the recording; None: one is handed out

    def __init__(self, x0: Array, P0: Array) -> None:
        self.x = np.array(x0, dtype=float)
        self.P = sound_covariance(np.array(P0, dtype=float))
        if self.x.shape != (3,) or self.P.shape != (3, 3):
            raise ValueError("x0 must have shape (3,) and P0 (3, 3)")
        self.innovation = np.zeros(0)
        self.innovation_cov = np.zeros((0, 0))
        self.updates = 0
        self.rejected = 0
        self.u_previous = np.zeros(2)  # the wheel distances of the last predict (for Q)

    def remember_input(self, u: Array) -> None:
        """Keep ``u`` as the input of the last predict: the process noise of the next one
        grows with the change from it."""
        self.u_previous = np.array(u, dtype=float)

    def reset(self, x: Array, P: Array) -> None:
        """Start again from the estimate ``x`` with covariance ``P`` (the run's watchdog sets
        the in-loop estimator so once it has found the robot again)."""
        self.x = np.array(x, dtype=float)
        self.P = sound_covariance(np.array(P, dtype=float))
        self.innovation = np.zeros(0)
        self.innovation_cov = np.zeros((0, 0))

    def predict(self, u: Array) -> None:
        raise NotImplementedError

    def update(self, measurement: Measurement) -> None:
        raise NotImplementedError

    def diagnostics(self) -> dict[str, float]:
        """Quantities worth watching, by name, after the latest update (none here)."""
        return {}
