"""Indoor worlds generated from a seed, connected by construction (``testbed worlds
generate``, a scenario's ``world = { generate = "rooms", seed = 3 }``, ``testbed sweep --vary
world``).

Each kind is drawn on a 5 cm grid, then made a world as an imported map is
(:func:`testbed.worlds.from_map.grid_world`: boxes for the blocked cells, poles along the medial
axis of the free space):

- ``rooms``: the floor divided again and again, the longer way, by walls with a 0.8 m door
  each, into rooms of 1.6 m or more a side; a wall never ends in a door of the wall it meets,
  so every room is reached through the doors of the walls that made it (a tree of rooms).
- ``maze``: 1 m cells, their walls knocked through along a random spanning tree (a
  depth-first walk), so that exactly one corridor 0.9 m wide joins any two cells.
- ``warehouse``: rows of 0.4 m deep shelves between 1 m aisles, each row broken by one or two
  1 m cross aisles, and a 1 m aisle round the whole floor, which joins every aisle.

:func:`endpoints` picks a start and a goal in two different rooms (cells, aisles), as far
apart as the regions go, each where the clearance is greatest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import (
    GENERATED_KINDS,
    GENERATED_SIZE,
    MAX_GENERATED_SIZE,
    MIN_GENERATED_SIZE,
    World,
)
from testbed.core.streams import stream
from testbed.worlds.footprint import world_footprint
from testbed.worlds.from_map import GridWorld, grid_world, world_text
from testbed.worlds.occupancy import FREE, OCCUPIED

KINDS = GENERATED_KINDS
DEFAULT_SIZE = GENERATED_SIZE
RESOLUTION = 0.05  # [m]
WALL = 2  # cells: 0.1 m
DOOR = 16  # cells: 0.8 m
MIN_ROOM = 32  # cells: 1.6 m
MAZE_PITCH = 20  # cells: 1 m, a cell and one wall
AISLE = 20  # cells: 1 m
SHELF = 8  # cells: 0.4 m
MIN_SIZE, MAX_SIZE = MIN_GENERATED_SIZE, MAX_GENERATED_SIZE  # [m] a side
SPACING, CLEARANCE = 0.5, 0.35  # the poles'

Region = tuple[int, int, int, int]  # rows r0..r1, columns c0..c1 (half open), free cells


@dataclass(frozen=True)
class Generated:
    """A generated grid (row 0 at y = 0) and its rooms, cells or aisles."""

    kind: str
    seed: int
    cells: NDArray[np.int8]
    regions: list[Region]

    @property
    def size(self) -> tuple[float, float]:
        rows, cols = self.cells.shape
        return cols * RESOLUTION, rows * RESOLUTION


def generate(kind: str, seed: int, size: tuple[float, float] | None = None) -> Generated:
    """A world of ``kind`` (:data:`KINDS`) drawn from ``seed``, ``size`` [m] (default
    :data:`DEFAULT_SIZE`; a maze's is rounded to whole cells)."""
    width, height = size or DEFAULT_SIZE[kind]
    rng = stream(seed, "world")
    cols, rows = round(width / RESOLUTION), round(height / RESOLUTION)
    if kind == "rooms":
        blocked, regions = _rooms(rng, rows, cols)
    elif kind == "maze":
        blocked, regions = _maze(rng, rows, cols)
    else:
        blocked, regions = _warehouse(rng, rows, cols)
    cells = np.where(blocked, OCCUPIED, FREE).astype(np.int8)
    return Generated(kind, seed, cells, regions)


def _walled(rows: int, cols: int) -> NDArray[np.bool_]:
    blocked = np.zeros((rows, cols), dtype=bool)
    blocked[:WALL, :] = blocked[-WALL:, :] = blocked[:, :WALL] = blocked[:, -WALL:] = True
    return blocked


def _rooms(rng: np.random.Generator, rows: int, cols: int) -> tuple[NDArray[np.bool_],
                                                                    list[Region]]:
    blocked = _walled(rows, cols)
    rooms: list[Region] = []

    def split(r0: int, c0: int, r1: int, c1: int) -> None:
        tall, wide = r1 - r0, c1 - c0
        can_cut = {"across": tall >= 2 * MIN_ROOM + WALL, "along": wide >= 2 * MIN_ROOM + WALL}
        if not any(can_cut.values()):
            rooms.append((r0, c0, r1, c1))
            return
        vertical = can_cut["along"] and (wide >= tall or not can_cut["across"])
        lo, hi = (c0, c1) if vertical else (r0, r1)
        options = [at for at in range(lo + MIN_ROOM, hi - MIN_ROOM - WALL + 1)
                   if not _meets_a_door(blocked, vertical, at, r0, c0, r1, c1)]
        if not options:
            rooms.append((r0, c0, r1, c1))
            return
        at = int(rng.choice(options))
        span = (r0, r1) if vertical else (c0, c1)
        door = int(rng.integers(span[0], span[1] - DOOR + 1))
        if vertical:
            blocked[r0:r1, at:at + WALL] = True
            blocked[door:door + DOOR, at:at + WALL] = False
            split(r0, c0, r1, at)
            split(r0, at + WALL, r1, c1)
        else:
            blocked[at:at + WALL, c0:c1] = True
            blocked[at:at + WALL, door:door + DOOR] = False
            split(r0, c0, at, c1)
            split(at + WALL, c0, r1, c1)

    split(WALL, WALL, rows - WALL, cols - WALL)
    return blocked, rooms


def _meets_a_door(blocked: NDArray[np.bool_], vertical: bool, at: int, r0: int, c0: int,
                  r1: int, c1: int) -> bool:
    """Whether a wall at ``at`` (a column if ``vertical``, else a row) across the region would
    end in a doorway of a wall bounding it (a free cell beside either of its ends)."""
    if vertical:
        ends = [(r0 - 1, c) for c in range(at - 1, at + WALL + 1)]
        ends += [(r1, c) for c in range(at - 1, at + WALL + 1)]
    else:
        ends = [(r, c0 - 1) for r in range(at - 1, at + WALL + 1)]
        ends += [(r, c1) for r in range(at - 1, at + WALL + 1)]
    rows, cols = blocked.shape
    return any(0 <= r < rows and 0 <= c < cols and not blocked[r, c] for r, c in ends)


def _maze(rng: np.random.Generator, rows: int, cols: int) -> tuple[NDArray[np.bool_],
                                                                   list[Region]]:
    nx, ny = max(2, (cols - WALL) // MAZE_PITCH), max(2, (rows - WALL) // MAZE_PITCH)
    rows, cols = ny * MAZE_PITCH + WALL, nx * MAZE_PITCH + WALL
    blocked = np.ones((rows, cols), dtype=bool)
    inner = MAZE_PITCH - WALL

    def cell(i: int, j: int) -> Region:
        r0, c0 = WALL + j * MAZE_PITCH, WALL + i * MAZE_PITCH
        return r0, c0, r0 + inner, c0 + inner

    for i in range(nx):
        for j in range(ny):
            r0, c0, r1, c1 = cell(i, j)
            blocked[r0:r1, c0:c1] = False
    seen = {(0, 0)}
    path = [(0, 0)]
    while path:  # a depth-first walk: a spanning tree of the cells
        i, j = path[-1]
        ahead = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                 if 0 <= i + di < nx and 0 <= j + dj < ny and (i + di, j + dj) not in seen]
        if not ahead:
            path.pop()
            continue
        ni, nj = ahead[int(rng.integers(len(ahead)))]
        (r0, c0, r1, c1), (s0, d0, s1, d1) = cell(i, j), cell(ni, nj)
        blocked[min(r0, s0):max(r1, s1), min(c0, d0):max(c1, d1)] = False  # the wall between
        seen.add((ni, nj))
        path.append((ni, nj))
    return blocked, [cell(i, j) for j in range(ny) for i in range(nx)]


def _warehouse(rng: np.random.Generator, rows: int, cols: int) -> tuple[NDArray[np.bool_],
                                                                        list[Region]]:
    blocked = _walled(rows, cols)
    aisles: list[Region] = []
    left, right = WALL + AISLE, cols - WALL - AISLE  # the shelves' ends: an aisle round them
    r = WALL
    while True:
        top = r + AISLE
        aisles.append((r, left, top, right))
        if top + SHELF + AISLE + WALL > rows:
            break
        blocked[top:top + SHELF, left:right] = True
        length = right - left
        for _ in range(int(rng.integers(1, 3))):  # one or two cross aisles
            gap = int(rng.integers(AISLE, max(AISLE + 1, length - 2 * AISLE)))
            blocked[top:top + SHELF, left + gap:left + gap + AISLE] = False
        r = top + SHELF
    return blocked, aisles


def world_of(generated: Generated) -> GridWorld:
    """The world the grid makes: boxes, bounds, poles
    (:func:`testbed.worlds.from_map.grid_world`)."""
    return grid_world(generated.cells, RESOLUTION, (0.0, 0.0), "skeleton", SPACING, CLEARANCE)


def world_document(generated: Generated, name: str) -> str:
    """The world file's text."""
    from testbed import __version__

    width, height = generated.size
    comment = (f"Generated by `testbed worlds generate --kind {generated.kind} --seed "
               f"{generated.seed} --size {width:g} {height:g}` (testbed {__version__}).")
    return world_text(world_of(generated), name,
                      f"a generated {generated.kind} world, seed {generated.seed}", comment)


def endpoints(generated: Generated, world: World, needed: float
              ) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """A start [x, y, heading_deg] and a goal [x, y] in two different regions, as far apart as
    regions go, each at its region's point of greatest clearance in ``world`` (the world the
    grid made; more than ``needed`` [m]). The heading points at the goal."""
    footprint = world_footprint(world)
    spots = []
    for r0, c0, r1, c1 in generated.regions:
        ys, xs = np.mgrid[r0:r1, c0:c1]
        points = np.column_stack([(xs.ravel() + 0.5) * RESOLUTION,
                                  (ys.ravel() + 0.5) * RESOLUTION])
        clearance = footprint.clearance(points)
        best = int(np.argmax(clearance))
        if clearance[best] > needed:
            spots.append(points[best])
    if len(spots) < 2:
        raise ValueError("fewer than two rooms with room for the robot")
    at = np.array(spots)
    apart = np.hypot(at[:, None, 0] - at[None, :, 0], at[:, None, 1] - at[None, :, 1])
    i, j = np.unravel_index(int(np.argmax(apart)), apart.shape)
    start, goal = at[i], at[j]
    heading = math.degrees(math.atan2(goal[1] - start[1], goal[0] - start[0]))
    return ((round(float(start[0]), 3), round(float(start[1]), 3), round(heading, 1)),
            (round(float(goal[0]), 3), round(float(goal[1]), 3)))


ROBOT_CLEARANCE = 0.2  # [m] the least clearance a generated start or goal has
