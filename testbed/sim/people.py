"""People walking through a world: two legs and a body each, moved along their waypoints as
told (kinematic bodies: nothing pushes them, and they push the robot out of their way).

A person (:class:`~testbed.config.types.Person`) walks from the first waypoint through the
others at a speed, rests ``pause_s`` at the last, walks back (or, with ``loop``, on to the
first), rests again, and so on. Each run draws, from its own ``people`` stream, every
person's speed (``speed (1 + speed_variation z)``, z standard normal, at least a tenth of
it) and how much later than ``start_s`` the walk begins (uniform up to ``start_jitter_s``):
one normal and one uniform draw a person, whatever the settings, so that a change to one
person never shifts another's draws.

The legs swing as the person walks: each is ``hip_half_width`` to the side of the path and
moves fore and aft by up to ``SWING_M``, opposite to the other, a full swing every
``STRIDE_M`` walked; standing, they are side by side.

People look where they go: a person stands still while the robot is within ``YIELD_M`` in
front of them, and walks on once it is not (their walk's clock waits with them), so a robot
that stops for a person is not walked into. One who has stood so for ``YIELD_S`` turns back
the way they came (on a walk there and back; on a loop they walk on), so that a robot and a
person waiting for each other do not wait for ever. A person coming from behind or the side
may still bump it. Where a person is, given their walk's clock, is a pure function of the drawn
:class:`Walk` (:func:`legs_at`); the run records each one's clock at every tick
(:meth:`Crowd.clocks`), which the recording uses.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Person
from testbed.core import palette
from testbed.sim.physics import pybullet

Array = NDArray[np.float64]

SWING_M = 0.25  # [m] a leg's reach fore and aft of the hip
STRIDE_M = 1.3  # [m] walked from one swing of a leg forward to its next
YIELD_M = 0.35  # [m] a person stands while the robot is this close in front of them
YIELD_S = 2.0  # [s] and, still in their way after this long, turns back (there and back walks)
LEG_HEIGHT_M = 0.85  # [m] to the hip
BODY_RADIUS_M = 0.17  # [m] the body over the hips


@dataclass(frozen=True)
class Walk:
    """One person's walk as a run drew it: the path (there and back, or round), the speed and
    when it begins."""

    person: Person
    speed: float  # [m/s]
    begins: float  # [s]

    @property
    def path(self) -> Array:
        """The points walked in one cycle, (k, 2) [m]: there and back, or round."""
        points = np.array(self.person.waypoints, dtype=float)
        if self.person.loop:
            return np.vstack([points, points[:1]])
        return np.vstack([points, points[-2::-1]])

    @functools.cached_property
    def route(self) -> Route:
        """The walk's geometry, worked out once (:func:`pose_at` asks every physics step)."""
        person = self.person
        points = np.array(person.waypoints, dtype=float)
        leg = np.diff(points, axis=0)
        length = float(np.sum(np.hypot(leg[:, 0], leg[:, 1])))
        if person.loop:
            length += math.dist(person.waypoints[-1], person.waypoints[0])
        path = self.path
        steps = np.diff(path, axis=0)
        lengths = np.hypot(steps[:, 0], steps[:, 1])
        return Route(length, path.tolist(), steps.tolist(), lengths.tolist(),
                     np.cumsum(lengths).tolist())


@dataclass(frozen=True)
class Route:
    """A walk's geometry in plain floats: the length of one way [m] (round, with ``loop``),
    and the cycle's points, steps between them, their lengths and where each ends [m]."""

    length: float
    points: list[list[float]]
    steps: list[list[float]]
    lengths: list[float]
    ends: list[float]


def draw_walks(people: tuple[Person, ...], rng: np.random.Generator) -> tuple[Walk, ...]:
    """Each person's speed and start for one run, from the run's people stream ``rng``."""
    walks = []
    for person in people:
        z, u = float(rng.standard_normal()), float(rng.random())
        speed = person.speed * max(1.0 + person.speed_variation * z, 0.1)
        walks.append(Walk(person, speed, person.start_s + u * person.start_jitter_s))
    return tuple(walks)


def pose_at(walk: Walk, t: float) -> tuple[float, float, float, float, bool]:
    """Where a person is at sim time ``t`` [s]: position [m], heading [rad], how far they
    have walked [m] (for the legs' swing) and whether they are walking (they stand while the
    walk has not begun and while resting at an end)."""
    person, route = walk.person, walk.route
    length = route.length
    legs_walked = 1 if person.loop else 2  # walks of `length` a cycle
    walking_s = length / walk.speed
    cycle_s = legs_walked * (walking_s + person.pause_s)
    elapsed = max(t - walk.begins, 0.0)
    cycles, into = divmod(elapsed, cycle_s)
    walked_before = cycles * legs_walked * length
    along = 0.0
    moving = False
    for _ in range(legs_walked):  # each walk of the cycle, then its pause
        if into < walking_s:
            along += into * walk.speed
            moving = t > walk.begins
            break
        along += length
        into -= walking_s
        if into < person.pause_s:
            break
        into -= person.pause_s
    else:
        along = legs_walked * length
    ends, lengths = route.ends, route.lengths
    at = min(along, ends[-1])
    i = min(bisect.bisect_right(ends, at), len(lengths) - 1)
    start = ends[i - 1] if i > 0 else 0.0
    share = (at - start) / lengths[i]
    (px, py), (sx, sy) = route.points[i], route.steps[i]
    return px + share * sx, py + share * sy, math.atan2(sy, sx), walked_before + along, moving


