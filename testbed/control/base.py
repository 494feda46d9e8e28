"""What a controller is and gets: the protocol a plug-in meets, and the run's set-up.

A controller sees only the estimate it is given, never the ground truth. It is built by its
factory, ``factory(setup)`` or ``factory(setup, params)`` (:mod:`testbed.config.registry`),
with a :class:`ControllerSetup`. The route follower the testbed ships is
:class:`testbed.control.follower.WaypointFollower`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _no_friction_known(x: float, y: float) -> float:
    return math.inf


@dataclass(frozen=True)
class ControllerSetup:
    """What the run gives a controller."""

    wheel_base: float  # [m] as the controller knows the robot (nominal)
    dt: float  # [s] control period
    goal: tuple[float, float]  # [m]
    goal_tolerance: float  # [m] it must stop within this distance of the goal
    friction: Callable[[float, float], float] = _no_friction_known  # tyre-floor friction
    # coefficient at a point [m] as the robot assumes it ([robot] assumed_floor_friction, the
    # same everywhere), for the nominal tyres: never the world's map, which it cannot see


class Controller(Protocol):
    """A controller: what a plug-in controller must have.

    The navigation stage calls :meth:`follow` with the first plan and again with every
    replan, then :meth:`step` every control tick with the in-loop estimate, and reads the
    rest after each step.

    Attributes
    ----------
    arrived : bool
        At the goal by the estimate (within ``setup.goal_tolerance``); the run then waits for
        :attr:`stopped`.
    stopped : bool
        Arrived and at rest: the run ends (at its time limit otherwise).
    target : array (2,)
        The point [m] it steers for now, drawn in the recording.

    Methods
    -------
    follow(route, start)
        Drive along ``route``, waypoints (n, 2) [m] with the goal last, from ``start`` (2,)
        [m], keeping the current speeds (a replan happens on the move).
    step(pose) -> (v_left, v_right)
        The wheels' rim speeds [m/s] for the next control tick, from the estimate ``pose``
        (3,) [m, m, rad]. The motors clip them to the robot's top speed.
    remaining() -> array (k >= 2, 2)
        The route still ahead [m], from the last waypoint passed: the run replans when the
        estimate strays from it by ``planner.replan_stray_m``.
    """

    @property
    def arrived(self) -> bool: ...

    @property
    def stopped(self) -> bool: ...

    @property
    def target(self) -> Array: ...

    def follow(self, route: Array, start: Array) -> None: ...

    def step(self, pose: Array) -> tuple[float, float]: ...

    def remaining(self) -> Array: ...
