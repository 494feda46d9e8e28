"""World files: a documented TOML format (README, "Worlds"), loaded into a frozen, validated
:class:`~testbed.config.types.World`. Its 2-D footprint is
:func:`testbed.worlds.footprint.world_footprint`;
turning it into PyBullet bodies is :mod:`testbed.sim.scene`'s job.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from testbed.config import resources
from testbed.config.fields import Fields, load_toml
from testbed.config.types import Box, Cylinder, FrictionZone, Landmark, Wall, World
from testbed.worlds.footprint import Footprint, obstacle_footprint

DEFAULT_WALL_THICKNESS = 0.05  # [m]
DEFAULT_HEIGHT = 0.3  # [m] walls, boxes, cylinders and landmark poles
DEFAULT_LANDMARK_RADIUS = 0.02  # [m]
MAX_COORDINATE_M = 1e4  # [m] how far from the origin a world's bounds may reach
MAX_HEIGHT_M = 100.0  # [m]
MAX_NAME = 128  # characters of a world's or a zone's name


def _read_bounds(root: Fields) -> tuple[tuple[float, float], tuple[float, float]]:
    bounds = root.table("bounds", required=True)
    lo = bounds.vector("min", 2)
    hi = bounds.vector("max", 2)
    bounds.finish()
    for key, corner in (("min", lo), ("max", hi)):
        for i, v in enumerate(corner):
            if abs(v) > MAX_COORDINATE_M:
                raise bounds.error(f"{key}[{i}]", f"must lie within +/-{MAX_COORDINATE_M:g} m, "
                                   f"not {v:g}")
    if not (hi[0] > lo[0] and hi[1] > lo[1]):
        raise bounds.error("max", f"must be greater than min {list(lo)} on both axes, "
                           f"not {list(hi)}")
    return (lo[0], lo[1]), (hi[0], hi[1])


def _label(f: Fields, key: str, value: str) -> str:
    """A name the results, the recording and the terminal show: 1 to :data:`MAX_NAME`
    printable characters (no NUL, no line breaks, no terminal escapes)."""
    if not value.isprintable() or not 0 < len(value) <= MAX_NAME:
        raise f.error(key, f"{value[:40]!r} must be 1 to {MAX_NAME} printable characters")
    return value


def _inside(point: tuple[float, ...], lo: tuple[float, float], hi: tuple[float, float],
            tol: float = 0.0) -> bool:
    return all(lo[i] - tol <= point[i] <= hi[i] + tol for i in range(2))


def load_world(source: str | os.PathLike[str]) -> World:
    """Read and validate a world file; any problem is a one-line ConfigError. ``source`` is a
    path, or a ``str`` that is a shipped world's name (``"office"``) or a path (it ends in
    ``.toml`` or holds a separator; relative to the working directory)."""
    path = (resources.resolve("world", source, Path.cwd()) if isinstance(source, str)
            else Path(source))
    return world_from_document(load_toml(path), path)


def world_from_document(document: dict[str, Any], path: Path) -> World:
    """Validate a world's parsed TOML (``path``: the file it came from, or that made it)."""
    root = Fields(document, path)
    name = _label(root, "name", root.string("name", path.stem))
    description = root.string("description", "")
    lo, hi = _read_bounds(root)
    floor = root.table("floor")
    floor_friction = floor.number("friction", 0.8, positive=True)
    floor.finish()
    source_map = _read_source_map(root.table("map"), path)

    def where(f: Fields, key: str, value: tuple[float, ...], tol: float = 0.0) -> None:
        if not _inside(value, lo, hi, tol):
            raise f.error(key, f"{list(value)} lies outside the bounds {list(lo)}-{list(hi)}")

    span = max(hi[0] - lo[0], hi[1] - lo[1])  # [m] no obstacle is longer than twice this

    def length(f: Fields, key: str, value: float, largest: float = 2.0 * span) -> float:
        if value > largest:
            raise f.error(key, f"must be at most {largest:g} m here, not {value:g}")
        return value

    walls = []
    for f in root.tables("walls"):
        start, end = f.vector("from", 2), f.vector("to", 2)
        thickness = length(f, "thickness", f.number("thickness", DEFAULT_WALL_THICKNESS,
                                                    positive=True))
        height = f.number("height", DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M)
        f.finish()
        where(f, "from", start, thickness)
        where(f, "to", end, thickness)
        if math.dist(start, end) == 0:
            raise f.error("to", "must differ from 'from' (a wall needs a length)")
        walls.append(Wall((start[0], start[1]), (end[0], end[1]), thickness, height))

    boxes = []
    for f in root.tables("boxes"):
        center, size = f.vector("center", 2), f.vector("size", 2)
        for i, s in enumerate(size):
            if s <= 0:
                raise f.error(f"size[{i}]", f"must be positive, not {s:g}")
            length(f, f"size[{i}]", s)
        height = f.number("height", DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M)
        yaw = math.radians(f.number("yaw_deg", 0.0, minimum=-360.0, maximum=360.0))
        f.finish()
        where(f, "center", center)
        boxes.append(Box((center[0], center[1]), (size[0], size[1]), height, yaw))

    cylinders = []
    for f in root.tables("cylinders"):
        center = f.vector("center", 2)
        radius = length(f, "radius", f.number("radius", positive=True), span)
        height = f.number("height", DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M)
        f.finish()
        where(f, "center", center)
        cylinders.append(Cylinder((center[0], center[1]), radius, height))

    obstacles = obstacle_footprint(lo, hi, walls, boxes, cylinders)
    landmarks: list[Landmark] = []
    tables: list[Fields] = []
    seen: dict[int, int] = {}
    for i, f in enumerate(root.tables("landmarks")):
        ident = f.integer("id", minimum=0)
        position = f.vector("position", 2)
        radius = length(f, "radius", f.number("radius", DEFAULT_LANDMARK_RADIUS, positive=True),
                        span)
        height = f.number("height", DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M)
        f.finish()
        if ident in seen:
            raise f.error("id", f"duplicate landmark id {ident} (also landmarks[{seen[ident]}])")
        seen[ident] = i
        where(f, "position", position)
        landmarks.append(Landmark(ident, (position[0], position[1]), radius, height))
        tables.append(f)
    _check_poles(landmarks, tables, obstacles)

    zones: list[FrictionZone] = []
    for i, f in enumerate(root.tables("zones")):
        zone_name = _label(f, "name", f.string("name", f"zone{i}"))
        zmin, zmax = f.vector("min", 2), f.vector("max", 2)
        friction = f.number("friction", positive=True)
        f.finish()
        if not (zmax[0] > zmin[0] and zmax[1] > zmin[1]):
            raise f.error("max", f"must be greater than min {list(zmin)} on both axes")
        where(f, "min", zmin)
        where(f, "max", zmax)
        for j, other in enumerate(zones):
            if (zmin[0] < other.max[0] and other.min[0] < zmax[0]
                    and zmin[1] < other.max[1] and other.min[1] < zmax[1]):
                raise f.error("min", f"zone {zone_name!r} overlaps zone {other.name!r} "
                              f"(zones[{j}])")
        zones.append(FrictionZone(zone_name, (zmin[0], zmin[1]), (zmax[0], zmax[1]), friction))
    root.finish()
    return World(name, description, path, lo, hi, floor_friction, tuple(walls), tuple(boxes),
                 tuple(cylinders), tuple(landmarks), tuple(zones), source_map)


