"""A world from an occupancy grid: the cells that block become boxes, landmark poles go in
the free space by rule (``testbed worlds import``; the generated worlds too).

- **Blocked cells**: occupied ones (in ``scale`` and ``raw`` maps any value above 0: a robot
  never drives where the map thinks there may be something), and unknown ones unless
  ``unknown = "free"``.
- **Boxes**: each row's runs of blocked cells, merged with the runs of the rows above that span
  the same columns: at most one box per run of the map, far fewer on walls and blocks. More
  than :data:`MAX_BOXES` is an error, and so is a box or a map too small for a world file's
  metres (6 decimals).
- **Bounds**: the map's extent, which must lie within a world's
  (:data:`~testbed.worlds.loading.MAX_COORDINATE_M`).
- **Poles**: in free cells at least ``clearance_m`` from anything blocked and from the edge of
  the map (so that a robot passes a pole with room on its other side), ``spacing_m`` apart at
  least: with ``landmarks = "skeleton"`` along the medial axis of the free space (the ridge of
  its distance transform; the widest places first), with ``"grid"`` on a grid aligned to the
  map's corner, with ``"none"`` none.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from testbed.config.toml_writer import toml_text
from testbed.worlds.loading import MAX_COORDINATE_M
from testbed.worlds.occupancy import FREE, UNKNOWN

LANDMARK_RULES = ("skeleton", "grid", "none")
UNKNOWN_AS = ("occupied", "free")
MAX_BOXES = 5000  # PyBullet bodies: a world of more loads and casts rays slowly
MAX_LANDMARKS = 5000
MAX_GRID_POINTS = 1_000_000  # the grid rule's candidate places, most of them in the free space
POLE_RADIUS = 0.02  # [m] the shipped worlds' poles
BOX_HEIGHT = 0.3  # [m]
DECIMALS = 6  # a world file's metres: to the micrometre


@dataclass(frozen=True)
class GridWorld:
    """The geometry a grid makes, in metres: boxes as (centre x, centre y, size x, size y)."""

    bounds_min: tuple[float, float]
    bounds_max: tuple[float, float]
    boxes: list[tuple[float, float, float, float]]
    landmarks: list[tuple[float, float]]
    free_cells: int


class GridError(ValueError):
    """A grid that makes no world (no free cell, too many boxes); the message says why, and
    ``key`` which of the map's keys is to blame, if one is ("resolution")."""

    def __init__(self, problem: str, key: str = "") -> None:
        super().__init__(problem)
        self.key = key


def blocked_cells(cells: NDArray[np.int8], unknown: str = "occupied") -> NDArray[np.bool_]:
    """Which cells block the robot: anything not free, unknown ones as ``unknown`` says."""
    blocked = cells != FREE
    if unknown == "free":
        blocked &= cells != UNKNOWN
    return blocked


