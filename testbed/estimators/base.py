"""What every estimator is and what the run gives it: the :class:`Estimator` protocol a
plug-in meets, the :class:`EstimatorSetup` it is built from, and :class:`EstimatorBase`, the
base of ours and a convenient one for a plug-in's.

The run builds each estimator through its factory, ``factory(setup)`` or
``factory(setup, params)`` (:mod:`testbed.config.registry`), with an :class:`EstimatorSetup`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from testbed import models
from testbed.config.types import DEFAULT_MAP_RESOLUTION, SigmaPointsConfig, World
from testbed.core.palette import Colour
from testbed.estimators.common import (
    Array,
    MotionJacobians,
    MotionModel,
    ProcessCovariance,
    sound_covariance,
)
from testbed.models import Measurement
from testbed.worlds.grid import OccupancyGrid, world_grid


@dataclass(frozen=True)
class EstimatorSetup:
    """Everything the run gives an estimator: the same for every estimator of a run, but for
    ``name`` and ``rng``.

    Attributes
    ----------
    name : str
        What the results call it.
    x0 : ndarray (3,)
        The starting estimate [m, m, rad]: one draw from N(start, P0), the same for every
        estimator of the run (``estimators.initial``).
    P0 : ndarray (3, 3)
        Its covariance (``estimators.initial_sigma``).
    wheel_base : float
        [m] the motion model's L, as the filters know the robot (nominal, or calibrated).
    dt : float
        [s] the control period: one predict a period.
    process_cov : callable
        ``Q(x, u, u_previous) -> (3, 3)``, the scenario's process noise model (its
        ``[estimators.process_noise]``); ``u_previous`` is the ``u`` of the predict before
        (zeros at the first), which :meth:`EstimatorBase.remember_input` keeps.
    noise : mapping
        Measurement model name -> the R (dim, dim) its sensor states (``"range_bearing"``:
        the lidar's, per landmark); a measurement carries its own R too.
    gate_probability : float or None
        The chi-square probability of each item's innovation gate; None: no gate.
    sigma_points : SigmaPointsConfig
        Van der Merwe's alpha, beta, kappa, for unscented filters.
    rng : numpy.random.Generator
        The estimator's own random stream (for sampling filters), seeded from the run's
        seed and the estimator's name: another estimator's draws never shift it.
    motion : callable
        ``motion(x, u, L)``, the midpoint motion model (:func:`testbed.models.motion`).
    motion_jacobians : callable
        ``motion_jacobians(x, u, L) -> (F, G)``, its Jacobians in x and u.
    world : World or None
        The world as the robot's map has it (its walls, boxes, poles; its ROS map if it was
        imported from one), and ``map_resolution`` [m] the cells it is rasterised into:
        :meth:`occupancy` is the grid.
    """

    name: str
    x0: Array
    P0: Array
    wheel_base: float
    dt: float
    process_cov: ProcessCovariance
    noise: Mapping[str, Array]
    gate_probability: float | None
    sigma_points: SigmaPointsConfig
    rng: np.random.Generator
    motion: MotionModel = field(default=models.motion)
    motion_jacobians: MotionJacobians = field(default=models.motion_jacobians)
    world: World | None = None
    map_resolution: float = DEFAULT_MAP_RESOLUTION

    def occupancy(self) -> OccupancyGrid:
        """The world's occupancy grid (:func:`testbed.worlds.grid.world_grid`, made once per
        world and resolution); ``occupancy().field(max_distance)`` is its likelihood field."""
        if self.world is None:
            raise ValueError("this run gave its estimators no world to make a map of")
        return world_grid(self.world, self.map_resolution)


class Estimator(Protocol):
    """A pose estimator: what a plug-in estimator must have, and what the run reads.

    It is valid from construction: its factory gets an :class:`EstimatorSetup` and returns
    it with an estimate. Each control tick the run calls :meth:`predict`; whenever a sensor
    reports, :meth:`update`; after each step it reads :attr:`x` and :attr:`P`. Every estimator
    of a run gets the identical calls, in the same order.

    Attributes
    ----------
    x : ndarray (3,)
        The pose estimate [m, m, rad], the heading wrapped to (-pi, pi]. Recorded every tick;
        the errors, the NEES and the TUM files come from it, and the robot drives on the one
        in the loop (``estimators.in_loop``), which must stay finite.
    P : ndarray (3, 3)
        Its covariance: symmetric and positive definite wherever it is finite (the NEES
        takes its inverse). A plug-in's x and P are checked after each step, and one of the
        wrong shape or kind stops the run with a one-line error naming it.

    Methods
    -------
    predict(u)
        Move the estimate by the wheel distances ``u = [ds_l, ds_r]`` [m] the encoders counted
        over the last control tick (``setup.motion`` and ``setup.motion_jacobians`` are the
        motion model; ``setup.process_cov`` is the scenario's Q).
    update(measurement)
        Correct the estimate with a :class:`~testbed.models.Measurement`: its values ``z``
        (m, dim), the ``args`` its model needs (landmark positions, anchor positions), its
        ``model`` (h, Jacobian, residual, mean) and its noise ``R``. It may have no items
        (a scan that saw nothing). Ignore a model you do not use (check
        ``measurement.model.name``): every sensor's measurements reach every estimator.

    Optional attributes and methods
    -------------------------------
    The run reads these where the estimator has them (:class:`EstimatorBase` has them all).

    innovation, innovation_cov : ndarray (k,), ndarray (k, k)
        The last update's innovation and its covariance over the items it used. The run's
        NIS (``nis_mean`` in the results) and the watchdog's judgement of divergence read
        them after every update: without them an estimator has no NIS and is never judged
        diverged.
    updates, rejected : int
        Measurement items used, and turned away by a gate, over the run (the results'
        ``updates`` and ``rejected``; the watchdog's gated share).
    R : ndarray (2, 2)
        The lidar R it uses now (an adaptive filter's own); the relocalisation's fix is
        weighted by it when it is the one in the loop.
    reset(x, P)
        Start again from ``x`` with covariance ``P``: the watchdog calls it on the in-loop
        estimator once it has found the robot again after it was lost. Without it, ``x`` and
        ``P`` are assigned. An estimator with more state than x and P (particles, a window,
        an adapted R) must define it, or that state carries on from before the fix.
    diagnostics() -> dict[str, float]
        What it wants shown after an update, by name (the FAUKF: ``dom``, ``alpha``,
        ``r_trace``): recorded as time series, summarised in the results (``final``,
        ``mean``) and in a sweep. Values that are not finite are left out.
    colour : (r, g, b)
        Its colour in the recording, 0-255; default: one handed out.
    update_scan(scan)
        Weigh a whole :class:`~testbed.models.LaserScan` (ranges, angles, each ray's pose)
        against the map (``setup.occupancy()``): called after :meth:`update` with the same
        reading's landmark observations, for an estimator that has it (AMCL).
    cloud() -> (particles, weights, beams)
        For a sampling estimator, what the recording draws after each scan: its particles
        (n, 3) (a subsample of a few hundred), their weights (n,), and the beams it weighed
        (b, 2, 2), each from the lidar to its end [m].
    associates : bool
        True if it pairs the lidar's detections with its map itself. Otherwise the run pairs
        them for it, from its ``x``, ``P`` and ``R``, as ``[estimators] association`` says
        (:mod:`testbed.estimators.association`), and its :meth:`update` gets only the paired
        ones, each naming its landmark. With it, a scan detector's measurement reaches it as
        it came: ids :data:`~testbed.models.UNIDENTIFIED` and NaN landmark positions.
    """

    x: Array
    P: Array

    def predict(self, u: Array) -> None: ...

    def update(self, measurement: Measurement) -> None: ...


class EstimatorBase:
    """The base of our estimators, and a convenient one for a plug-in's: it has every optional
    member of :class:`Estimator` (a plug-in need only define :meth:`predict` and
    :meth:`update`, and :meth:`reset` if it keeps more state than x and P)."""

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
