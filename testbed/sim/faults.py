"""A scenario's faults (``[[faults]]``, ``docs/guides/faults.md``): what each one does.

The sensors' faults are applied to what the sensors report, after their own noise was drawn,
so that a fault never shifts the sensors' random stream:
- ``lidar_blackout``: every ray of a scan begun in the window returns nothing;
- ``spurious_landmarks``: each scan begun in the window gets a Poisson number of false
  returns (``rate_hz`` a second on average), each a point in the field of view labelled
  with the id of a known landmark the scan did not see; drawn from the run's ``faults``
  stream;
- ``lidar_bias``: the ranges and bearings of the scans begun in the window are off by the
  fault's amounts;
- ``encoder_freeze``: the wheel's encoder stops counting while its wheel turns: it reports no
  motion of that wheel, and when it counts again it counts from where the wheel is.

The robot's faults are physical: ``wheel_stall`` (the motor gives no torque, the wheel rolls
freely) and ``kidnap`` (the robot is lifted and set down ``offset`` away, its wheels'
encoders never told).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Fault

Array = NDArray[np.float64]


def in_force(faults: tuple[Fault, ...], kind: str, t: float) -> list[Fault]:
    """The faults of ``kind`` in force at sim time ``t`` [s]."""
    return [fault for fault in faults if fault.kind == kind and fault.active(t)]


def frozen_wheels(faults: tuple[Fault, ...], t: float) -> tuple[bool, bool]:
    """Whether the left and the right encoder are frozen at ``t``."""
    frozen = {fault.wheel for fault in in_force(faults, "encoder_freeze", t)}
    return 0 in frozen, 1 in frozen


def stalled_wheels(faults: tuple[Fault, ...], t: float) -> tuple[bool, bool]:
    """Whether the left and the right motor give no torque at ``t``."""
    stalled = {fault.wheel for fault in in_force(faults, "wheel_stall", t)}
    return 0 in stalled, 1 in stalled


def lidar_bias(faults: tuple[Fault, ...], t: float) -> tuple[float, float]:
    """The range [m] and bearing [rad] bias in force at ``t`` (the sum of the faults')."""
    biased = in_force(faults, "lidar_bias", t)
    return (sum(f.range_bias for f in biased), sum(f.bearing_bias for f in biased))


def spurious_returns(rng: np.random.Generator, rate_hz: float, scan_period: float,
                     fov: float, max_range: float, ids: NDArray[np.int64],
                     seen: NDArray[np.int64]) -> tuple[NDArray[np.int64], Array, Array]:
    """False returns for one scan: how many is a Poisson draw of mean ``rate_hz *
    scan_period``; each has a range uniform in (0.05 max_range, max_range), a bearing
    uniform in the field of view, and the id of a known landmark (``ids``) this scan did not
    see (``seen``): a wrong id, not a second sighting of a true one. Returns (ids, ranges,
    bearings). Every draw comes from ``rng``, the same number whatever the scan saw."""
    count = int(rng.poisson(rate_hz * scan_period))
    ranges = rng.uniform(0.05 * max_range, max_range, count)
    bearings = rng.uniform(-fov / 2, fov / 2, count)
    picks = rng.random(count)
    unseen = np.setdiff1d(ids, seen)
    if len(unseen) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    chosen = unseen[np.minimum((picks * len(unseen)).astype(np.int64), len(unseen) - 1)]
    return chosen.astype(np.int64), ranges, bearings


def kidnapped_pose(pose: tuple[float, float, float],
                   offset: tuple[float, float, float]) -> tuple[float, float, float]:
    """Where a kidnap sets the robot down: its pose ``[x, y, theta]`` moved by ``offset``
    (dx, dy in the world frame [m], dheading [rad]), the heading wrapped."""
    x, y, heading = pose
    dx, dy, dheading = offset
    turned = math.atan2(math.sin(heading + dheading), math.cos(heading + dheading))
    return x + dx, y + dy, turned
