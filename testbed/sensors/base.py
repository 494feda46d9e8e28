"""Sensors: each one a module here, read by the sensing stage at its own rate.

A sensor has a ``name``, a ``period`` (it reads every ``period`` control ticks, from tick 0)
and ``read(t) -> Reading | None`` (None: nothing to deliver at this tick, as a lidar whose
observations arrive late). A reading carries wheel distances for the estimators' predict
(the encoders), or a :class:`~testbed.models.Measurement` for their update (the lidar), and
whatever the sensor saw for the recording. Adding a sensor takes its module here (reading the
physics and stating its measurement model and R), its configuration type
(:mod:`testbed.config.types`), its table in the scenario loader, and one line in
:func:`testbed.loop.sensing.sensors_for`: no estimator changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from testbed.models import Measurement


@dataclass(frozen=True)
class Reading:
    """What one sensor gave at one tick."""

    sensor: str
    t: float  # [s] sim time
    odometry: NDArray[np.float64] | None = None  # (2,) [m] ds_l, ds_r since the last read
    measurement: Measurement | None = None  # for the estimators' update
    raw: Any = None  # what the sensor saw (a lidar scan), for the recording


class Sensor(Protocol):
    name: str
    period: int  # control ticks between reads

    @property
    def noise(self) -> dict[str, NDArray[np.float64]]:
        """The measurement models it reports, by name, with the R the filters are told."""
        ...

    def read(self, t: float) -> Reading | None:
        """Read the sensor now, at sim time ``t`` [s]."""
        ...
