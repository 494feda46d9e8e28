"""A :class:`~testbed.config.types.World` turned into static PyBullet bodies on an explicit client.

Obstacles and landmark poles become static compound bodies of at most 16 children each:
``createCollisionShapeArray`` silently keeps only the first 16 children of a compound, so rays
would miss the rest. A few compound bodies step about as fast as the bare robot
(four compounds 89 us a step against 82 us, 60 separate bodies 110 us: ``docs/development.md``).
Rays that hit a landmark compound report the body, not the child, so a hit is matched to the
landmark whose surface lies nearest the hit point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from testbed.config.types import FURNITURE_TOP_M, World
from testbed.core import palette
from testbed.sim.physics import pybullet
from testbed.worlds.footprint import rectangle_of

MAX_COMPOUND_CHILDREN = 16


@dataclass(frozen=True)
class _Part:
    kind: str  # "box" or "cylinder"
    position: tuple[float, float, float]
    yaw: float
    size: tuple[float, ...]  # box: half extents (x, y, z); cylinder: (radius, height)
    colour: tuple[float, float, float, float]


@dataclass(frozen=True)
class SceneBodies:
    """The body ids of one world on one client."""

    floor: int
    obstacles: tuple[int, ...]
    landmarks: tuple[int, ...]
    landmark_ids: np.ndarray  # (n,) the world's landmark ids, in world order
    landmark_xy: np.ndarray  # (n, 2) [m]
    landmark_radius: np.ndarray  # (n,) [m]

    @property
    def solid(self) -> frozenset[int]:
        """Everything the robot must not touch."""
        return frozenset(self.obstacles + self.landmarks)

    def landmark_at(self, hits: np.ndarray) -> np.ndarray:
        """For hit points (k, 2) on landmark poles, the index (into the world's landmarks) of
        the pole whose surface is nearest each point."""
        gap = np.abs(np.linalg.norm(hits[:, None, :] - self.landmark_xy[None, :, :], axis=2)
                     - self.landmark_radius[None, :])
        return np.argmin(gap, axis=1)


def _compound_bodies(client: int, parts: list[_Part]) -> list[int]:
    p = pybullet()
    bodies = []
    for first in range(0, len(parts), MAX_COMPOUND_CHILDREN):
        chunk = parts[first:first + MAX_COMPOUND_CHILDREN]
        kinds = [p.GEOM_BOX if c.kind == "box" else p.GEOM_CYLINDER for c in chunk]
        shapes: dict[str, Any] = {
            "shapeTypes": kinds,
            "halfExtents": [list(c.size) if c.kind == "box" else [0, 0, 0] for c in chunk],
            "radii": [c.size[0] if c.kind == "cylinder" else 0 for c in chunk],
            "lengths": [c.size[1] if c.kind == "cylinder" else 0 for c in chunk],
            "physicsClientId": client,
        }
        positions = [list(c.position) for c in chunk]
        orientations = [p.getQuaternionFromEuler([0, 0, c.yaw]) for c in chunk]
        collision = p.createCollisionShapeArray(**shapes, collisionFramePositions=positions,
                                                collisionFrameOrientations=orientations)
        visual = p.createVisualShapeArray(**shapes, visualFramePositions=positions,
                                          visualFrameOrientations=orientations,
                                          rgbaColors=[list(c.colour) for c in chunk])
        bodies.append(p.createMultiBody(baseMass=0, baseCollisionShapeIndex=collision,
                                        baseVisualShapeIndex=visual, physicsClientId=client))
    return bodies


def build_scene(client: int, world: World) -> SceneBodies:
    """Create the floor, obstacles and landmark poles of ``world`` on ``client``.

    The floor is an infinite plane of friction 1.0. PyBullet's friction at the robot's tyres
    and casters is off: the tyre model gives their force, with the friction of the floor under
    each tyre (``World.friction_at``) times the tyre's own.
    """
    p = pybullet()
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    floor = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane, physicsClientId=client)
    p.changeDynamics(floor, -1, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0,
                     restitution=0.0, physicsClientId=client)
    obstacles: list[_Part] = []
    wall_colour = palette.unit_rgba(palette.WALL)
    obstacle_colour = palette.unit_rgba(palette.OBSTACLE)
    solids = [(w, wall_colour) for w in world.walls] + [(b, obstacle_colour) for b in world.boxes]
    for item, colour in solids:
        r = rectangle_of(item)
        obstacles.append(_Part("box", (*r.center, item.height / 2), r.yaw,
                               (*r.half_extents, item.height / 2), colour))
    for cyl in world.cylinders:  # pillars, and the furniture's legs
        obstacles.append(_Part("cylinder", (*cyl.center, cyl.height / 2), 0.0,
                               (cyl.radius, cyl.height), obstacle_colour))
    for piece in world.furniture:  # the seat or top, over the legs
        top = FURNITURE_TOP_M / 2
        obstacles.append(_Part("box", (*piece.center, piece.height + top), piece.yaw,
                               (piece.size[0] / 2 + 2 * piece.leg_radius,
                                piece.size[1] / 2 + 2 * piece.leg_radius, top),
                               obstacle_colour))
    poles = [_Part("cylinder", (*m.position, m.height / 2), 0.0, (m.radius, m.height),
                   palette.unit_rgba(palette.LANDMARK)) for m in world.landmarks]
    obstacle_bodies = _compound_bodies(client, obstacles)
    landmark_bodies = _compound_bodies(client, poles)
    for body in obstacle_bodies + landmark_bodies:
        p.changeDynamics(body, -1, lateralFriction=0.5, restitution=0.0, physicsClientId=client)
    return SceneBodies(floor, tuple(obstacle_bodies), tuple(landmark_bodies),
                       np.array([m.id for m in world.landmarks], dtype=int),
                       world.landmark_positions(),
                       np.array([m.radius for m in world.landmarks], dtype=float))
