"""Random streams: one seeded generator per purpose, so that drawing more for one purpose never
shifts the draws of another.

Every random draw of a run comes from its seed through here: the sensors' noise, the robot's
deviations from its drawing (:mod:`testbed.sim.variation`), the estimators' initial estimate (a
draw from P0 around the true start), each estimator's own stream (for filters that sample),
the false returns of a scenario's faults (:mod:`testbed.sim.faults`), a generated world
(:mod:`testbed.worlds.generate`) and the people's walks (:mod:`testbed.sim.people`). The
planner seeds OMPL itself from the seed (:func:`testbed.planning.base.plan_seed`). The
sensors' stream is the seed's own sequence, as ``np.random.default_rng(seed)`` makes it; the
others are children of it, told apart by a fixed key, and an estimator's also by its name.
"""

from __future__ import annotations

import zlib

import numpy as np

_KEYS = {"sensors": (), "estimators": (1,), "robot": (2,), "initial": (3,), "faults": (4,),
         "world": (5,), "people": (6,)}


def stream(seed: int, purpose: str, name: str = "") -> np.random.Generator:
    """The generator for ``purpose`` (``"sensors"``, ``"robot"``, ``"initial"``,
    ``"estimators"``, ``"faults"``: a scenario's false returns, ``"world"``: a generated
    world's drawing, :mod:`testbed.worlds.generate`, or ``"people"``: their walks) in a run with
    ``seed``; ``name`` tells apart the streams of one purpose (one per estimator)."""
    key = _KEYS[purpose] + ((zlib.crc32(name.encode("utf-8")),) if name else ())
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
