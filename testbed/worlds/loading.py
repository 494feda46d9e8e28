"""World files: a documented TOML format (``docs/guides/worlds.md``), loaded into a frozen,
validated :class:`~testbed.config.types.World`. Its 2-D footprint is
:func:`testbed.worlds.footprint.world_footprint`;
turning it into PyBullet bodies is :mod:`testbed.sim.scene`'s job.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from testbed.config import resources
from testbed.config.fields import Fields, load_toml, read_params
from testbed.config.keys import MapKeys, PersonKeys, WorldKeys
from testbed.config.types import (
    FURNITURE_DEFAULTS,
    Box,
    Cylinder,
    FrictionZone,
    Furniture,
    Landmark,
    Person,
    Wall,
    World,
)
from testbed.core.errors import ConfigError
from testbed.worlds.footprint import Footprint, obstacle_footprint, with_poles

MAX_COORDINATE_M = 1e4  # [m] how far from the origin a world's bounds may reach
MAX_NAME = 128  # characters of a world's or a zone's name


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
    keys: WorldKeys = read_params(root, WorldKeys)
    name = _label(root, "name", keys.name if keys.name is not None else path.stem)
    lo, hi = keys.bounds.min, keys.bounds.max
    for corner, value in (("min", lo), ("max", hi)):
        for i, v in enumerate(value):
            if abs(v) > MAX_COORDINATE_M:
                raise ConfigError(path, f"bounds.{corner}[{i}]", f"must lie within "
                                  f"+/-{MAX_COORDINATE_M:g} m, not {v:g}")
    if not (hi[0] > lo[0] and hi[1] > lo[1]):
        raise ConfigError(path, "bounds.max", f"must be greater than min {list(lo)} on both "
                          f"axes, not {list(hi)}")
    source_map = _source_map(keys.map, path)
    span = max(hi[0] - lo[0], hi[1] - lo[1])  # [m] no obstacle is longer than twice this

    def where(field: str, value: tuple[float, ...], tol: float = 0.0) -> None:
        if not _inside(value, lo, hi, tol):
            raise ConfigError(path, field, f"{list(value)} lies outside the bounds "
                              f"{list(lo)}-{list(hi)}")

    def length(field: str, value: float, largest: float = 2.0 * span) -> float:
        if value > largest:
            raise ConfigError(path, field, f"must be at most {largest:g} m here, not {value:g}")
        return value

    walls = []
    for i, w in enumerate(keys.walls):
        length(f"walls[{i}].thickness", w.thickness)
        where(f"walls[{i}].from", w.start, w.thickness)
        where(f"walls[{i}].to", w.end, w.thickness)
        if math.dist(w.start, w.end) == 0:
            raise ConfigError(path, f"walls[{i}].to", "must differ from 'from' (a wall needs "
                              "a length)")
        walls.append(Wall(w.start, w.end, w.thickness, w.height))

    boxes = []
    for i, b in enumerate(keys.boxes):
        for j, side in enumerate(b.size):
            if side <= 0:
                raise ConfigError(path, f"boxes[{i}].size[{j}]", f"must be positive, not "
                                  f"{side:g}")
            length(f"boxes[{i}].size[{j}]", side)
        where(f"boxes[{i}].center", b.center)
        boxes.append(Box(b.center, b.size, b.height, math.radians(b.yaw_deg)))

    cylinders = []
    for i, c in enumerate(keys.cylinders):
        length(f"cylinders[{i}].radius", c.radius, span)
        where(f"cylinders[{i}].center", c.center)
        cylinders.append(Cylinder(c.center, c.radius, c.height))

    furniture = []
    for i, item in enumerate(keys.furniture):
        size, leg_radius, height = FURNITURE_DEFAULTS[item.kind]
        size = item.size if item.size is not None else size
        for j, side in enumerate(size):
            if side <= 0:
                raise ConfigError(path, f"furniture[{i}].size[{j}]", f"must be positive, not "
                                  f"{side:g}")
            length(f"furniture[{i}].size[{j}]", side)
        piece = Furniture(item.kind, item.center, math.radians(item.yaw_deg), size,
                          item.leg_radius_m if item.leg_radius_m is not None else leg_radius,
                          item.height_m if item.height_m is not None else height)
        if 2 * piece.leg_radius >= min(size):
            raise ConfigError(path, f"furniture[{i}].leg_radius_m", f"its legs of radius "
                              f"{piece.leg_radius:g} m would meet across a {min(size):g} m "
                              f"side")
        for leg in piece.legs():
            where(f"furniture[{i}].center", leg.center)
        furniture.append(piece)
        cylinders.extend(piece.legs())

    obstacles = obstacle_footprint(lo, hi, walls, boxes, cylinders)
    landmarks: list[Landmark] = []
    seen: dict[int, int] = {}
    for i, m in enumerate(keys.landmarks):
        length(f"landmarks[{i}].radius", m.radius, span)
        if m.id in seen:
            raise ConfigError(path, f"landmarks[{i}].id", f"duplicate landmark id {m.id} "
                              f"(also landmarks[{seen[m.id]}])")
        seen[m.id] = i
        where(f"landmarks[{i}].position", m.position)
        landmarks.append(Landmark(m.id, m.position, m.radius, m.height))
    _check_poles(landmarks, path, obstacles)

    zones: list[FrictionZone] = []
    for i, z in enumerate(keys.zones):
        zone_name = _label(root, f"zones[{i}].name", z.name if z.name is not None else
                           f"zone{i}")
        zmin, zmax = z.min, z.max
        if not (zmax[0] > zmin[0] and zmax[1] > zmin[1]):
            raise ConfigError(path, f"zones[{i}].max", f"must be greater than min "
                              f"{list(zmin)} on both axes")
        where(f"zones[{i}].min", zmin)
        where(f"zones[{i}].max", zmax)
        for j, other in enumerate(zones):
            if (zmin[0] < other.max[0] and other.min[0] < zmax[0]
                    and zmin[1] < other.max[1] and other.min[1] < zmax[1]):
                raise ConfigError(path, f"zones[{i}].min", f"zone {zone_name!r} overlaps zone "
                                  f"{other.name!r} (zones[{j}])")
        zones.append(FrictionZone(zone_name, zmin, zmax, z.friction))
    people = read_people(root, keys.people, lo, hi, with_poles(obstacles, landmarks))
    return World(name, keys.description, path, lo, hi, keys.floor.friction, tuple(walls),
                 tuple(boxes), tuple(cylinders), tuple(landmarks), tuple(zones), source_map,
                 tuple(furniture), people)


def read_people(f: Fields, keys: tuple[PersonKeys, ...], lo: tuple[float, float],
                hi: tuple[float, float], footprint: Footprint,
                first: int = 0) -> tuple[Person, ...]:
    """``[[people]]`` of a world or scenario file ``f``, each walking inside the bounds
    ``lo``-``hi`` and clear of every obstacle and pole of ``footprint`` (their legs never
    pass through one); ``first``: how many people come before these (their default names go
    on from there)."""
    people = []
    for i, k in enumerate(keys):
        if len(k.waypoints) < 2:
            raise f.error(f"people[{i}].waypoints", f"needs at least two points, not "
                          f"{len(k.waypoints)}")
        for j, point in enumerate(k.waypoints):
            if not _inside(point, lo, hi):
                raise f.error(f"people[{i}].waypoints[{j}]", f"{list(point)} lies outside the "
                              f"bounds {list(lo)}-{list(hi)}")
            if j and math.dist(point, k.waypoints[j - 1]) == 0:
                raise f.error(f"people[{i}].waypoints[{j}]", "must differ from the point "
                              "before (a walk needs a length)")
        name = _label(f, f"people[{i}].name", k.name if k.name is not None
                      else f"person{first + i}")
        person = Person(name, k.waypoints, k.speed_m_s, k.speed_variation_pct / 100.0,
                        k.start_s, k.start_jitter_s, k.pause_s, k.loop, k.leg_radius_m)
        walked = list(k.waypoints) + ([k.waypoints[0]] if k.loop else [])
        for j, (a, b) in enumerate(itertools.pairwise(walked)):
            steps = max(2, math.ceil(math.dist(a, b) / 0.02) + 1)
            line = np.linspace(a, b, steps)
            clearance = footprint.distance(line)
            worst = int(np.argmin(clearance))
            if clearance[worst] < person.half_width:
                x, y = line[worst]
                raise f.error(f"people[{i}].waypoints[{(j + 1) % len(k.waypoints)}]",
                              f"the walk to it passes within {max(clearance[worst], 0.0):.3f} m "
                              f"of an obstacle or pole at ({x:.2f}, {y:.2f}), closer than "
                              f"the person's half width ({person.half_width:.2f} m)")
        people.append(person)
    return tuple(people)


def _check_poles(landmarks: list[Landmark], path: Path, obstacles: Footprint) -> None:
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
    for j, pole in enumerate(landmarks):
        if clearance[j] < pole.radius:
            raise ConfigError(path, f"landmarks[{j}].position",
                              f"landmark {pole.id} at {list(pole.position)} lies inside "
                              f"or touches a wall or obstacle (clearance {clearance[j]:.3f} m < "
                              f"radius {pole.radius:g} m)")
        if j in overlaps:
            other = landmarks[overlaps[j]]
            raise ConfigError(path, f"landmarks[{j}].position",
                              f"landmark {pole.id} overlaps landmark {other.id} "
                              f"(landmarks[{overlaps[j]}])")


def world_files_read(world: World) -> list[tuple[str, Path]]:
    """The files a world is read from, what each is and its path: its own, and the map (YAML
    and image) it was imported from, if any."""
    from testbed.worlds.occupancy import map_image

    files = [("the world file", world.path)]
    if world.source_map is not None:
        files.append(("the world's map", world.source_map))
        image = map_image(world.source_map)
        if image is not None:
            files.append(("the world's map image", image))
    return files


def _source_map(keys: MapKeys, path: Path) -> Path | None:
    """``[map] yaml``: the map_server map the world was imported from (shown in its
    recordings), relative to the world file."""
    if keys.yaml is None:
        return None
    source = (path.parent / keys.yaml) if not Path(keys.yaml).is_absolute() else Path(keys.yaml)
    if not source.is_file():
        raise ConfigError(path, "map.yaml", f"no such map file: {source}")
    return source
