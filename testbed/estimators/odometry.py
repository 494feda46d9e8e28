"""Dead reckoning: the midpoint motion model integrated alone, the worst baseline."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

MotionModel = Callable[[NDArray[np.float64], NDArray[np.float64], float], NDArray[np.float64]]


class Odometry:
    """Integrates wheel encoder increments ``u = [ds_l, ds_r]`` [m] with ``motion``."""

    name = "odometry"

    def __init__(self, x0: NDArray[np.float64], wheel_base: float, motion: MotionModel) -> None:
        self.x = np.array(x0, dtype=float)
        self.wheel_base = wheel_base
        self.motion = motion

    def predict(self, u: NDArray[np.float64]) -> None:
        self.x = self.motion(self.x, u, self.wheel_base)