def rectangles(blocked: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Rectangles (row0, col0, rows, cols) covering exactly the True cells of ``blocked``:
    runs along each row, merged upwards where the next row has the same run (two rectangles
    of the same rows never touch: their rows would have one run there), in that order."""
    return [(r, c, h, w) for r, c, h, w in _rectangles(blocked).tolist()]


def _rectangles(blocked: NDArray[np.bool_]) -> NDArray[np.int64]:
    """:func:`rectangles` as an array (n, 4), found for the whole grid at once: the time goes
    with the runs, not the rows."""
    rows, cols = blocked.shape
    padded = np.zeros((rows, cols + 2), np.int8)
    padded[:, 1:-1] = blocked
    step = np.diff(padded, axis=1)  # +1 where a run begins, -1 just past its end
    row, col0 = np.nonzero(step == 1)  # row by row, left to right, as are the ends
    col1 = np.nonzero(step == -1)[1]
    del padded, step
    # a rectangle: the same run (col0, col1) on consecutive rows
    order = np.lexsort((row, col1, col0))
    row, col0, col1 = row[order], col0[order], col1[order]
    first = np.ones(len(row), bool)
    first[1:] = (col0[1:] != col0[:-1]) | (col1[1:] != col1[:-1]) | (row[1:] != row[:-1] + 1)
    begins = np.flatnonzero(first)
    found = (row[begins], col0[begins], np.diff(np.append(begins, len(row))),
             col1[begins] - col0[begins])
    in_order = np.lexsort(found[::-1])
    return np.stack([column[in_order] for column in found], axis=1).astype(np.int64, copy=False)


def clearance_map(blocked: NDArray[np.bool_], resolution: float) -> NDArray[np.float64]:
    """Each cell's distance [m] to the nearest blocked cell or the map's edge, measured from
    the cell's centre to the blocked cell's nearest edge (never more than the truth)."""
    padded = np.pad(~blocked, 1, constant_values=False)  # the edge blocks like an obstacle
    centres = distance_transform_edt(padded)[1:-1, 1:-1] * resolution
    return np.maximum(centres - 0.5 * math.sqrt(2.0) * resolution, 0.0)


def place_landmarks(blocked: NDArray[np.bool_], resolution: float, rule: str,
                    spacing_m: float, clearance_m: float) -> list[tuple[int, int]]:
    """Cells (row, col) for the poles, by ``rule`` (module docstring)."""
    if rule == "none":
        return []
    clearance = clearance_map(blocked, resolution)
    allowed = ~blocked & (clearance >= clearance_m)
    if rule == "grid":
        step = spacing_m / resolution
        points = math.ceil(blocked.shape[0] / step) * math.ceil(blocked.shape[1] / step)
        if points > MAX_GRID_POINTS:
            raise GridError(f"a grid of {points:.3g} points at that spacing, more than "
                            f"{MAX_GRID_POINTS}: choose a larger --spacing")
        rows = np.arange(0.5 * step, blocked.shape[0], step).astype(int)
        cols = np.arange(0.5 * step, blocked.shape[1], step).astype(int)
        return [(int(r), int(c)) for r in rows for c in cols if allowed[r, c]]
    ridge = np.zeros_like(allowed)
    d = np.pad(clearance, 1, constant_values=0.0)
    centre = d[1:-1, 1:-1]
    for (a0, a1), (b0, b1) in (((0, 1), (2, 1)), ((1, 0), (1, 2)), ((0, 0), (2, 2)),
                               ((0, 2), (2, 0))):  # a local maximum across some direction
        first = d[a0:a0 + centre.shape[0], a1:a1 + centre.shape[1]]
        second = d[b0:b0 + centre.shape[0], b1:b1 + centre.shape[1]]
        ridge |= (centre >= first) & (centre >= second)
    candidates = np.argwhere(allowed & ridge)
    order = np.lexsort((candidates[:, 1], candidates[:, 0],
                        -clearance[candidates[:, 0], candidates[:, 1]]))
    chosen: list[tuple[int, int]] = []
    reach = spacing_m / resolution
    buckets: dict[tuple[int, int], list[tuple[int, int]]] = {}  # the chosen, by reach-sized cell
    for r, c in candidates[order].tolist():
        home = (int(r // reach), int(c // reach))
        near = (p for i in (-1, 0, 1) for j in (-1, 0, 1)
                for p in buckets.get((home[0] + i, home[1] + j), ()))
        if any(math.hypot(r - pr, c - pc) < reach for pr, pc in near):
            continue
        chosen.append((r, c))
        buckets.setdefault(home, []).append((r, c))
        if len(chosen) > MAX_LANDMARKS:
            break
    return chosen


def grid_world(cells: NDArray[np.int8], resolution: float, origin: tuple[float, float],
               landmarks: str = "skeleton", spacing_m: float = 0.5,
               clearance_m: float = 0.35, unknown: str = "occupied") -> GridWorld:
    """The world a grid of cells (row 0 at ``origin``'s y) makes (module docstring)."""
    blocked = blocked_cells(cells, unknown)
    free = int(np.count_nonzero(~blocked))
    if free == 0:
        raise GridError("the map has no free cell" + (" (unknown cells count as occupied: "
                                                      "--unknown free)" if unknown ==
                                                      "occupied" and np.any(cells == UNKNOWN)
                                                      else ""))
    x0, y0 = origin
    rows, cols = cells.shape
    x1, y1 = x0 + cols * resolution, y0 + rows * resolution
    far = max(abs(_metres(v)) for v in (x0, y0, x1, y1))
    if far > MAX_COORDINATE_M:
        raise GridError(f"the map reaches {far:g} m from the origin: a world lies within "
                        f"+/-{MAX_COORDINATE_M:g} m of it (is the resolution, "
                        f"{resolution:g} m, or the origin wrong?)")
    found = _rectangles(blocked)
    if len(found) > MAX_BOXES:
        raise GridError(f"the map makes {len(found)} boxes, more than {MAX_BOXES}: a map that "
                        "ragged would load and cast rays slowly (clean it, or save it coarser)")
    boxes = [(x0 + (c + 0.5 * w) * resolution, y0 + (r + 0.5 * h) * resolution,
              w * resolution, h * resolution) for r, c, h, w in found.tolist()]
    if _metres(x1) <= _metres(x0) or _metres(y1) <= _metres(y0) or \
            any(_metres(side) <= 0.0 for box in boxes for side in box[2:]):
        raise GridError(f"cells of {resolution:g} m are too small for a world, whose metres "
                        f"have {DECIMALS} decimals: a map for one needs cells of "
                        f"{10.0 ** -DECIMALS:g} m or more", "resolution")
    poles = place_landmarks(blocked, resolution, landmarks, spacing_m, clearance_m)
    if len(poles) > MAX_LANDMARKS:
        raise GridError(f"more than {MAX_LANDMARKS} landmarks at that spacing: choose a "
                        "larger --spacing")
    return GridWorld((x0, y0), (x1, y1), boxes,
                     [(x0 + (c + 0.5) * resolution, y0 + (r + 0.5) * resolution)
                      for r, c in poles], free)


def _metres(value: float) -> float:
    """``value`` [m] as a world file gives it."""
    return round(value, DECIMALS)


def world_text(world: GridWorld, name: str, description: str, comment: str,
               friction: float = 0.8, source_map: Path | None = None) -> str:
    """The world file of a :class:`GridWorld`: its bounds, floor, boxes and poles (and, with
    ``source_map``, the map it came from, as a path relative to the world file)."""
    root: dict[str, Any] = {"name": name, "description": description}
    tables: dict[str, dict[str, Any]] = {
        "bounds": {"min": [_metres(v) for v in world.bounds_min],
                   "max": [_metres(v) for v in world.bounds_max]},
        "floor": {"friction": float(friction)}}
    if source_map is not None:
        tables["map"] = {"yaml": source_map.as_posix()}
    arrays = {
        "boxes": [{"center": [_metres(cx), _metres(cy)], "size": [_metres(sx), _metres(sy)],
                   "height": BOX_HEIGHT} for cx, cy, sx, sy in world.boxes],
        "landmarks": [{"id": i, "position": [_metres(x), _metres(y)], "radius": POLE_RADIUS}
                      for i, (x, y) in enumerate(world.landmarks, start=1)]}
    return toml_text(comment, root, tables, arrays)


def map_reference(map_yaml: Path, world: Path) -> Path:
    """How the world file ``world`` names the map ``map_yaml`` it is imported from: relative
    to its folder, as the world's loader takes it (``world.parent / reference``, which the
    system resolves from the folder's real place, through any symlink to it). The path as the
    user sees it (``../maps/floor.yaml``) where it leads to the map from there, else the one
    between the folders' real places."""
    home = os.path.realpath(world.parent)
    target = (os.path.realpath(map_yaml.parent), map_yaml.name)  # not the YAML's own link
    seen = os.path.relpath(os.path.abspath(map_yaml), os.path.abspath(world.parent))
    reached = os.path.join(home, seen)
    if (os.path.realpath(os.path.dirname(reached)), os.path.basename(reached)) == target:
        return Path(seen)
    return Path(os.path.relpath(os.path.join(*target), home))
