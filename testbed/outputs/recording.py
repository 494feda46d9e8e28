"""Rerun recordings of runs and worlds: the one module that imports rerun.

Entity paths follow the frame tree: ``world/map/...`` holds the static geometry,
``world/robot`` carries the true pose over the ``sim_time`` timeline (the robot's model and
its landmark observations are its children), ``world/<estimator>/...`` each estimate, and
``world/lidar/rays`` each scan; ``diagnostics/<estimator>/<key>`` holds whatever each
estimator reports of itself. A scenario's faults are on the timeline (``faults/log``: a line
where each begins and ends, and ``faults/active/<fault>``: 1 while it lasts) and in the world
(``world/faults/<fault>``: where it struck and the true path while it lasted; a kidnap's
jump; a false return of the lidar in white), with each relocalisation of the in-loop
estimator (``world/relocalised``). Whole paths are logged as static lines as well, so a
recording reads well at a glance once the run is over.

A run's recording streams while the run runs (:class:`RunRecorder`): every ``CHUNK_TICKS``
completed ticks go out as columns (``send_columns``: under 1 us a row, against 100-270 us for
a ``log`` call: ``docs/development.md``), with the scans, plans and diagnostics made
meanwhile, to a file, to a viewer, or both. The file is written beside its name and renamed
onto it when the recording stops, so it is always whole: a run that fails or is interrupted
leaves the recording of what happened until then.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

# Rerun's own log lines (a full disk's, coloured, several) would reach the user beside the
# testbed's one line about it; RUST_LOG set by the user still holds
os.environ.setdefault("RUST_LOG", "off")
import rerun as rr
import rerun.blueprint as rrb

from testbed.config.types import (
    DEFAULT_MAP_RESOLUTION,
    FURNITURE_TOP_M,
    WHEELS,
    Fault,
    Scenario,
    World,
)
from testbed.core import palette
from testbed.core.geometry import quaternion_from_yaw
from testbed.core.network import RERUN_VIEWER_PORT, rerun_viewer_url
from testbed.evaluation.coverage import Coverage
from testbed.evaluation.metrics import nees, pose_errors
from testbed.evaluation.summary import ReplaySummary, RunSummary
from testbed.loop.estimation import Cloud, DiagnosticSeries, Pairing
from testbed.loop.navigation import PlanRecord
from testbed.loop.replay import ReplayResult
from testbed.loop.run import ClosedLoop
from testbed.loop.trace import RunResult, estimator_colours
from testbed.outputs.export import atomic_path, temporary_beside
from testbed.outputs.legends import LegendPlace, place_legends
from testbed.outputs.report import robot_line, watchdog_lines
from testbed.planning.cspace import ConfigurationSpace, inflated_outlines
from testbed.sensors.lidar import ScanRecord
from testbed.sim.people import BODY_RADIUS_M, LEG_HEIGHT_M, Walk, legs_at, pose_at
from testbed.worlds.footprint import rectangle_of
from testbed.worlds.grid import LikelihoodField, OccupancyGrid, world_grid

TIMELINE = "sim_time"
DRAWN_GRID_CELLS = 4_000_000  # a world's occupancy grid in a recording: 20 x 20 m at 1 cm
FLOOR_Z = 0.001  # [m] flat things sit just above the floor so that they stay visible
PATH_Z = 0.05  # [m] trajectories are drawn at lidar height
FIELD_Z = 0.01  # [m] a likelihood field, over the occupancy grid


def _flat(points: np.ndarray, z: float) -> np.ndarray:
    """Points (..., 2) or more, on the plane at height ``z``: (..., 3). A batch of strips
    (k, n, 2) becomes one array (k, n, 3), which Rerun converts in one go (a list of k
    arrays it converts one by one: 40 ms for a tree of 4000 edges instead of 1 ms)."""
    flat = np.empty((*points.shape[:-1], 3))
    flat[..., :2] = points[..., :2]
    flat[..., 2] = z
    return flat


def covariance_ellipses(covariances: np.ndarray, sigmas: float = 2.0) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Half sizes (k, 3) and quaternions (k, 4) of the ``sigmas``-sigma ellipses of the
    position covariances in (k, 3, 3), flat ellipsoids for the 3-D view."""
    values, vectors = np.linalg.eigh(covariances[:, :2, :2])
    half = sigmas * np.sqrt(np.clip(values, 0.0, None))
    yaw = np.arctan2(vectors[:, 1, 1], vectors[:, 0, 1])  # direction of the major axis
    half_sizes = np.column_stack([half[:, 1], half[:, 0], np.full(len(half), 1e-4)])
    return half_sizes, quaternion_from_yaw(yaw)


def log_world(rec: rr.RecordingStream, world: World,
              landmark_colours: Sequence[palette.Colour] | None = None,
              map_resolution: float = DEFAULT_MAP_RESOLUTION) -> None:
    """The world's static geometry under ``world/map``, with its occupancy grid (its map's
    own, or the world rasterised at ``map_resolution`` [m]); the poles each in its colour of
    ``landmark_colours`` (in the world's order; default: all the landmarks' colour)."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    (x0, y0), (x1, y1) = world.bounds_min, world.bounds_max
    rec.log("world/map/bounds", rr.LineStrips3D(
        [[[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]]],
        colors=[palette.BOUNDS], radii=0.005), static=True)
    for key, items, colour in (("walls", world.walls, palette.WALL),
                               ("boxes", world.boxes, palette.OBSTACLE)):
        if not items:
            continue
        rects = [rectangle_of(item) for item in items]
        heights = np.array([item.height for item in items])
        rec.log(f"world/map/{key}", rr.Boxes3D(
            centers=[(*r.center, h / 2) for r, h in zip(rects, heights, strict=True)],
            half_sizes=[(*r.half_extents, h / 2) for r, h in zip(rects, heights, strict=True)],
            quaternions=quaternion_from_yaw(np.array([r.yaw for r in rects])),
            colors=[colour], fill_mode="solid"), static=True)
    if world.cylinders:
        rec.log("world/map/cylinders", rr.Cylinders3D(
            lengths=[c.height for c in world.cylinders], radii=[c.radius for c in world.cylinders],
            centers=[(*c.center, c.height / 2) for c in world.cylinders],
            colors=[palette.OBSTACLE], fill_mode="solid"), static=True)
    if world.furniture:  # the seats and tops (the legs are among the cylinders)
        top = FURNITURE_TOP_M / 2
        rec.log("world/map/furniture", rr.Boxes3D(
            centers=[(*f.center, f.height + top) for f in world.furniture],
            half_sizes=[(f.size[0] / 2 + 2 * f.leg_radius, f.size[1] / 2 + 2 * f.leg_radius, top)
                        for f in world.furniture],
            quaternions=quaternion_from_yaw(np.array([f.yaw for f in world.furniture])),
            labels=[f.kind for f in world.furniture], show_labels=False,
            colors=[palette.OBSTACLE], fill_mode="solid"), static=True)
    if world.landmarks:
        rec.log("world/map/landmarks", rr.Cylinders3D(
            lengths=[m.height for m in world.landmarks], radii=[m.radius for m in world.landmarks],
            centers=[(*m.position, m.height / 2) for m in world.landmarks],
            labels=[f"L{m.id}" for m in world.landmarks], show_labels=False,
            colors=[palette.LANDMARK] if landmark_colours is None else list(landmark_colours),
            fill_mode="solid"), static=True)
    (x0, y0), (x1, y1) = world.bounds_min, world.bounds_max
    # drawn at most DRAWN_GRID_CELLS: a larger world's grid coarser
    drawn = max(map_resolution, math.sqrt((x1 - x0) * (y1 - y0) / DRAWN_GRID_CELLS))
    log_occupancy(rec, world_grid(world, drawn))
    if world.zones:
        rec.log("world/map/zones", rr.Boxes3D(
            mins=[(*z.min, 0.0) for z in world.zones],
            sizes=[(z.max[0] - z.min[0], z.max[1] - z.min[1], FLOOR_Z) for z in world.zones],
            labels=[f"{z.name} (friction {z.friction:g})" for z in world.zones],
            colors=[palette.ZONE_RGBA], fill_mode="solid"), static=True)


def log_occupancy(rec: rr.RecordingStream, grid: OccupancyGrid) -> None:
    """A world's occupancy grid on the floor under its geometry (``world/map/occupancy``), in
    RViz's map colours: free white, occupied black, unknown grey-green."""
    rows, cols = grid.cells.shape
    rec.log("world/map/occupancy", rr.GridMap(
        data=np.ascontiguousarray(grid.cells[::-1]).view(np.uint8).tobytes(),  # top row first
        format=rr.components.ImageFormat(width=cols, height=rows, color_model="L",
                                         channel_datatype="U8"),
        cell_size=grid.resolution, translation=[grid.origin[0], grid.origin[1], FLOOR_Z / 2],
        colormap=rr.components.Colormap.RvizMap), static=True)


