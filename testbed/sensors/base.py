"""What a sensor is and gives: the :class:`Sensor` protocol a plug-in meets, the
:class:`SensorSetup` it is built from, and the :class:`Reading` it hands the loop.

The sensing stage reads every sensor of the run at its own rate. A reading carries wheel
distances for the estimators' predict (the encoders), or a
:class:`~testbed.models.Measurement` for their update (the lidar, a plug-in's), and whatever
the sensor saw, for the recording. Every estimator gets every measurement; a measurement
carries its model (h, its Jacobian, residual and mean), so a new sensor needs no change to any
estimator. The robot's own sensors, the wheel encoders and the lidar, are in every run; a
scenario adds others with ``[[sensors]]`` (a registered name, or ``class = "module:Class"``),
built through :data:`testbed.config.registry.SENSORS` exactly as ours are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Scenario
from testbed.models import LaserScan, Measurement
from testbed.sim.robot import Robot
from testbed.sim.scene import SceneBodies


@dataclass(frozen=True)
class Reading:
    """What one sensor gave at one tick.

    Attributes
    ----------
    sensor : str
        The sensor's name (the run's readings are kept by it).
    t : float
        [s] sim time the reading describes (a measurement's own ``t``).
    odometry : ndarray (2,) or None
        [m] ``ds_l, ds_r`` since the last read: the estimators' predict (the encoders').
    measurement : Measurement or None
        For the estimators' update.
    raw : any
        What the sensor saw, for the recording (the lidar's scan); None if nothing.
    scan : LaserScan or None
        The whole scan, for the estimators that weigh scans against the map (an
        ``update_scan`` method: AMCL), after the measurement's update; None if none.
    """

    sensor: str
    t: float
    odometry: NDArray[np.float64] | None = None
    measurement: Measurement | None = None
    raw: Any = None
    scan: LaserScan | None = None


@dataclass(frozen=True)
class SensorSetup:
    """What the run gives a sensor's factory: the simulation it reads, and its own streams.

    Attributes
    ----------
    name : str
        What the run calls it (its readings' ``sensor``; ``[[sensors]] name``).
    client : int
        The PyBullet client id of the run's simulation: pass it on every PyBullet call.
    robot : Robot
        The simulated robot: ``robot.body`` (its PyBullet body), ``robot.pose()`` (its true
        pose [m, m, rad]: a sensor may read the truth, since it is the sensor that measures
        it), ``robot.nominal`` (its geometry as its software knows it).
    scene : SceneBodies
        The world's PyBullet bodies (obstacles, landmark poles).
    scenario : Scenario
        The whole scenario: its world (``scenario.world``, the map), rates
        (``scenario.rates.control_hz``), faults, and the estimators' settings.
    seed : int
        The run's seed.
    rng : numpy.random.Generator
        The sensor's own random stream, seeded from the run's seed and its name: another
        sensor's or estimator's draws never shift it.
    """

    name: str
    client: int
    robot: Robot
    scene: SceneBodies
    scenario: Scenario
    seed: int
    rng: np.random.Generator


class Sensor(Protocol):
    """A sensor of the loop: what a plug-in sensor must have.

    Its factory, ``factory(setup)`` or ``factory(setup, params)``, gets a
    :class:`SensorSetup`; the run then calls :meth:`read` every :attr:`period` control ticks,
    from tick 0, before the estimators' step of that tick.

    Attributes
    ----------
    name : str
        What its readings are called (``setup.name``).
    period : int
        Control ticks between reads (1: every tick, 50 Hz by default). A sensor with a rate
        of its own that does not divide the control rate reads every tick and delivers when
        due.
    noise : mapping
        Measurement model name -> the R (dim, dim) it tells the estimators it has: they get
        every sensor's in ``EstimatorSetup.noise`` when they are built. Empty for a sensor
        that gives no measurement (the encoders).

    Methods
    -------
    read(t) -> Reading or None
        Read the sensor at sim time ``t`` [s]. Return a :class:`Reading` whose
        ``measurement`` holds the values (``z``, (m, dim)), the ``args`` the model needs (for
        a range to an anchor: the anchor's position), the :class:`MeasurementModel`, ``R``
        and the ids of the items; or None when there is nothing to deliver this tick.
    """

    name: str
    period: int

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]: ...

    def read(self, t: float) -> Reading | None: ...
