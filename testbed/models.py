"""Motion and measurement models of the differential-drive robot: pure, typed functions.

States are ``x = [x, y, theta]`` [m, m, rad]; odometry inputs ``u = [ds_l, ds_r]`` [m] are the
distances rolled by the left and right wheel over one control tick. The models accept one state
``(3,)`` or a stack of them ``(k, 3)`` (the sigma points of a UKF) and broadcast over it.
Measurements of ``m`` landmarks are ``(m, 2)`` arrays of ``[range, bearing]``; flattened, a
measurement vector is ``[r_1, b_1, r_2, b_2, ...]``.

A sensor hands the filters a :class:`Measurement`: its values with the
:class:`MeasurementModel` that predicts them (``h``, its Jacobian, and how to subtract and
average such values), as filterpy's ``update(z, R, hx)`` takes them. So a filter updates on any
sensor's measurement without knowing the sensor; :data:`RANGE_BEARING` is the lidar's model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
TWO_PI = 2.0 * math.pi
UNIDENTIFIED = -1  # the id of a measurement's item that names no landmark (a scan detection)


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles [rad] to (-pi, pi]."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    if wrapped.ndim == 0:
        # one angle in, one out: a numpy scalar at pi, where Array's callers take either
        return np.float64(np.pi) if wrapped == -np.pi else wrapped  # type: ignore[return-value]
    wrapped[wrapped == -np.pi] = np.pi
    return wrapped


def wrap(angle: float) -> float:
    """:func:`wrap_angle` of one plain float, for the filters' plain-float kernels."""
    wrapped = (angle + math.pi) % TWO_PI - math.pi
    return math.pi if wrapped == -math.pi else wrapped


def circular_mean(angles: ArrayLike, weights: ArrayLike) -> Array:
    """Weighted mean of angles [rad] over their first axis: the direction of the weighted sum
    of their unit vectors (weights may be negative, as a UKF's centre weight can be)."""
    a = np.asarray(angles, dtype=float)
    w = np.asarray(weights, dtype=float)
    if a.ndim > 2:
        return np.arctan2(np.tensordot(w, np.sin(a), axes=1), np.tensordot(w, np.cos(a), axes=1))
    return np.arctan2(w @ np.sin(a), w @ np.cos(a))


def motion(x: Array, u: Array, wheel_base: float) -> Array:
    """The midpoint odometry model (the paper's eq. 10; docs/model/index.md): the pose after
    rolling ``u``.

    ``ds = (ds_r + ds_l) / 2``, ``dtheta = (ds_r - ds_l) / L``; the robot moves ``ds`` along
    the heading halfway through the turn, ``theta + dtheta / 2``. (The paper's eq. 15, with
    ``cos(dtheta)``, contradicts its eq. 10 and is wrong.)
    """
    ds = 0.5 * (u[0] + u[1])
    dtheta = (u[1] - u[0]) / wheel_base
    mid = x[..., 2] + 0.5 * dtheta
    moved = np.empty(np.shape(x))
    moved[..., 0] = x[..., 0] + ds * np.cos(mid)
    moved[..., 1] = x[..., 1] + ds * np.sin(mid)
    moved[..., 2] = wrap_angle(x[..., 2] + dtheta)
    return moved


def motion_jacobians(x: Array, u: Array, wheel_base: float) -> tuple[Array, Array]:
    """Jacobians of :func:`motion` at one state: ``F = df/dx`` (3, 3) and ``G = df/du`` (3, 2)."""
    ds = 0.5 * (u[0] + u[1])
    mid = x[2] + 0.5 * (u[1] - u[0]) / wheel_base
    c, s = np.cos(mid), np.sin(mid)
    turn = ds / (2.0 * wheel_base)
    F = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
    G = np.array([[0.5 * c + turn * s, 0.5 * c - turn * s],
                  [0.5 * s - turn * c, 0.5 * s + turn * c],
                  [-1.0 / wheel_base, 1.0 / wheel_base]])
    return F, G


def measure(x: Array, landmarks: Array) -> Array:
    """Range [m] and bearing [rad] from pose(s) ``x`` to each landmark (m, 2): shape (..., m, 2).

    ``r = hypot(dx, dy)``, ``b = atan2(dy, dx) - theta`` wrapped to (-pi, pi]
    (docs/model/index.md; the paper's swapped ``atan2`` arguments are an erratum).
    """
    points = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    d = points - x[..., None, :2]
    bearing = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - x[..., None, 2])
    return np.stack([np.hypot(d[..., 0], d[..., 1]), bearing], axis=-1)


def measure_jacobian(x: Array, landmarks: Array) -> Array:
    """Jacobian of the flattened :func:`measure` at one state: (2m, 3)."""
    d = np.asarray(landmarks, dtype=float).reshape(-1, 2) - x[:2]
    q = np.sum(d**2, axis=1)
    r = np.sqrt(q)
    H = np.zeros((len(d), 2, 3))
    H[:, 0, 0], H[:, 0, 1] = -d[:, 0] / r, -d[:, 1] / r
    H[:, 1, 0], H[:, 1, 1], H[:, 1, 2] = d[:, 1] / q, -d[:, 0] / q, -1.0
    return H.reshape(-1, 3)


