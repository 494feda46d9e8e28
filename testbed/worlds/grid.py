"""Every world as an occupancy grid, and the likelihood field a scan is weighed against.

- **The grid** (:func:`world_grid`): a world imported from a ROS map is its map's own grid, as
  map_io read it. A world written in TOML is rasterised at the resolution a scenario asks
  (``[estimators] map_resolution_m``): a cell is occupied if a wall, a box, a cylinder, a
  piece of furniture's leg or a landmark pole comes nearer than half a cell to its centre, free
  otherwise.
  People are not in it: a map holds what stays.
- **The likelihood field** (:func:`likelihood_field`): for each cell, the distance [m] from its
  centre to the nearest occupied cell's centre (an exact Euclidean distance transform), capped
  at ``max_distance``. It is what the likelihood-field sensor model reads at each beam's end
  point. Unknown cells seed no distance: only what the map says is there attracts a beam.

Both are computed once per world and resolution and kept (:func:`world_grid` and
:meth:`OccupancyGrid.field` cache them), so the estimators of a run, and every run of a sweep
in one process, share one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from testbed.config.types import DEFAULT_MAP_RESOLUTION, World
from testbed.worlds.footprint import (
    Circle,
    Rectangle,
    circle_distance,
    rectangle_distance,
    world_footprint,
)
from testbed.worlds.occupancy import FREE, OCCUPIED, read_map

MAX_GRID_CELLS = 25_000_000  # as many as an imported map may have


@dataclass(frozen=True, eq=False)
class LikelihoodField:
    """Distance [m] from each cell's centre to the nearest occupied cell's, capped."""

    distance: NDArray[np.float64]  # (rows, cols), row 0 at the bottom
    resolution: float  # [m]
    origin: tuple[float, float]  # [m] the lower-left corner of cell (0, 0)
    max_distance: float  # [m] the cap, and the distance of any point off the grid

    def __post_init__(self) -> None:
        # the field with a border of max_distance all round, so that a lookup clips its index
        # into it instead of testing each point for being on the grid
        object.__setattr__(self, "_padded", np.pad(self.distance, 1,
                                                   constant_values=self.max_distance).ravel())

    def at(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """The field at the points ``(x, y)`` [m] (arrays of one shape): each one's cell's
        value, ``max_distance`` off the grid (and for a point that is not finite)."""
        rows, cols = self.distance.shape
        inverse = 1.0 / self.resolution
        with np.errstate(invalid="ignore"):
            i = np.floor((x - self.origin[0]) * inverse).astype(np.int64)
            j = np.floor((y - self.origin[1]) * inverse).astype(np.int64)
        np.clip(i + 1, 0, cols + 1, out=i)
        np.clip(j + 1, 0, rows + 1, out=j)
        values: NDArray[np.float64] = self._padded[j * (cols + 2) + i]  # type: ignore[attr-defined]
        return values


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A 2-D occupancy grid: -1 unknown, 0 free .. 100 occupied, row 0 at the bottom."""

    cells: NDArray[np.int8]  # (rows, cols)
    resolution: float  # [m] a cell's side
    origin: tuple[float, float]  # [m] the lower-left corner of cell (0, 0)
    _fields: dict[float, LikelihoodField] = field(default_factory=dict, repr=False)

    @property
    def occupied(self) -> NDArray[np.bool_]:
        """The cells an obstacle fills (AMCL's: a value of 100; unknown and in-between cells
        are not obstacles)."""
        return self.cells == OCCUPIED

    @property
    def free(self) -> NDArray[np.bool_]:
        """The cells known free (value 0): where a robot may be."""
        return self.cells == FREE

    def centres(self, flat: NDArray[np.int64]) -> NDArray[np.float64]:
        """The centres [m] (k, 2) of the cells of flat indices ``flat``."""
        cols = self.cells.shape[1]
        return np.column_stack([self.origin[0] + (flat % cols + 0.5) * self.resolution,
                                self.origin[1] + (flat // cols + 0.5) * self.resolution])

    def field(self, max_distance: float) -> LikelihoodField:
        """The likelihood field capped at ``max_distance`` [m], computed once and kept."""
        found = self._fields.get(max_distance)
        if found is None:
            found = likelihood_field(self, max_distance)
            self._fields[max_distance] = found
        return found


def likelihood_field(grid: OccupancyGrid, max_distance: float) -> LikelihoodField:
    """The distance [m] from each cell's centre to the nearest occupied cell's centre, capped
    at ``max_distance`` (everywhere, if no cell is occupied)."""
    occupied = grid.occupied
    if not occupied.any():
        distance = np.full(grid.cells.shape, float(max_distance))
    else:
        distance = np.minimum(distance_transform_edt(~occupied) * grid.resolution,
                              max_distance)
    return LikelihoodField(np.ascontiguousarray(distance, dtype=float), grid.resolution,
                           grid.origin, float(max_distance))


def rasterised(world: World, resolution: float) -> OccupancyGrid:
    """A TOML world's obstacles and poles on a grid of ``resolution`` [m] over its bounds: a
    cell is occupied where something comes nearer than half a cell to its centre."""
    lo, hi = world.bounds_min, world.bounds_max
    cols = max(1, math.ceil((hi[0] - lo[0]) / resolution - 1e-9))
    rows = max(1, math.ceil((hi[1] - lo[1]) / resolution - 1e-9))
    if rows * cols > MAX_GRID_CELLS:
        raise ValueError(f"a grid of {rows} x {cols} cells is more than {MAX_GRID_CELLS:,}: "
                         "choose a coarser map_resolution_m")
    cells = np.full((rows, cols), FREE, dtype=np.int8)
    footprint = world_footprint(world)
    half = 0.5 * resolution
    shapes: list[Rectangle | Circle] = [*footprint.rectangles, *footprint.circles]
    for shape in shapes:
        if isinstance(shape, Rectangle):
            corners = shape.corners()
            low, high = corners.min(axis=0), corners.max(axis=0)
        else:
            low = np.asarray(shape.center) - shape.radius
            high = np.asarray(shape.center) + shape.radius
        i0, j0 = np.floor((low - half - np.asarray(lo)) / resolution).astype(int)
        i1, j1 = np.ceil((high + half - np.asarray(lo)) / resolution).astype(int)
        i0, j0, i1, j1 = max(i0, 0), max(j0, 0), min(i1, cols), min(j1, rows)
        if i0 >= i1 or j0 >= j1:
            continue
        x = lo[0] + (np.arange(i0, i1) + 0.5) * resolution
        y = lo[1] + (np.arange(j0, j1) + 0.5) * resolution
        points = np.stack(np.meshgrid(x, y), axis=-1).reshape(-1, 2)
        distance = (rectangle_distance(shape, points) if isinstance(shape, Rectangle)
                    else circle_distance(shape, points))
        window = cells[j0:j1, i0:i1]
        window[(distance < half - 1e-9).reshape(window.shape)] = OCCUPIED
    return OccupancyGrid(cells, resolution, lo)


@functools.lru_cache(maxsize=4)  # a field of a 30 m world at 1 cm is 72 MB
def world_grid(world: World, resolution: float = DEFAULT_MAP_RESOLUTION) -> OccupancyGrid:
    """The world's occupancy grid: its map's own, if it was imported from one, else the world
    rasterised at ``resolution`` [m]. Kept per world and resolution."""
    if world.source_map is not None:
        source = read_map(world.source_map)
        return OccupancyGrid(source.cells, source.resolution, source.origin)
    return rasterised(world, resolution)