def log_likelihood_field(rec: rr.RecordingStream, name: str, field: LikelihoodField) -> None:
    """An estimator's likelihood field over the map (``map/NAME/likelihood_field``, shown on
    the map tab only): bright where a beam's end is near an obstacle, dark at the cap."""
    rows, cols = field.distance.shape
    shade = np.rint(255.0 * (1.0 - field.distance / field.max_distance)).astype(np.uint8)
    rec.log(f"world/likelihood_field/{name}", rr.GridMap(
        data=np.ascontiguousarray(shade[::-1]).tobytes(),
        format=rr.components.ImageFormat(width=cols, height=rows, color_model="L",
                                         channel_datatype="U8"),
        cell_size=field.resolution, translation=[field.origin[0], field.origin[1], FIELD_Z],
        opacity=0.7, colormap=rr.components.Colormap.Inferno), static=True)


def weight_colours(weights: NDArray[np.float64]) -> NDArray[np.uint8]:
    """A colour for each particle's weight against the heaviest: dark blue through green to
    yellow (Viridis' ends and middle)."""
    top = float(np.max(weights)) if len(weights) else 1.0
    share = np.sqrt(np.clip(weights / top if top > 0 else weights, 0.0, 1.0))[:, None]
    low, mid, high = (np.array(c, dtype=float) for c in ((68, 1, 84), (33, 145, 140),
                                                         (253, 231, 37)))
    colour = np.where(share < 0.5, low + (mid - low) * 2 * share,
                      mid + (high - mid) * (2 * share - 1))
    return np.rint(colour).astype(np.uint8)


def log_clouds(rec: rr.RecordingStream, name: str, clouds: Sequence[Cloud]) -> None:
    """A sampling estimator's particles after each scan (``world/NAME/particles``,
    coloured by weight, each with a short stroke along its heading) and the beams it weighed
    (``.../beams``)."""
    if not clouds:
        return
    index = [rr.TimeColumn(TIMELINE, duration=[c.t for c in clouds])]
    points = np.concatenate([np.column_stack([c.particles[:, :2],
                                              np.full(len(c.particles), PATH_Z)])
                             for c in clouds])
    colours = np.concatenate([weight_colours(c.weights) for c in clouds])
    sizes = [len(c.particles) for c in clouds]
    rec.send_columns(f"world/{name}/particles", indexes=index,
                     columns=rr.Points3D.columns(positions=points,
                                                 radii=np.full(len(points), 0.004),
                                                 colors=colours).partition(sizes))
    heading = np.concatenate([c.particles[:, 2] for c in clouds])
    tips = points + 0.02 * np.column_stack([np.cos(heading), np.sin(heading),
                                            np.zeros(len(heading))])
    rec.send_columns(f"world/{name}/headings", indexes=index,
                     columns=rr.LineStrips3D.columns(
                         strips=np.stack([points, tips], axis=1),
                         radii=np.full(len(points), 0.0008), colors=colours).partition(sizes))
    beams = np.concatenate([np.concatenate([c.beams, np.full((*c.beams.shape[:2], 1), PATH_Z)],
                                           axis=2) for c in clouds])
    rec.send_columns(f"world/{name}/beams", indexes=index,
                     columns=rr.LineStrips3D.columns(
                         strips=beams, radii=np.full(len(beams), 0.001),
                         colors=np.tile(palette.BEAM_RGBA, (len(beams), 1)),
                     ).partition([len(c.beams) for c in clouds]))


WHEEL_JOINTS = ("left_wheel_joint", "right_wheel_joint")


def log_robot_urdf(rec: rr.RecordingStream, urdf: Path) -> Any:
    """The robot drawn from its URDF by Rerun's URDF loader (``world/robot/urdf``), its base
    link mounted on ``world/robot``, whose transform is the true base pose at each tick;
    returns the URDF's wheel joints, whose turning :func:`log_wheel_joints` logs."""
    rec.log_file_from_path(urdf, entity_path_prefix="world/robot/urdf", static=True)
    rec.log("world/robot/urdf_mount", rr.Transform3D(parent_frame="tf#/world/robot",
                                                     child_frame="base_link"), static=True)
    tree = rr.urdf.UrdfTree.from_file_path(urdf)
    return [tree.get_joint_by_name(name) for name in WHEEL_JOINTS]


def log_wheel_joints(rec: rr.RecordingStream, joints: Any, times: np.ndarray,
                     angles: np.ndarray) -> None:
    """Each wheel joint's angle [rad] (k, 2) at ``times``, as columns."""
    for joint, column in zip(joints, angles.T, strict=True):
        if joint is None:
            continue
        rec.send_columns(f"world/robot/joints/{joint.name}",
                         indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                         columns=joint.compute_transform_columns(column.tolist(), clamp=False))


def _scalars(rec: rr.RecordingStream, path: str, times: np.ndarray, values: np.ndarray) -> None:
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


@dataclass(frozen=True)
class Rows:
    """Consecutive control ticks of a run, as the recording logs them: those a run under way
    has completed since its recording's last chunk."""

    times: np.ndarray  # (k,) [s]
    truth: np.ndarray  # (k, 3)
    truth_3d: np.ndarray  # (k, 7)
    estimates: dict[str, np.ndarray]  # name -> (k, 3)
    covariances: dict[str, np.ndarray]  # name -> (k, 3, 3)
    targets: np.ndarray  # (k, 2)
    commands: np.ndarray  # (k, 2)
    speeds: np.ndarray  # (k, 2)
    encoders: np.ndarray  # (k, 2)