def turned_back(walk: Walk, clock: float) -> float:
    """The walk clock [s] at which a person walking there and back is where they are at
    ``clock``, walking the other way: where they would be had they turned round there."""
    person = walk.person
    walking_s = walk.route.length / walk.speed
    cycle_s = 2.0 * (walking_s + person.pause_s)
    start = walk.begins + math.floor(max(clock - walk.begins, 0.0) / cycle_s) * cycle_s
    into = clock - start
    if into < walking_s:  # going: as far from the far end, coming back
        return start + walking_s + person.pause_s + (walking_s - into)
    back = into - walking_s - person.pause_s
    return start + (walking_s - back)  # coming back: as far along, going


def legs_at(walk: Walk, t: float) -> Array:
    """The centres (2, 2) [m] of a person's left and right leg at sim time ``t`` [s]."""
    return legs_of(walk, pose_at(walk, t))


def legs_of(walk: Walk, pose: tuple[float, float, float, float, bool]) -> Array:
    """The centres (2, 2) [m] of a person's legs at a :func:`pose_at`."""
    x, y, heading, walked, moving = pose
    c, s = math.cos(heading), math.sin(heading)
    swing = SWING_M * math.sin(2.0 * math.pi * walked / STRIDE_M) if moving else 0.0
    legs = np.empty((2, 2))
    for row, (side, fore) in enumerate(((1.0, swing), (-1.0, -swing))):
        lateral = side * walk.person.hip_half_width
        legs[row] = (x + c * fore - s * lateral, y + s * fore + c * lateral)
    return legs


class Crowd:
    """The people of one run on one client: each one's two legs and body as static bodies,
    set where the walk puts them before each physics step (:meth:`place`)."""

    def __init__(self, client: int, people: tuple[Person, ...],
                 rng: np.random.Generator) -> None:
        self.client = client
        self.walks = draw_walks(people, rng)
        p = pybullet()
        colour = palette.unit_rgba(palette.PERSON)
        self.legs: list[tuple[int, int]] = []
        self.bodies: list[int] = []
        for walk in self.walks:
            radius = walk.person.leg_radius
            leg_shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius,
                                               height=LEG_HEIGHT_M, physicsClientId=client)
            leg_look = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=LEG_HEIGHT_M,
                                           rgbaColor=colour, physicsClientId=client)
            pair = tuple(p.createMultiBody(0.0, leg_shape, leg_look,
                                           [0.0, 0.0, LEG_HEIGHT_M / 2],
                                           physicsClientId=client) for _ in range(2))
            self.legs.append((pair[0], pair[1]))
            tall = walk.person.height - LEG_HEIGHT_M
            body_look = p.createVisualShape(p.GEOM_CYLINDER, radius=BODY_RADIUS_M, length=tall,
                                            rgbaColor=colour, physicsClientId=client)
            self.bodies.append(p.createMultiBody(0.0, -1, body_look,
                                                 [0.0, 0.0, LEG_HEIGHT_M + tall / 2],
                                                 physicsClientId=client))
        self.solid = frozenset(body for pair in self.legs for body in pair)
        # [s] each person's walk clock behind sim time: what they stood for the robot, and
        # where turning back moved them along their walk
        self.waited = [0.0] * len(self.walks)
        self._standing = [0.0] * len(self.walks)  # [s] standing for the robot since they last
        # walked
        self._last_t = 0.0
        self.place(0.0)

    def clocks(self, t: float) -> list[float]:
        """Each person's walk clock at sim time ``t`` [s]: ``t`` less what they have stood."""
        return [t - waited for waited in self.waited]

    def place(self, t: float, robot: tuple[float, float] | None = None) -> None:
        """Set every person where their walk has them at sim time ``t`` [s], each one standing
        while the robot (at ``robot`` [m], if given) is within ``YIELD_M`` in front of them."""
        if not self.walks:
            return
        p = pybullet()
        dt, self._last_t = max(t - self._last_t, 0.0), t
        for i, (walk, (left, right), body) in enumerate(zip(self.walks, self.legs, self.bodies,
                                                            strict=True)):
            pose = pose_at(walk, t - self.waited[i])
            x, y, heading, _, moving = pose
            if robot is not None and moving and dt > 0.0:
                ahead_x, ahead_y = robot[0] - x, robot[1] - y
                if (math.hypot(ahead_x, ahead_y) < YIELD_M
                        and ahead_x * math.cos(heading) + ahead_y * math.sin(heading) > 0.0):
                    self.waited[i] += dt  # stand: the walk's clock does not move on
                    self._standing[i] += dt
                    if self._standing[i] >= YIELD_S and not walk.person.loop:
                        self.waited[i] = t - turned_back(walk, t - self.waited[i])
                        self._standing[i] = 0.0
                    pose = pose_at(walk, t - self.waited[i])
                    x, y, heading, _, _ = pose
                else:
                    self._standing[i] = 0.0
            legs = legs_of(walk, pose)
            turn = p.getQuaternionFromEuler([0.0, 0.0, heading])
            for leg, (lx, ly) in ((left, legs[0]), (right, legs[1])):
                p.resetBasePositionAndOrientation(leg, [lx, ly, LEG_HEIGHT_M / 2], turn,
                                                  physicsClientId=self.client)
            tall = walk.person.height - LEG_HEIGHT_M
            p.resetBasePositionAndOrientation(body, [x, y, LEG_HEIGHT_M + tall / 2], turn,
                                              physicsClientId=self.client)
