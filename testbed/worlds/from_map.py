"""A world from an occupancy grid: the cells that block become boxes, landmark poles go in
the free space by rule (``testbed worlds import``; the generated worlds too).

- **Blocked cells**: occupied ones (in ``scale`` and ``raw`` maps any value above 0: a robot
  never drives where the map thinks there may be something), and unknown ones unless
  ``unknown = "free"``.
- **Boxes**: each row's runs of blocked cells, merged with the runs of the rows above that span
  the same columns, then side by side where two have the same rows: at most one box per run
  of the map, far fewer on walls and blocks. More than :data:`MAX_BOXES` is an error.
- **Bounds**: the map's extent.
- **Poles**: in free cells at least ``clearance_m`` from anything blocked and from the edge of
  the map (so that a robot passes a pole with room on its other side), ``spacing_m`` apart at
  least: with ``landmarks = "skeleton"`` along the medial axis of the free space (the ridge of
  its distance transform; the widest places first), with ``"grid"`` on a grid aligned to the
  map's corner, with ``"none"`` none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from testbed.config.toml_writer import toml_text
from testbed.worlds.occupancy import FREE, UNKNOWN

LANDMARK_RULES = ("skeleton", "grid", "none")
UNKNOWN_AS = ("occupied", "free")
MAX_BOXES = 5000  # PyBullet bodies: a world of more loads and casts rays slowly
MAX_LANDMARKS = 5000
MAX_GRID_POINTS = 1_000_000  # the grid rule's candidate places, most of them in the free space
POLE_RADIUS = 0.02  # [m] the shipped worlds' poles
BOX_HEIGHT = 0.3  # [m]


@dataclass(frozen=True)
class GridWorld:
    """The geometry a grid makes, in metres: boxes as (centre x, centre y, size x, size y)."""

    bounds_min: tuple[float, float]
    bounds_max: tuple[float, float]
    boxes: list[tuple[float, float, float, float]]
    landmarks: list[tuple[float, float]]
    free_cells: int


class GridError(ValueError):
    """A grid that makes no world (no free cell, too many boxes); the message says why."""


def blocked_cells(cells: NDArray[np.int8], unknown: str = "occupied") -> NDArray[np.bool_]:
    """Which cells block the robot: anything not free, unknown ones as ``unknown`` says."""
    blocked = cells != FREE
    if unknown == "free":
        blocked &= cells != UNKNOWN
    return blocked


def rectangles(blocked: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Rectangles (row0, col0, rows, cols) covering exactly the True cells of ``blocked``:
    runs along each row, merged upwards where the next row has the same run, then merged
    sideways where two rectangles share their rows and touch."""
    open_runs: dict[tuple[int, int], int] = {}  # (col0, col1) -> the row it began on
    done: list[tuple[int, int, int, int]] = []
    rows = blocked.shape[0]
    for r in range(rows + 1):
        runs: set[tuple[int, int]] = set()
        if r < rows:
            line = np.concatenate([[False], blocked[r], [False]])
            edges = np.flatnonzero(line[1:] != line[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for run in [run for run in open_runs if run not in runs]:
            began = open_runs.pop(run)
            done.append((began, run[0], r - began, run[1] - run[0]))
        for run in runs:
            open_runs.setdefault(run, r)
    # sideways: the same rows, touching columns
    by_rows: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for row0, col0, n_rows, n_cols in done:
        by_rows.setdefault((row0, n_rows), []).append((col0, n_cols))
    merged = []
    for (row0, n_rows), spans in by_rows.items():
        spans.sort()
        col0, width = spans[0]
        for c, w in spans[1:]:
            if c == col0 + width:
                width += w
            else:
                merged.append((row0, col0, n_rows, width))
                col0, width = c, w
        merged.append((row0, col0, n_rows, width))
    return sorted(merged)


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
    boxes = [(x0 + (c + 0.5 * w) * resolution, y0 + (r + 0.5 * h) * resolution,
              w * resolution, h * resolution) for r, c, h, w in rectangles(blocked)]
    if len(boxes) > MAX_BOXES:
        raise GridError(f"the map makes {len(boxes)} boxes, more than {MAX_BOXES}: a map that "
                        "ragged would load and cast rays slowly (clean it, or save it coarser)")
    poles = place_landmarks(blocked, resolution, landmarks, spacing_m, clearance_m)
    if len(poles) > MAX_LANDMARKS:
        raise GridError(f"more than {MAX_LANDMARKS} landmarks at that spacing: choose a "
                        "larger --spacing")
    rows, cols = cells.shape
    return GridWorld((x0, y0), (x0 + cols * resolution, y0 + rows * resolution), boxes,
                     [(x0 + (c + 0.5) * resolution, y0 + (r + 0.5) * resolution)
                      for r, c in poles], free)


def world_text(world: GridWorld, name: str, description: str, comment: str,
               friction: float = 0.8, source_map: Path | None = None) -> str:
    """The world file of a :class:`GridWorld`: its bounds, floor, boxes and poles (and, with
    ``source_map``, the map it came from, as a path relative to the world file)."""
    def metres(value: float) -> float:
        return round(value, 6)

    root: dict[str, Any] = {"name": name, "description": description}
    tables: dict[str, dict[str, Any]] = {
        "bounds": {"min": [metres(v) for v in world.bounds_min],
                   "max": [metres(v) for v in world.bounds_max]},
        "floor": {"friction": float(friction)}}
    if source_map is not None:
        tables["map"] = {"yaml": source_map.as_posix()}
    arrays = {
        "boxes": [{"center": [metres(cx), metres(cy)], "size": [metres(sx), metres(sy)],
                   "height": BOX_HEIGHT} for cx, cy, sx, sy in world.boxes],
        "landmarks": [{"id": i, "position": [metres(x), metres(y)], "radius": POLE_RADIUS}
                      for i, (x, y) in enumerate(world.landmarks, start=1)]}
    return toml_text(comment, root, tables, arrays)