def log_start(rec: rr.RecordingStream, scenario: Scenario, cspace: ConfigurationSpace | None,
              colours: dict[str, palette.Colour], route: bool = True) -> Any:
    """What is known before the first tick: the world, the robot's model, the goal, the
    planner's footprint, a fixed route (with ``route``), and each estimator's series style;
    returns the robot's wheel joints (:func:`log_robot_urdf`)."""
    log_world(rec, scenario.world, map_resolution=scenario.estimators.map_resolution)
    joints = log_robot_urdf(rec, scenario.robot.urdf)
    rec.log("world/goal", rr.Points3D(np.array([[*scenario.goal, FLOOR_Z]]),
                                      radii=scenario.controller.goal_tolerance,
                                      colors=[palette.ROUTE], labels=["goal"]), static=True)
    if cspace is not None:
        rec.log("world/plan/footprint", rr.LineStrips3D(
            [_flat(o, FLOOR_Z) for o in inflated_outlines(cspace)],
            colors=[palette.FOOTPRINT_RGBA], radii=0.0015), static=True)
    elif route:
        rec.log("world/route", rr.LineStrips3D(
            [_flat(np.array([scenario.start[:2], *scenario.route]), FLOOR_Z)],
            colors=[palette.ROUTE], radii=0.003), static=True)
    log_fault_schedule(rec, scenario)
    for path, colour, name in SIGNAL_STYLES:
        rec.log(path, rr.SeriesLines(colors=[colour], names=[name]), static=True)
    for name, colour in colours.items():
        for series in ("errors/position", "errors/heading", "nees"):
            rec.log(f"{series}/{name}", rr.SeriesLines(colors=[colour], names=[name]),
                    static=True)
    return joints


SIGNAL_STYLES = (  # each wheel a hue, commanded light and measured dark; ds_l, ds_r apart
    ("wheels/left/commanded", palette.LEFT_LIGHT, "left commanded"),
    ("wheels/left/measured", palette.LEFT, "left measured"),
    ("wheels/right/commanded", palette.RIGHT_LIGHT, "right commanded"),
    ("wheels/right/measured", palette.RIGHT, "right measured"),
    ("encoders/ds_l", palette.LEFT, "ds_l (left)"),
    ("encoders/ds_r", palette.RIGHT, "ds_r (right)"),
)


def fault_entity(index: int, fault: Fault) -> str:
    """The entity name of the scenario's fault ``index``: ``3_encoder_freeze_left``."""
    return f"{index}_{fault.kind}" + (f"_{WHEELS[fault.wheel]}" if fault.wheel >= 0 else "")


def log_fault_schedule(rec: rr.RecordingStream, scenario: Scenario) -> None:
    """The scenario's faults on the timeline: a log line where each begins and ends, and a
    step series that is 1 while it lasts."""
    for index, fault in enumerate(scenario.faults):
        name = fault_entity(index, fault)
        path = f"faults/active/{name}"
        rec.log(path, rr.SeriesLines(colors=[palette.FAULT], names=[fault.label]), static=True)
        if fault.kind == "kidnap":
            events = [(fault.from_s, f"{fault.label}: the robot is lifted and set down "
                       f"{math.hypot(fault.offset[0], fault.offset[1]):.3f} m and "
                       f"{math.degrees(fault.offset[2]):.0f} deg away")]
        else:
            events = [(fault.from_s, f"{fault.label} begins"), (fault.to_s, f"{fault.label} ends")]
        for t, text in events:
            rec.set_time(TIMELINE, duration=t)
            rec.log("faults/log", rr.TextLog(text, level=rr.TextLogLevel.WARN))
        _scalars(rec, path, *fault_steps(fault))
    rec.reset_time()


def fault_steps(fault: Fault) -> tuple[np.ndarray, np.ndarray]:
    """The fault's step series, times [s] and values: 1 while it lasts (a kidnap: for 0.1 s
    at its moment), 0 just before and after."""
    before = max(fault.from_s - 1e-3, 0.0)
    if fault.kind == "kidnap":
        return np.array([before, fault.from_s, fault.from_s + 0.1]), np.array([0.0, 1.0, 0.0])
    return (np.array([before, fault.from_s, fault.to_s, fault.to_s + 1e-3]),
            np.array([0.0, 1.0, 1.0, 0.0]))


def log_faults(rec: rr.RecordingStream, result: RunResult | ReplayResult) -> None:
    """The faults in the world, once the run is whole (static, like the paths): where each
    struck (a labelled point at the true pose) and the true path while it lasted; each
    kidnap's jump; each relocalisation of the in-loop estimate, with a log line on the
    timeline when it was judged lost and when it was set again."""
    times, truth = result.times, result.truth
    for index, fault in enumerate(result.scenario.faults):
        if fault.from_s > times[-1]:
            continue
        name = fault_entity(index, fault)
        at = int(np.searchsorted(times, fault.from_s))
        during = truth[(times >= fault.from_s) & (times <= fault.to_s)]
        rec.log(f"world/faults/{name}/where", rr.Points3D(
            _flat(truth[min(at, len(truth) - 1)][None, :2], PATH_Z), radii=0.015,
            colors=[palette.FAULT], labels=[fault.label]), static=True)
        if len(during) > 1:
            rec.log(f"world/faults/{name}/path", rr.LineStrips3D(
                [_flat(during, PATH_Z)], colors=[palette.FAULT], radii=0.007), static=True)
    for kidnap in result.kidnaps if isinstance(result, RunResult) else ():  # a bag has none
        start = np.array([kidnap.before[0], kidnap.before[1], PATH_Z])
        rec.log("world/faults/kidnap_jump", rr.Arrows3D(
            origins=[start], vectors=[[kidnap.after[0] - kidnap.before[0],
                                       kidnap.after[1] - kidnap.before[1], 0.0]],
            colors=[palette.FAULT], radii=0.004, labels=["kidnapped"]), static=True)
    in_loop = result.summary.estimator_in_loop
    arrows = []
    for relocalisation in result.relocalisations:
        rec.set_time(TIMELINE, duration=relocalisation.lost_at)
        rec.log("faults/log", rr.TextLog(f"{in_loop} judged lost: the robot turns on the spot",
                                         level=rr.TextLogLevel.ERROR))
        rec.set_time(TIMELINE, duration=relocalisation.t)
        rec.log("faults/log", rr.TextLog(f"{in_loop} set again from the landmarks",
                                         level=rr.TextLogLevel.INFO))
        before, after = relocalisation.before, relocalisation.after
        arrows.append(([before[0], before[1], PATH_Z],
                       [after[0] - before[0], after[1] - before[1], 0.0]))
    rec.reset_time()
    if arrows:
        rec.log("world/relocalised", rr.Arrows3D(
            origins=[a[0] for a in arrows], vectors=[a[1] for a in arrows],
            colors=[palette.RELOCALISED], radii=0.003,
            labels=[f"relocalised at {r.t:.1f} s" for r in result.relocalisations]),
            static=True)