def _check_poles(landmarks: list[Landmark], tables: list[Fields],
                 obstacles: Footprint) -> None:
    """No pole inside or touching an obstacle, none overlapping another: the first one in the
    file's order that does is the error (all of them measured at once: a generated or imported
    world has thousands)."""
    if not landmarks:
        return
    positions = np.array([m.position for m in landmarks], dtype=float)
    radii = np.array([m.radius for m in landmarks])
    clearance = obstacles.distance(positions)
    overlaps: dict[int, int] = {}  # a pole -> the first earlier one it overlaps
    for a, b in sorted(cKDTree(positions).query_pairs(2.0 * float(radii.max()))):
        i, j = min(a, b), max(a, b)
        if math.dist(landmarks[i].position, landmarks[j].position) < radii[i] + radii[j]:
            overlaps[j] = min(overlaps.get(j, i), i)
    for j, (pole, f) in enumerate(zip(landmarks, tables, strict=True)):
        if clearance[j] < pole.radius:
            raise f.error("position", f"landmark {pole.id} at {list(pole.position)} lies inside "
                          f"or touches a wall or obstacle (clearance {clearance[j]:.3f} m < "
                          f"radius {pole.radius:g} m)")
        if j in overlaps:
            other = landmarks[overlaps[j]]
            raise f.error("position", f"landmark {pole.id} overlaps landmark {other.id} "
                          f"(landmarks[{overlaps[j]}])")


def _read_source_map(f: Fields, path: Path) -> Path | None:
    """``[map] yaml``: the map_server map the world was imported from (shown in its
    recordings), relative to the world file."""
    if not f.has("yaml"):
        f.finish()
        return None
    name = f.string("yaml")
    f.finish()
    source = (path.parent / name) if not Path(name).is_absolute() else Path(name)
    if not source.is_file():
        raise f.error("yaml", f"no such map file: {source}")
    return source