def poles_reported(pole: NDArray[np.int64], hit: NDArray[np.bool_], ranges: Array,
                   min_hits: int) -> list[int]:
    """The poles a fan of lidar rays reports, by index, in increasing order: for each ray, the
    pole it stops on (-1: none), whether it stops on anything, and where [m]. A pole is
    reported only when its whole outline is in view: at least ``min_hits`` rays on it, no
    return from anything else between them (a ray that returned nothing may), not touching
    the edge of the field of view, and neither neighbouring ray stopped by something nearer.
    The lidar's observations (:meth:`testbed.sensors.lidar.Lidar.observe`) and the coverage
    a route is predicted to have (:mod:`testbed.evaluation.coverage`) both follow it."""
    found = []
    last = len(pole) - 1
    for index in np.unique(pole[pole >= 0]).tolist():
        hits = np.flatnonzero(pole == index)
        first, end = int(hits[0]), int(hits[-1])
        if len(hits) < min_hits or hit[first:end + 1].sum() != len(hits):
            continue  # too few rays, or split by something else
        if first == 0 or end == last:
            continue  # cut by the edge of the field of view
        near = float(np.min(ranges[hits]))
        if any(hit[i] and ranges[i] < near for i in (first - 1, end + 1)):
            continue  # partly hidden behind something nearer
        found.append(int(index))
    return found


def range_bearing_residual(z: Array, predicted: Array) -> Array:
    """``z - predicted`` for (..., 2) range-bearing arrays, bearings wrapped."""
    e = np.asarray(z, dtype=float) - predicted
    e[..., 1] = wrap_angle(e[..., 1])
    return e


def range_bearing_mean(Z: Array, weights: Array) -> Array:
    """Weighted mean of range-bearing measurements (k, m, 2) over their first axis; bearings
    by circular mean."""
    return np.stack([weights @ Z[..., 0], circular_mean(Z[..., 1], weights)], axis=-1)


@dataclass(frozen=True)
class MeasurementModel:
    """What a filter needs to use one kind of measurement, each item ``dim`` values.

    Attributes
    ----------
    name : str
        Its name: ``EstimatorSetup.noise`` and a sensor's ``noise`` give its R under it, and an
        estimator tells the models it uses from the others by it (``"range_bearing"``).
    dim : int
        Values an item has (a landmark's range and bearing: 2).
    h : callable
        ``h(x, args)``: the items predicted from one pose x (3,) or a stack of them (k, 3)
        (a UKF's sigma points), for m items described by ``args`` (m, ...) (for landmarks:
        their positions): shape (..., m, dim).
    jacobian : callable
        ``jacobian(x, args)``: d h / d x at one pose, the items flattened: (m dim, 3).
    residual : callable
        ``residual(a, b)``: ``a - b`` for (..., dim) arrays, angles wrapped.
    mean : callable
        ``mean(Z, weights)``: the weighted mean (m, dim) of sigma points' measurements
        (k, m, dim), angles by circular mean.
    """

    name: str
    dim: int
    h: Callable[[Array, Array], Array]
    jacobian: Callable[[Array, Array], Array]
    residual: Callable[[Array, Array], Array]
    mean: Callable[[Array, Array], Array]


@dataclass(frozen=True)
class Measurement:
    """One sensor reading as the filters receive it.

    Attributes
    ----------
    model : MeasurementModel
        What predicts it, and how to subtract and average such values.
    z : ndarray (m, dim)
        The values of its m items (m may be 0: a scan that saw nothing).
    args : ndarray (m, ...)
        What the model needs to predict each item (a landmark's position [m]).
    R : ndarray (dim, dim)
        The noise of each item, as the filters are told it; an adaptive filter starts from
        it and adapts its own copy.
    ids : ndarray (m,) of int
        Which item each row is (a landmark's id, an anchor's index); :data:`UNIDENTIFIED`
        for an item the sensor could not name (a pole the scan detector found), whose
        ``args`` are NaN: the run pairs such items with the map's landmarks for each
        estimator before its update (:mod:`testbed.estimators.association`), unless the
        estimator pairs them itself.
    t : float
        [s] the sim time it describes (a scan's start, though it may arrive later).
    """

    model: MeasurementModel
    z: Array
    args: Array
    R: Array
    ids: NDArray[np.int64]
    t: float

    def __len__(self) -> int:
        return len(self.z)

    @property
    def identified(self) -> bool:
        """Whether every item names what it is (no :data:`UNIDENTIFIED` among the ids)."""
        return bool(np.all(self.ids != UNIDENTIFIED))


RANGE_BEARING = MeasurementModel("range_bearing", 2, measure, measure_jacobian,
                                 range_bearing_residual, range_bearing_mean)


@dataclass(frozen=True)
class LaserScan:
    """A 2-D laser scan as the robot's software has it: what a scan-matching estimator (AMCL)
    weighs against a map, as a ROS ``sensor_msgs/LaserScan`` carries it, with each ray's pose.

    Attributes
    ----------
    t : float
        [s] when its first ray was taken (the time its landmark observations carry too).
    angles : ndarray (n,)
        [rad] each ray's direction from the lidar's heading, counter-clockwise.
    ranges : ndarray (n,)
        [m] what each ray measured; ``range_max`` where it returned nothing.
    returned : ndarray (n,) of bool
        Whether each ray returned (a ray that did not is no evidence of free space to the
        likelihood-field model, as in ROS, where it reads ``range_max``).
    range_max : float
        [m] the lidar's range.
    poses : ndarray (n, 3)
        The lidar's pose [m, m, rad] when each ray was taken, in the base frame at the scan's
        first ray: the lidar's mount (as the robot's drawing has it), moved by the wheels'
        turning while the scan was under way (their joint angles as the encoders count them).
        All the mount when the scan is taken at once.
    """

    t: float
    angles: Array
    ranges: Array
    returned: NDArray[np.bool_]
    range_max: float
    poses: Array

    def __len__(self) -> int:
        return len(self.ranges)