def log_rows(rec: rr.RecordingStream, rows: Rows, colours: dict[str, palette.Colour]) -> None:
    """The ticks of ``rows``, sent as columns: the true pose, each estimate with its
    covariance ellipse, errors and NEES, the controller's target, the wheels and encoders."""
    t = rows.times
    if len(t) == 0:
        return
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    rec.send_columns("world/robot", indexes=index, columns=rr.Transform3D.columns(
        translation=rows.truth_3d[:, :3], quaternion=rows.truth_3d[:, 3:]))
    rec.send_columns("world/controller/target", indexes=index, columns=rr.Points3D.columns(
        positions=_flat(rows.targets, PATH_Z), colors=np.tile(palette.TARGET, (len(t), 1)),
        radii=np.full(len(t), 0.008)))
    for name, estimate in rows.estimates.items():
        colour = colours[name]
        rec.send_columns(f"world/{name}/pose", indexes=index, columns=rr.Points3D.columns(
            positions=_flat(estimate, PATH_Z), colors=np.tile(colour, (len(t), 1)),
            radii=np.full(len(t), 0.01)))
        half_sizes, quaternions = covariance_ellipses(rows.covariances[name])
        rec.send_columns(f"world/{name}/covariance", indexes=index,
                         columns=rr.Ellipsoids3D.columns(
                             centers=_flat(estimate, PATH_Z), half_sizes=half_sizes,
                             quaternions=quaternions, colors=np.tile(colour, (len(t), 1)),
                             line_radii=np.full(len(t), 0.001)))
        errors = pose_errors(rows.truth, estimate)
        _scalars(rec, f"errors/position/{name}", t, np.hypot(errors[:, 0], errors[:, 1]))
        _scalars(rec, f"errors/heading/{name}", t, errors[:, 2])
        _scalars(rec, f"nees/{name}", t, nees(rows.truth, estimate, rows.covariances[name], 2))
    _scalars(rec, "encoders/ds_l", t, rows.encoders[:, 0])
    _scalars(rec, "encoders/ds_r", t, rows.encoders[:, 1])
    for i, side in enumerate(("left", "right")):
        _scalars(rec, f"wheels/{side}/commanded", t, rows.commands[:, i])
        _scalars(rec, f"wheels/{side}/measured", t, rows.speeds[:, i])


def log_people(rec: rr.RecordingStream, walks: tuple[Walk, ...], times: NDArray[np.float64],
               clocks: NDArray[np.float64]) -> None:
    """Where everyone walking was at each tick of ``times`` [s]: their legs and bodies
    (``world/people``, three cylinders a person), from the walks the run drew and each
    one's walk clock at each tick, ``clocks`` (ticks, people) [s]."""
    if not walks or len(times) == 0:
        return
    centres, lengths, radii = [], [], []
    for row in clocks.tolist():
        for walk, clock in zip(walks, row, strict=True):
            legs = legs_at(walk, clock)
            x, y, _, _, _ = pose_at(walk, clock)
            tall = walk.person.height - LEG_HEIGHT_M
            centres += [(*legs[0], LEG_HEIGHT_M / 2), (*legs[1], LEG_HEIGHT_M / 2),
                        (x, y, LEG_HEIGHT_M + tall / 2)]
            lengths += [LEG_HEIGHT_M, LEG_HEIGHT_M, tall]
            radii += [walk.person.leg_radius, walk.person.leg_radius, BODY_RADIUS_M]
    rec.send_columns("world/people", indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                     columns=rr.Cylinders3D.columns(
                         centers=centres, lengths=lengths, radii=radii,
                         colors=np.tile(palette.PERSON, (len(centres), 1)),
                     ).partition([3 * len(walks)] * len(times)))


def log_plans(rec: rr.RecordingStream, plans: Iterable[PlanRecord]) -> None:
    """Plans at the times they were made: the planner's tree and the route."""
    for record in plans:
        rec.set_time(TIMELINE, duration=record.t)
        rec.log("world/plan/tree", rr.LineStrips3D(
            _flat(record.plan.tree, FLOOR_Z), colors=[palette.TREE_RGBA],
            radii=0.0006))
        rec.log("world/route", rr.LineStrips3D([_flat(record.plan.path, FLOOR_Z)],
                                               colors=[palette.ROUTE], radii=0.003))


def detection_marks(record: ScanRecord, pairing: Pairing | None,
                    ) -> tuple[list[palette.Colour], list[str]]:
    """Each detection of a scan's colour and label in the recording, against the truth: a
    pole's detection ``L3`` (paired with the pole it is, or named so by the oracle); one the
    in-loop estimator paired with another pole ``L3 as L7`` (in red); one it left unpaired
    ``L3 unpaired`` (grey); a false detection ``false`` (white), ``false as L7`` if paired."""
    obs = record.observations
    truth = obs.true_ids
    named = pairing.ids if pairing is not None and len(pairing.ids) == len(obs) else obs.ids
    colours, labels = [], []
    if not record.truth_known:  # a replayed bag's: marked only by how it was paired
        for given in named.tolist():
            colours.append(palette.UNPAIRED if given < 0 else palette.OBSERVATION)
            labels.append("unpaired" if given < 0 else f"as L{given}")
        return colours, labels
    for true, given in zip(truth.tolist(), named.tolist(), strict=True):
        if true < 0:
            colours.append(palette.FALSE_RETURN)
            labels.append("false" if given < 0 else f"false as L{given}")
        elif given < 0:
            colours.append(palette.UNPAIRED)
            labels.append(f"L{true} unpaired")
        elif given != true:
            colours.append(palette.WRONG_PAIRING)
            labels.append(f"L{true} as L{given}")
        else:
            colours.append(palette.OBSERVATION)
            labels.append(f"L{true}")
    return colours, labels


def log_scans(rec: rr.RecordingStream, scans: Iterable[ScanRecord],
              pairings: Iterable[Pairing | None] | None = None) -> None:
    """Scans at the times they began, as columns (one row a scan): the rays, and the
    detections in the robot's frame, each marked by how the in-loop estimator paired it
    (``pairings``, one a scan; :func:`detection_marks`)."""
    records = list(scans)
    if not records:
        return
    paired = list(pairings) if pairings is not None else [None] * len(records)
    index = [rr.TimeColumn(TIMELINE, duration=[record.t for record in records])]
    rays = np.concatenate([np.stack([r.scan.origins, r.scan.endpoints()], axis=1)
                           for r in records])  # (all rays, 2, 3)
    hit = np.concatenate([r.scan.hit for r in records])
    rec.send_columns("world/lidar/rays", indexes=index, columns=rr.LineStrips3D.columns(
        strips=rays, radii=np.full(len(rays), 0.0008),
        colors=np.where(hit[:, None], palette.RAY_HIT_RGBA, palette.RAY_MISS_RGBA),
    ).partition([len(r.scan.hit) for r in records]))
    positions, colours, labels = [], [], []
    for record, pairing in zip(records, paired, strict=True):
        obs = record.observations
        positions.append(np.column_stack([obs.ranges * np.cos(obs.bearings),
                                          obs.ranges * np.sin(obs.bearings),
                                          np.full(len(obs), 0.03)]).reshape(-1, 3))
        scan_colours, scan_labels = detection_marks(record, pairing)
        colours += scan_colours
        labels += scan_labels
    local = np.concatenate(positions)
    rec.send_columns("world/robot/observations", indexes=index, columns=rr.Points3D.columns(
        positions=local, radii=np.full(len(local), 0.012),
        colors=np.array(colours, dtype=np.uint8).reshape(-1, 3), labels=labels,
    ).partition([len(p) for p in positions]))


