"""The PyBullet connection: one explicit client per simulation, DIRECT by default.

Importing pybullet prints a build banner on the C stderr; :func:`pybullet` and :func:`connect`
hide it so that a run prints only what the testbed means to print.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from types import ModuleType

from testbed.config.types import GRAVITY


@contextlib.contextmanager
def quiet_output() -> Iterator[None]:
    """Send file descriptors 1 and 2 to /dev/null for the duration, C-level prints included."""
    sys.stdout.flush()
    sys.stderr.flush()
    libc = ctypes.CDLL(None)
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        libc.fflush(None)  # drop what C stdio still buffers while the output goes nowhere
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def pybullet() -> ModuleType:
    """The pybullet module, imported without its banner."""
    if "pybullet" not in sys.modules:
        with quiet_output():
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]


@dataclass(frozen=True)
class Physics:
    """Contact and solver settings shared by every simulation.

    Cone friction is off: with it on, PyBullet's small wheeled robots drift 6-16% on a straight
    line (bullet3 issues 2851 and 2952; ``docs/model/robot.md``), which no real robot does.
    """

    time_step: float  # [s]
    solver_iterations: int
    cone_friction: bool = False


def connect(physics: Physics, gui: bool = False) -> int:
    """Start a PyBullet server of our own and return its client id."""
    p = pybullet()
    with quiet_output():
        client = p.connect(p.GUI if gui else p.DIRECT)
    if client < 0:
        raise RuntimeError("PyBullet could not start a physics server")
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client)
    p.setPhysicsEngineParameter(fixedTimeStep=physics.time_step,
                                numSolverIterations=physics.solver_iterations,
                                enableConeFriction=int(physics.cone_friction),
                                deterministicOverlappingPairs=1,
                                physicsClientId=client)
    return client


def disconnect(client: int) -> None:
    p = pybullet()
    if p.isConnected(physicsClientId=client):
        p.disconnect(physicsClientId=client)