def log_diagnostics(rec: rr.RecordingStream,
                    diagnostics: dict[str, dict[str, DiagnosticSeries]],
                    colours: dict[str, palette.Colour], sent: dict[tuple[str, str], int]) -> None:
    """Each estimator's diagnostics reported since ``sent`` (series -> values already sent;
    updated): a new series gets its style first."""
    for name, reported in diagnostics.items():
        for key, series in reported.items():
            path = f"diagnostics/{name}/{key}"
            done = sent.get((name, key))
            if done is None:
                rec.log(path, rr.SeriesLines(colors=[colours[name]], names=[name]), static=True)
                done = 0
            if len(series.values) > done:
                _scalars(rec, path, np.asarray(series.times[done:]),
                         np.asarray(series.values[done:]))
                sent[(name, key)] = len(series.values)


def log_end(rec: rr.RecordingStream, result: RunResult | ReplayResult) -> None:
    """What only the whole run (or replay) gives: the paths as static lines, and the
    summary."""
    rec.log("world/truth/path", rr.LineStrips3D([_flat(result.truth, PATH_Z)],
                                                colors=[palette.TRUTH], radii=0.004),
            static=True)
    for name, estimate in result.estimates.items():
        rec.log(f"world/{name}/path", rr.LineStrips3D([_flat(estimate, PATH_Z)],
                                                       colors=[result.colours[name]],
                                                       radii=0.003), static=True)
    log_faults(rec, result)
    text = (summary_markdown(result.summary) if isinstance(result, RunResult)
            else replay_markdown(result.summary))
    rec.log("summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


CHUNK_TICKS = 250  # ticks a streaming recording sends together (5 s of sim time at 50 Hz): each
# chunk costs some 30 send_columns calls, whatever its length
FLUSH_TIMEOUT_S = 30.0  # [s] a viewer that went away does not hold the run's end for longer


def spawn_viewer(port: int = RERUN_VIEWER_PORT) -> str:
    """Start a Rerun viewer (the ``rerun`` command of rerun-sdk, for a person at a desk: it
    needs a display) and return the gRPC URL that streams to it."""
    rr.spawn(port=port, connect=False)
    return rerun_viewer_url(port)


class RunRecorder:
    """The recording of a run under way, streamed: every ``CHUNK_TICKS`` completed ticks are
    sent as columns, and the scans, plans and diagnostics made meanwhile, to a file (written
    beside ``target`` and renamed onto it when the recording stops) and to a viewer at
    ``viewer`` (a gRPC URL), either or both. A run that stops on an error or an interrupt
    leaves a valid recording of what happened up to then (:meth:`stop`)."""

    def __init__(self, loop: ClosedLoop, target: Path | None = None,
                 viewer: str | None = None) -> None:
        self.loop = loop
        scenario = loop.scenario
        self.colours = estimator_colours(loop.estimation)
        self.target = target
        self.rec = rr.RecordingStream("testbed", recording_id=f"{scenario.name}-seed{loop.seed}")
        self._tmp = temporary_beside(target) if target is not None else None
        sinks: list[Any] = []
        if self._tmp is not None:
            sinks.append(rr.FileSink(self._tmp))
        if viewer is not None:
            sinks.append(rr.GrpcSink(viewer))
        # the layout until the run has shown which diagnostics its estimators report
        self.rec.set_sinks(*sinks, default_blueprint=blueprint(
            scenario.world, {}, bool(scenario.faults), robot=urdf_name(scenario.robot.urdf)))
        self._rows = self._plans = self._scans = 0  # sent so far
        self._diagnostics: dict[tuple[str, str], int] = {}
        self._joints = log_start(self.rec, scenario, loop.navigation.cspace, self.colours)
        loop.estimation.keep_clouds = True  # for each sampling estimator's particles
        self._clouds = {name: 0 for name in loop.estimation.estimators}  # sent so far
        for name, estimator in loop.estimation.estimators.items():
            field = getattr(estimator, "field", None)
            if isinstance(field, LikelihoodField):
                log_likelihood_field(self.rec, name, field)
        self._wheel_radii = np.array(loop.sim.robot.nominal.wheel_radii)
        self._rolled = np.zeros(2)  # [rad] each wheel's angle, as its encoder counted it

    def tick(self) -> None:
        """A tick's row is complete: send a chunk once there are ``CHUNK_TICKS`` of them."""
        if self.loop.trace.k - self._rows >= CHUNK_TICKS:
            self._send()

    def _send(self) -> None:
        trace = self.loop.trace
        a, b = self._rows, trace.k
        encoders = trace.readings.get("encoders", [])[a:b]
        increments = np.array([r.odometry for r in encoders]).reshape(-1, 2)
        self.rec.reset_time()
        log_rows(self.rec, Rows(
            trace.times[a:b], trace.truth[a:b], trace.truth_3d[a:b],
            {n: rows[a:b] for n, rows in trace.estimates.items()},
            {n: rows[a:b] for n, rows in trace.covariances.items()}, trace.targets[a:b],
            trace.commands[a:b], trace.wheel_speeds[a:b], increments), self.colours)
        if len(increments):
            angles = self._rolled + np.cumsum(increments, axis=0) / self._wheel_radii
            log_wheel_joints(self.rec, self._joints, trace.times[a:a + len(angles)], angles)
            self._rolled = angles[-1]
        log_people(self.rec, self.loop.sim.crowd.walks, trace.times[a:b],
                   trace.people_clocks[a:b])
        self._rows = b
        plans = self.loop.navigation.plans
        log_plans(self.rec, plans[self._plans:])
        self._plans = len(plans)
        scans = trace.readings.get("lidar", [])
        in_loop = self.loop.estimation.pairings.get(self.loop.estimation.in_loop_name)
        log_scans(self.rec, (reading.raw for reading in scans[self._scans:]),
                  None if in_loop is None else in_loop[self._scans:len(scans)])
        self._scans = len(scans)
        log_diagnostics(self.rec, self.loop.estimation.diagnostics, self.colours,
                        self._diagnostics)
        for name, clouds in self.loop.estimation.clouds.items():
            log_clouds(self.rec, name, clouds[self._clouds[name]:])
            self._clouds[name] = len(clouds)

    def finish(self, result: RunResult) -> None:
        """The run is over: the last chunk, the paths, the summary, the full layout."""
        try:
            self._send()
            log_end(self.rec, result)
            self.rec.send_blueprint(run_blueprint(result))
        finally:
            self._close()

    def stop(self, error: BaseException) -> None:
        """The run stopped on ``error``: what was recorded up to now, and why it ended."""
        try:
            self._send()
        finally:
            self._note_stop(error)

    def _note_stop(self, error: BaseException) -> None:
        why = "interrupted" if isinstance(error, KeyboardInterrupt) else (
            f"stopped by an error: {type(error).__name__}: {error}")
        t = float(self.loop.trace.times[max(self.loop.trace.k - 1, 0)])
        self.rec.log("summary", rr.TextDocument(
            f"# {self.loop.scenario.name} (seed {self.loop.seed})\n\nThe run was {why}, "
            f"at t = {t:.2f} s; the recording holds what happened until then.",
            media_type=rr.MediaType.MARKDOWN), static=True)
        self._close()

    def _close(self) -> None:
        """Flush and close the recording, and put the file in place; if it could not be
        written whole (a full disk), remove what there is of it and raise an OSError naming
        the target."""
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            failure = None
        except RuntimeError as err:  # Rerun's file writer stopped: its write failed
            failure = err
        self.rec.disconnect()
        if self._tmp is None or self.target is None:
            return
        tmp, self._tmp = self._tmp, None
        if failure is None:
            os.replace(tmp, self.target)
            return
        with contextlib.suppress(OSError):
            tmp.unlink()
        if shutil.disk_usage(tmp.parent).free < 1_000_000:
            raise OSError(errno.ENOSPC, "no space left on the disk: the partial recording was "
                                        "removed", str(self.target))
        raise OSError(errno.EIO, f"Rerun could not write it ({failure}): the partial recording "
                                 "was removed", str(self.target))


def summary_markdown(summary: RunSummary) -> str:
    """The run's summary as a Markdown table, for the recording's text panel."""
    lines = [f"# {summary.scenario} (world {summary.world}, seed {summary.seed})", "",
             f"{summary.sim_s:.2f} s simulated, {summary.distance_m:.2f} m driven, "
             f"goal reached: {summary.goal_reached}, collisions: {summary.collisions}, "
             f"in the loop: {summary.estimator_in_loop}, calibration: {summary.calibration}",
             "",
             robot_line(summary), "", *_estimator_rows(summary)]
    lines += ["", *(f"- {line}" for line in watchdog_lines(summary))]
    return "\n".join(lines)


def write_replay_recording(target: Path, result: ReplayResult) -> None:
    """Write a replay's recording (``testbed replay --record``): the world, the true pose and
    each estimate with its covariance, errors and NEES, the encoders, the scans placed from
    the true pose, the diagnostics, the paths and the results; the layout of a run's."""
    scenario = result.scenario
    layout = blueprint(scenario.world, diagnostic_keys(result), bool(scenario.faults),
                       robot=urdf_name(scenario.robot.urdf))

    def fill(rec: rr.RecordingStream) -> None:
        joints = log_start(rec, scenario, None, result.colours, route=False)  # none drove
        t, truth = result.times, result.truth
        truth_3d = np.column_stack([truth[:, :2], np.full(len(t), result.base_height),
                                    quaternion_from_yaw(truth[:, 2])])
        unknown = np.full((len(t), 2), np.nan)  # no bag holds the controller's target
        encoders = result.encoders
        steps = np.diff(t, prepend=t[:1] - (t[1] - t[0] if len(t) > 1 else 1.0))
        log_rows(rec, Rows(t, truth, truth_3d, result.estimates, result.covariances, unknown,
                           unknown, encoders / steps[:, None], encoders), result.colours)
        counted = [r.raw for r in result.readings.get("encoders", [])]
        if counted:
            log_wheel_joints(rec, joints, t, np.array(counted, dtype=float).reshape(-1, 2))
        in_loop = result.pairings.get(result.summary.estimator_in_loop)
        log_scans(rec, result.scans, in_loop)
        log_diagnostics(rec, result.diagnostics, result.colours, {})
        log_end(rec, result)

    _write(target, f"replay-{scenario.name}-seed{result.seed}", layout, fill)


def replay_markdown(summary: ReplaySummary) -> str:
    """A replay's summary as a Markdown table, for the recording's text panel."""
    lines = [f"# Replay of {summary.source}", "",
             f"Through scenario {summary.scenario} (world {summary.world}, seed "
             f"{summary.seed}): {summary.sim_s:.2f} s recorded, {summary.distance_m:.2f} m "
             f"driven, truth from {summary.truth}, watched as in the loop: "
             f"{summary.estimator_in_loop}, calibration: {summary.calibration}", "",
             *_estimator_rows(summary), "",
             *(f"- {line}" for line in watchdog_lines(summary))]
    return "\n".join(lines)


def _estimator_rows(summary: RunSummary | ReplaySummary) -> list[str]:
    """The estimators' Markdown table of a run's or a replay's summary."""
    lines = ["| estimator | rmse x [m] | rmse y [m] | rmse theta [rad] | rmse pos [m] "
             "| final error [m] | NEES | diagnostics (mean) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, e in summary.estimators.items():
        reported = ", ".join(f"{key} {d.mean:.4g}" for key, d in e.diagnostics.items())
        lines.append(f"| {name} | {e.rmse_x:.4f} | {e.rmse_y:.4f} | {e.rmse_theta:.4f} | "
                     f"{e.rmse_pos:.4f} | {e.final_error_m:.4f} | {e.nees_mean:.2f} | "
                     f"{reported or '-'} |")
    return lines


def diagnostic_keys(result: RunResult | ReplayResult) -> dict[str, list[str]]:
    """Each diagnostic key the run's estimators reported, with the estimators that did."""
    keys: dict[str, list[str]] = {}
    for name, reported in result.diagnostics.items():
        for key in reported:
            keys.setdefault(key, []).append(name)
    return keys


def plot_legends(result: RunResult) -> dict[str, LegendPlace]:
    """Where each time-series plot's legend goes, and the ranges it needs, so that it covers
    none of the run's data, the plots sharing one time axis (:mod:`testbed.outputs.legends`); keyed
    by the plot's origin, a diagnostic's plot by ``diagnostics/<key>``."""
    t = result.times
    series: dict[str, list[tuple[Any, Any]]] = {"errors/position": [], "wheels": [],
                                                "encoders": [], "faults/active": []}
    labels: dict[str, list[str]] = {key: [] for key in series}
    for name, estimate in result.estimates.items():
        errors = pose_errors(result.truth, estimate)
        series["errors/position"].append((t, np.hypot(errors[:, 0], errors[:, 1])))
        labels["errors/position"].append(name)
    commands, speeds, encoders = result.wheel_commands, result.wheel_speeds, result.encoders
    signals = (commands[:, 0], speeds[:, 0], commands[:, 1], speeds[:, 1], encoders[:, 0],
               encoders[:, 1])  # in the order of SIGNAL_STYLES
    for (path, _, label), values in zip(SIGNAL_STYLES, signals, strict=True):
        plot = path.split("/")[0]
        series[plot].append((t[:len(values)], values))
        labels[plot].append(label)
    for fault in result.scenario.faults:
        series["faults/active"].append(fault_steps(fault))
        labels["faults/active"].append(fault.label)
    for key, names in diagnostic_keys(result).items():
        plot = f"diagnostics/{key}"
        series[plot] = [(result.diagnostics[name][key].times,
                         result.diagnostics[name][key].values) for name in names]
        labels[plot] = names
    span = (float(t[0]), float(t[-1])) if len(t) else (0.0, 0.0)
    return place_legends({plot: (series[plot], labels[plot]) for plot in series}, span)


VIEW_TABS = ("world", "map", "results")  # the right-hand tabs, as ``tab`` names them


def run_blueprint(result: RunResult, tab: str = "world") -> rrb.Blueprint:
    """The layout of a whole run's recording, ``tab`` in front (:func:`blueprint`), each
    plot's legend where it covers no data (:func:`plot_legends`)."""
    return blueprint(result.scenario.world, diagnostic_keys(result),
                     bool(result.scenario.faults), tab, plot_legends(result),
                     urdf_name(result.scenario.robot.urdf))


def urdf_name(urdf: Path) -> str:
    """The robot's name in its URDF (under which Rerun's loader logs its links)."""
    return str(rr.urdf.UrdfTree.from_file_path(urdf).name)


def _plot(origin: str, name: str, legends: dict[str, LegendPlace] | None, key: str = "",
          contents: list[str] | None = None) -> rrb.TimeSeriesView:
    """A time-series view, its legend in the corner ``legends`` gives for ``key`` (default:
    the origin) with the y range it needs; without ``legends``, top left."""
    place = (legends or {}).get(key or origin, LegendPlace("LeftTop"))
    axis_y = None if place.y_range is None else rrb.ScalarAxis(range=place.y_range)
    axis_x = None if place.t_range is None else rrb.TimeAxis(view_range=rrb.TimeRange(
        start=rrb.TimeRangeBoundary.absolute(seconds=place.t_range[0]),
        end=rrb.TimeRangeBoundary.absolute(seconds=place.t_range[1])))
    return rrb.TimeSeriesView(origin=origin, name=name, axis_x=axis_x, axis_y=axis_y,
                              contents=contents if contents is not None else "$origin/**",
                              plot_legend=rrb.PlotLegend(
                                  corner=getattr(rrb.Corner2D, place.corner), visible=True))


def _world_views(world: World, robot: str | None = None) -> tuple[rrb.Spatial3DView,
                                                                  rrb.Spatial3DView]:
    """The world looked at from behind its lower edge, without the planner's tree and the
    inflated outlines, and the map looking straight down on it with them (:func:`blueprint`)."""
    (x0, y0), (x1, y1) = world.bounds_min, world.bounds_max
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, 0.0)
    span = max(x1 - x0, y1 - y0)
    hidden = [] if robot is None else [f"- $origin/robot/urdf/{robot}/collision_geometries/**"]
    world_view = rrb.Spatial3DView(
        origin="world", name="world", contents=["+ $origin/**", "- $origin/plan/**",
                                                "- $origin/likelihood_field/**", *hidden],
        eye_controls=rrb.EyeControls3D(position=(centre[0], centre[1] - 0.55 * span, 0.95 * span),
                                       look_target=centre, eye_up=(0, 0, 1)))
    map_view = rrb.Spatial3DView(
        origin="world", name="map (from above)", contents=["+ $origin/**", *hidden],
        eye_controls=rrb.EyeControls3D(position=(centre[0], centre[1], 1.25 * span),
                                       look_target=centre, eye_up=(0, 1, 0)))
    return world_view, map_view


def blueprint(world: World, diagnostics: dict[str, list[str]] | None = None,
              faults: bool = False, tab: str = "world",
              legends: dict[str, LegendPlace] | None = None,
              robot: str | None = None) -> rrb.Blueprint:
    """The layout a recording opens with. On the left the time series, each legend listing
    every series, in the corner and with the y range ``legends`` gives (top left and the
    data's own range without it; :func:`plot_legends` finds them from a whole run):
    the position errors; a tab for each diagnostic the estimators report; the wheels' speeds,
    the encoders' increments and (with ``faults``) the faults' log and times as tabs. On the
    right the world, looked at from behind its lower edge, without the planner's tree and the
    inflated outlines; a second tab, "map (from above)", looking straight down on it with
    them; and the results, whole, in a third. ``tab`` (one of :data:`VIEW_TABS`) is the one
    in front; ``robot``, the robot's name in its URDF, whose collision shapes the 3-D views
    leave out (they draw its visual shapes). Without ``diagnostics`` (None), the world
    alone."""
    world_view, map_view = _world_views(world, robot)
    front = VIEW_TABS.index(tab)
    if diagnostics is None:
        return rrb.Blueprint(rrb.Tabs(world_view, map_view, active_tab=min(front, 1)),
                             collapse_panels=True)
    panels = [_plot("diagnostics", f"{key} ({', '.join(names)})", legends, f"diagnostics/{key}",
                    [f"+ $origin/{name}/{key}" for name in names])
              for key, names in diagnostics.items()]
    rows: list[Any] = [_plot("errors/position", "position error [m]", legends)]
    if panels:
        rows.append(rrb.Tabs(*panels))  # one tab per diagnostic, in one row
    signals: list[Any] = [_plot("wheels", "wheel rim speeds [m/s]", legends),
                          _plot("encoders", "encoder increments [m]", legends)]
    if faults:
        signals += [rrb.TextLogView(origin="faults/log", name="faults"),
                    _plot("faults/active", "faults in force", legends)]
    rows.append(rrb.Tabs(*signals))
    side = rrb.Vertical(*rows)
    summary = rrb.TextDocumentView(origin="summary", name="results")
    return rrb.Blueprint(rrb.Horizontal(side, rrb.Tabs(world_view, map_view, summary,
                                                       active_tab=front),
                                        column_shares=[1, 2]), collapse_panels=True)


def _write(target: Path, recording_id: str, layout: rrb.Blueprint, fill: Any) -> None:
    with atomic_path(target) as tmp:
        rec = rr.RecordingStream("testbed", recording_id=recording_id)
        rec.save(tmp, default_blueprint=layout)
        fill(rec)
        rec.flush()
        rec.disconnect()


def write_world_recording(target: Path, world: World) -> None:
    """Write a recording of a world's geometry alone."""
    _write(target, f"world-{world.name}", blueprint(world),
           lambda rec: log_world(rec, world))


# what `testbed worlds show --scenario` draws of a route's coverage
IN_VIEW: palette.Colour = palette.TRUTH  # the route where a pole is in view
BLIND: palette.Colour = palette.ROUTE  # and where none is
LONGEST_BLIND: palette.Colour = palette.FAULT  # the longest stretch without one
POLE_UNSEEN: palette.Colour = (150, 150, 170)  # a pole seen from nowhere along the route
SIGHT_RGBA = (255, 0, 200, 150)  # a line from the lidar to a pole it sees
BRUSH: palette.Colour = (255, 40, 40)  # a pole the robot may brush
START: palette.Colour = (245, 245, 245)  # the start's heading arrow
SIGHT_EVERY_M = 0.1  # [m] along the route between the poses whose sight lines are drawn
POLE_LABELS_MAX = 40  # a world with more poles than this shows no pole's label at first


@dataclass(frozen=True)
class _Sizes:
    """How thick [m] the coverage's marks are drawn in a world ``span`` [m] across, so that they
    read in a view of the whole of it."""

    span: float

    @property
    def line(self) -> float:
        return max(0.006, self.span / 1000.0)

    @property
    def marker(self) -> float:
        return min(max(0.04, self.span / 100.0), 0.2)


def _stretches(coverage: Coverage) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The route cut where a pole comes into view or goes out of it: the stretches (each
    (m, 2) [m]) with a pole in view, and those without; a turn on the spot is no stretch."""
    xy, in_view = coverage.poses[:, :2], coverage.in_view
    seen: list[np.ndarray] = []
    blind: list[np.ndarray] = []
    changes = np.flatnonzero(np.diff(in_view.astype(np.int8))) + 1
    for a, b in zip(np.concatenate([[0], changes]), np.concatenate([changes, [len(xy)]]),
                    strict=True):
        strip = xy[a:min(b + 1, len(xy))]  # on to the next stretch's first pose: no holes
        if len(strip) > 1 and np.ptp(strip, axis=0).max() > 1e-9:
            (seen if in_view[a] else blind).append(strip)
    return seen, blind


def _sight_lines(coverage: Coverage) -> np.ndarray:
    """Lines (k, 2, 2) [m] from the lidar to each pole it sees, thinned: the route is cut into
    pieces ``SIGHT_EVERY_M`` long (a turn on the spot belongs to the piece it is in), and
    each pole seen from a piece gets one line, from the first pose of it that sees the pole."""
    marks = np.floor(coverage.along_m / SIGHT_EVERY_M + 1e-9)
    begins = np.flatnonzero(np.concatenate([[True], np.diff(marks) > 0]))
    lines: list[np.ndarray] = []
    for a, b in zip(begins, np.concatenate([begins[1:], [len(marks)]]), strict=True):
        block = coverage.seen[a:b]
        for j in np.flatnonzero(block.any(axis=0)).tolist():
            first = a + int(np.argmax(block[:, j]))
            lines.append(np.array([coverage.lidar_xy[first], coverage.landmark_xy[j]]))
    return np.array(lines) if lines else np.zeros((0, 2, 2))


def log_coverage(rec: rr.RecordingStream, scenario: Scenario, coverage: Coverage) -> None:
    """A scenario's start (an arrow along its heading), goal and route, and the route's
    coverage: the stretches with a pole in view and without (the longest without picked
    out), lines from the lidar to the poles it sees (thinned), a disc under each pole (seen
    from somewhere or from nowhere), and a red ring round each the robot may brush."""
    (x0, y0), (x1, y1) = scenario.world.bounds_min, scenario.world.bounds_max
    size = _Sizes(max(x1 - x0, y1 - y0))
    x, y, heading = scenario.start
    arrow = 8.0 * size.marker
    rec.log("world/start", rr.Arrows3D(
        origins=[[x, y, PATH_Z]], vectors=[[arrow * math.cos(heading), arrow * math.sin(heading),
                                            0.0]],
        colors=[START], radii=1.5 * size.line, labels=["start"]), static=True)
    rec.log("world/goal", rr.Points3D(np.array([[*scenario.goal, FLOOR_Z]]),
                                      radii=scenario.controller.goal_tolerance,
                                      colors=[palette.ROUTE], labels=["goal"]), static=True)
    ever = coverage.seen_anywhere
    brush = {pole.id: pole for pole in coverage.near}
    if len(ever):
        rec.log("world/coverage/poles", rr.Points3D(
            _flat(coverage.landmark_xy, 2 * FLOOR_Z), radii=size.marker,
            colors=np.where(ever[:, None], palette.LANDMARK, POLE_UNSEEN).astype(np.uint8),
            labels=[f"L{i}" if i not in brush else f"L{i} may be brushed ("
                    + ("on the route" if brush[i].distance_m < 0 else
                       f"{brush[i].distance_m:.3f} m") + ")" for i in coverage.landmark_ids],
            show_labels=len(ever) <= POLE_LABELS_MAX), static=True)
    if coverage.near:
        turn = np.linspace(0.0, 2.0 * math.pi, 33)
        ring = 1.6 * size.marker * np.column_stack([np.cos(turn), np.sin(turn)])
        rec.log("world/coverage/may_brush", rr.LineStrips3D(
            [_flat(ring + np.asarray(pole.position), PATH_Z) for pole in coverage.near],
            radii=1.5 * size.line, colors=[BRUSH]), static=True)
    seen, blind = _stretches(coverage)
    for key, strips, colour in (("in_view", seen, IN_VIEW), ("blind", blind, BLIND)):
        if strips:
            rec.log(f"world/route/{key}", rr.LineStrips3D(
                [_flat(strip, PATH_Z) for strip in strips], colors=[colour], radii=size.line),
                static=True)
    w = coverage.windows
    label = f"longest without a pole: {w.longest_gap_s:.2f} s, " + (
        f"{coverage.longest_gap_m:.2f} m" if coverage.gap_to_m > coverage.gap_from_m
        else "turning on the spot")
    if coverage.gap_to_m > coverage.gap_from_m:
        along = coverage.along_m
        inside = coverage.poses[(along >= coverage.gap_from_m - 1e-9)
                                & (along <= coverage.gap_to_m + 1e-9), :2]
        rec.log("world/route/longest_blind", rr.LineStrips3D(
            [_flat(inside, PATH_Z + 0.002)], colors=[LONGEST_BLIND], radii=1.8 * size.line,
            labels=[label]), static=True)
    elif w.longest_gap_s > 0:  # all of it in a turn on the spot
        rec.log("world/route/longest_blind", rr.Points3D(
            [[*coverage.gap_from_xy, PATH_Z]], colors=[LONGEST_BLIND], radii=size.marker,
            labels=[label]), static=True)
    lines = _sight_lines(coverage)
    if len(lines):
        rec.log("world/coverage/sight_lines", rr.LineStrips3D(
            _flat(lines, PATH_Z), colors=[SIGHT_RGBA], radii=0.25 * size.line), static=True)


def coverage_markdown(scenario: Scenario, seed: int, report: Sequence[str]) -> str:
    """The text panel of a scenario's recording: its report, and what the colours mean."""
    legend = [
        "- the route: **green** where a pole is in view, **red** where none is, "
        "**orange** (thicker) the longest stretch without one",
        "- **magenta** lines: from the lidar to each pole it sees (from a pose every "
        f"{SIGHT_EVERY_M:g} m)",
        "- the disc under a pole: **yellow** seen from somewhere along the route, **grey** seen "
        "from nowhere; a **red** ring round a pole the robot may brush",
        "- the **white** arrow: the start and its heading; the **red** disc: the goal and its "
        "tolerance",
    ]
    return "\n".join([f"# {scenario.name} (world {scenario.world.name}, seed {seed})", "",
                      *(f"- {line}" for line in report), "", "## Colours", "", *legend])


def scenario_blueprint(world: World) -> rrb.Blueprint:
    """The layout of a scenario's recording: the map from above in front, the world from
    behind its lower edge in a second tab, the report beside them."""
    world_view, map_view = _world_views(world)
    return rrb.Blueprint(rrb.Horizontal(rrb.Tabs(map_view, world_view, active_tab=0),
                                        rrb.TextDocumentView(origin="coverage", name="coverage"),
                                        column_shares=[3, 1]), collapse_panels=True)


def write_scenario_recording(target: Path, scenario: Scenario, coverage: Coverage, seed: int,
                             report: Sequence[str]) -> None:
    """Write a recording of a scenario's world, start, goal and route, and which poles are
    seen from where along it (:func:`log_coverage`; the poles seen from nowhere in grey), with
    ``report`` (lines of text) beside it (``testbed worlds show --scenario``)."""
    colours = [palette.LANDMARK if s else POLE_UNSEEN
               for s in coverage.seen_anywhere.tolist()]

    def fill(rec: rr.RecordingStream) -> None:
        log_world(rec, scenario.world, colours)
        log_coverage(rec, scenario, coverage)
        rec.log("coverage", rr.TextDocument(coverage_markdown(scenario, seed, report),
                                            media_type=rr.MediaType.MARKDOWN), static=True)

    _write(target, f"scenario-{scenario.name}-seed{seed}", scenario_blueprint(scenario.world),
           fill)
