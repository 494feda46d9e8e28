"""Scenario files: which world, which robot, the sensors, the route, the estimators, the
planner and the controller (``docs/guides/scenarios.md``).

Loading validates everything and returns a frozen :class:`~testbed.config.types.Scenario`; a problem
is a one-line :class:`~testbed.core.errors.ConfigError` naming the file and the field. Estimators,
planners and controllers are found by name or import path through :mod:`testbed.config.registry`,
and their own tables are read into their parameter dataclasses.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from testbed.config import resources
from testbed.config.fields import Fields, file_key, load_toml, read_params, table_fields
from testbed.config.keys import (
    FAULT_KEYS,
    ControllerKeys,
    EstimatorsKeys,
    GeneratedWorldKeys,
    KidnapKeys,
    KinematicsKeys,
    LidarBiasKeys,
    LidarKeys,
    PersonKeys,
    PlannerKeys,
    ProcessNoiseKeys,
    RatesKeys,
    RobotKeys,
    ScenarioKeys,
    SensorKeys,
    SpuriousKeys,
    VariationKeys,
    WatchdogKeys,
    WheelFaultKeys,
)
from testbed.config.registry import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    DEFAULT_ESTIMATORS,
    DEFAULT_PLANNER,
    ESTIMATORS,
    PLANNERS,
    ROBOT_SENSORS,
    SENSORS,
    ComponentError,
    Registry,
)
from testbed.config.types import (
    ASSOCIATIONS,
    DEFAULT_PROCESS_NOISE,
    FAULT_KINDS,
    NO_VARIATION,
    NOMINAL_KINEMATICS,
    WHEELS,
    Calibration,
    ComponentSpec,
    ControllerConfig,
    EstimatorsConfig,
    Fault,
    Kinematics,
    LidarConfig,
    NoiseStep,
    PlanningConfig,
    PoleDetectorConfig,
    ProcessNoiseConfig,
    Rates,
    ReplanConfig,
    RobotConfig,
    RobotVariation,
    Scenario,
    SigmaPointsConfig,
    Tyre,
    WatchdogConfig,
    World,
)
from testbed.core.errors import ConfigError, quoted
from testbed.core.files import MEGABYTE
from testbed.evaluation.expect import read_expectations
from testbed.scenario.calibration_file import read_calibration
from testbed.sim.variation import MAX_URDF_BYTES
from testbed.worlds.footprint import Footprint, placement_problem, world_footprint
from testbed.worlds.loading import load_world, read_people, world_files_read, world_from_document

DEFAULT_SCENARIO = "paper"
# the tables of settings every estimator shares, not estimators' own
SHARED_ESTIMATOR_TABLES = ("process_noise", "sigma_points", "kinematics", "watchdog")
REFERENCE_METRICS = ("mae_x", "mae_y", "mae_theta", "rmse_pos", "cpu_s")
MAX_GRID_CELLS = 20_000_000  # the configuration space's grid: 160 MB of clearances
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")  # a component's name: in files and paths


def _check_name(f: Fields, key: str, name: str) -> str:
    if not _NAME.match(name):
        raise f.error(key, f"{name[:80]!r} is not a usable name: letters, digits and _, "
                      f"starting with a letter, at most 64 characters")
    return name


_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,127}$")  # a scenario's: in file names


def run_name_problem(name: str) -> str | None:
    """What is wrong with ``name`` as a scenario's name, which names its results files
    (``results/NAME-seedN.json``), or None: letters, digits, ``_ . + -``, starting with a
    letter or digit, at most 128 characters, so that it can never leave the output folder."""
    if _RUN_NAME.match(name):
        return None
    shown = repr(name[:40]) + ("..." if len(name) > 40 else "")
    return (f"{shown} is not a usable name: letters, digits and _ . + -, starting with a letter "
            f"or digit, at most 128 characters (it names the results files)")


def _run_name(f: Fields, name: str) -> str:
    problem = run_name_problem(name)
    if problem is not None:
        raise f.error("name", problem)
    return name


def _component(registry: Registry, f: Fields, name: str, folder: Path, name_field: str,
               limit_s: float, shared: tuple[str, ...] = ()) -> ComponentSpec:
    """A component named ``name`` (or given by the table's ``class``), its parameters read
    from the rest of the table ``f`` (but the keys in ``shared``, which the caller reads); a
    plug-in's calls are limited to ``limit_s`` each (``plugin_timeout_s``)."""
    reference = f.string("class") if f.has("class") else None
    try:
        found = registry.resolve(name, reference, folder)
    except ComponentError as err:
        if reference is not None:
            raise f.error("class", str(err)) from None
        hint = f'; for a plug-in, set {f.path}.class = "module:Class"'
        raise ConfigError(f.file, name_field, f"{err}{hint}") from None
    params = read_params(f, found.params, (*shared, "class"))
    return ComponentSpec(name, found.factory, params, found.source, limit_s)


def _read_rates(f: Fields) -> Rates:
    k: RatesKeys = read_params(f, RatesKeys)
    return Rates(k.physics_hz, k.control_hz, k.lidar_hz, k.solver_iterations, k.cone_friction)


VARIATION_UNITS = (  # [robot.variation] key, RobotVariation field, the key's unit in SI
    ("wheel_radius_pct", "wheel_radius", 0.01),
    ("wheel_mismatch_pct", "wheel_mismatch", 0.01),
    ("wheel_base_pct", "wheel_base", 0.01),
    ("tyre_friction_pct", "tyre_friction", 0.01),
    ("mass_pct", "mass", 0.01),
    ("com_offset_mm", "com_offset", 0.001),
    ("motor_gain_pct", "motor_gain", 0.01),
    ("tyre_stiffness_pct", "tyre_stiffness", 0.01),
)


def _variation(keys: VariationKeys | str) -> RobotVariation:
    """``[robot.variation]``'s standard deviations in SI, or ``variation = "none"``'s."""
    if isinstance(keys, str):
        return NO_VARIATION
    return RobotVariation(**{field: getattr(keys, key) * unit
                             for key, field, unit in VARIATION_UNITS})


def _read_robot(f: Fields, here: Path) -> RobotConfig:
    if f.has("max_wheel_torque_nm"):
        raise f.error("max_wheel_torque_nm", "the motors are now a torque-speed line: set "
                      "stall_torque_nm and no_load_speed_rpm instead")
    raw = f.data.get("variation")
    if raw is not None and not isinstance(raw, dict) and raw != "none":
        raise f.error("variation", f'must be "none" or a table of standard deviations, '
                      f"not {str(raw)[:40]!r}")
    k: RobotKeys = read_params(f, RobotKeys)
    urdf = resources.resolve("urdf", k.urdf, here, (f.file, f.name("urdf")))
    if urdf.stat().st_size > MAX_URDF_BYTES:  # PyBullet reads it whole
        raise f.error("urdf", f"{urdf} is larger than {MAX_URDF_BYTES // MEGABYTE} MB")
    return RobotConfig(
        urdf=urdf, wheel_friction=k.wheel_friction, max_wheel_speed=k.max_wheel_speed_m_s,
        assumed_floor_friction=k.assumed_floor_friction,
        motor_time_constant=k.motor_time_constant_s, stall_torque=k.stall_torque_nm,
        no_load_speed=k.no_load_speed_rpm * 2 * math.pi / 60,
        encoder_ticks_per_rev=k.encoder_ticks_per_rev, settle_s=k.settle_s,
        variation=_variation(k.variation),
        tyre=Tyre(k.tyre_longitudinal_stiffness, k.tyre_cornering_stiffness),
        caster_rolling_resistance=k.caster_rolling_resistance)


def _read_lidar(f: Fields, rates: Rates) -> LidarConfig:
    for key in ("range_sigma_m", "bearing_sigma_deg", "noise_schedule"):
        if f.has(key):
            raise f.error(key, "the per-landmark noise is now [lidar.landmark_noise] "
                          "(range_sigma_m, bearing_sigma_deg, [[lidar.landmark_noise.schedule]])"
                          "; the rays have their own (ray_range_sigma_m, ray_dropout)")
    k: LidarKeys = read_params(f, LidarKeys)
    scan_period = 1.0 / rates.lidar_hz
    if k.scan_time_s > scan_period:
        raise f.error("scan_time_s", f"must be at most {scan_period:g}, not {k.scan_time_s:g}")
    noise = [NoiseStep(0.0, 0.0, 0.0)]
    if k.landmark_noise is not None:
        given = k.landmark_noise
        noise = [NoiseStep(0.0, given.range_sigma_m, math.radians(given.bearing_sigma_deg))]
        for i, step in enumerate(given.schedule):
            if i > 0 and step.from_s <= noise[-1].from_s:
                raise ConfigError(f.file, f.name(f"landmark_noise.schedule[{i}].from_s"),
                                  f"must be later than the step before ({noise[-1].from_s:g} s)")
            noise.append(NoiseStep(step.from_s, step.range_sigma_m,
                                   math.radians(step.bearing_sigma_deg)))
    poles = k.pole_detector
    if poles.min_points > k.rays:
        raise f.error("pole_detector.min_points", f"must be at most {k.rays}, not "
                      f"{poles.min_points}")
    return LidarConfig(math.radians(k.fov_deg), k.range_m, k.rays, tuple(noise),
                       ray_range_sigma=k.ray_range_sigma_m, ray_dropout=k.ray_dropout,
                       min_hits=k.min_hits, scan_time=k.scan_time_s, latency=k.latency_s,
                       detector=k.detector,
                       pole_detector=PoleDetectorConfig(
                           poles.radius_m, poles.radius_tolerance, poles.jump_m,
                           poles.min_points, poles.max_residual_m))


def _component_tables(f: Fields, names: Any) -> tuple[str, ...]:
    """The tables of ``[estimators]`` that are estimators' own: of one that runs (``names``,
    as the file gives them), of a plug-in (it has a ``class``) or of a known estimator."""
    running = set(names) if isinstance(names, list) else set()
    shared = {file_key(spec) for spec, _ in table_fields(EstimatorsKeys)}
    return tuple(key for key, value in f.data.items()
                 if isinstance(value, dict) and key not in shared
                 and (key in running or "class" in value or ESTIMATORS.find(key) is not None))


def _within(f: Fields, key: str, value: float, low: float, high: float) -> float:
    """A value taken from elsewhere (a calibration, the lidar's noise) held to the range the
    key itself would be."""
    if not low <= value <= high:
        raise f.error(key, f"must be from {low:g} to {high:g}, not {value:g}")
    return value


def _read_estimators(f: Fields, lidar: LidarConfig, folder: Path, limit_s: float,
                     calibrated: bool = True) -> EstimatorsConfig:
    components = _component_tables(f, f.data.get("run", list(DEFAULT_ESTIMATORS)))
    k: EstimatorsKeys = read_params(f, EstimatorsKeys, skip=components)
    names = list(k.run) if k.run is not None else list(DEFAULT_ESTIMATORS)
    if not names:
        raise f.error("run", "must be a non-empty array of names, not []")
    if len(set(names)) != len(names):
        raise f.error("run", "names the same entry twice")
    for i, name in enumerate(names):
        _check_name(f, f"run[{i}]", name)
        if name in SHARED_ESTIMATOR_TABLES:
            raise f.error(f"run[{i}]", f"{name!r} is the table of a setting every estimator "
                          f"shares, not an estimator")
    for i, (v, largest) in enumerate(zip(k.initial_sigma, (1e3, 1e3, 360.0), strict=True)):
        if not 0 < v <= largest:
            raise f.error(f"initial_sigma[{i}]", f"must be positive and at most {largest:g} "
                          f"({'degrees' if i == 2 else 'm'}), not {v:g}")
    calibration = _calibration(f, k.calibration, folder) if calibrated else None
    process = _process_noise(k.process_noise, calibration)
    sigma = k.sigma_points
    if calibration is not None:  # what the lab measured
        told = (calibration.range_sigma, calibration.bearing_sigma)
        bias = (calibration.range_bias, calibration.bearing_bias)
    else:  # the sensor's stated noise
        base = lidar.landmark_noise[0]
        told = (base.range_sigma or 0.05, base.bearing_sigma or math.radians(0.05))
        bias = (0.0, 0.0)
    range_sigma = (k.range_sigma_m if k.range_sigma_m is not None
                   else _within(f, "range_sigma_m", told[0], 1e-6, 1e3))
    bearing_sigma = math.radians(
        k.bearing_sigma_deg if k.bearing_sigma_deg is not None
        else _within(f, "bearing_sigma_deg", math.degrees(told[1]), 1e-6, 180.0))
    range_bias = k.range_bias_m if k.range_bias_m is not None else bias[0]
    bearing_bias = math.radians(k.bearing_bias_deg if k.bearing_bias_deg is not None
                                else math.degrees(bias[1]))
    specs = tuple(_component(ESTIMATORS, f.table(name), name, folder, f.name(f"run[{i}]"),
                             limit_s, shared=("association",)) for i, name in enumerate(names))
    association = _associations(f, k.association, names, lidar)
    if k.in_loop not in names:
        raise f.error("in_loop", f"{k.in_loop!r} must be one of the estimators that run "
                      f"({', '.join(names)})")
    for key in components:  # the table of an estimator that does not run this time
        if key not in names:
            _component(ESTIMATORS, f.table(key), _check_name(f, key, key), folder, f.name(key),
                       limit_s)
    return EstimatorsConfig(
        run=specs, in_loop=k.in_loop,
        initial_sigma=(k.initial_sigma[0], k.initial_sigma[1], math.radians(k.initial_sigma[2])),
        range_sigma=range_sigma, bearing_sigma=bearing_sigma,
        gate_probability=None if k.gate_probability >= 1.0 else k.gate_probability,
        process_noise=process,
        sigma_points=SigmaPointsConfig(alpha=sigma.alpha, beta=sigma.beta, kappa=sigma.kappa),
        initial=k.initial, kinematics=_kinematics(k.kinematics, calibration),
        range_bias=range_bias, bearing_bias=bearing_bias,
        calibration=None if calibration is None else calibration.path,
        watchdog=_watchdog(k.watchdog), association=association,
        jcbb_max_nodes=k.jcbb_max_nodes, map_resolution=k.map_resolution_m)


def _associations(f: Fields, shared: str | None, names: list[str],
                  lidar: LidarConfig) -> tuple[tuple[str, str], ...]:
    """How each estimator pairs the lidar's detections with the map: its own table's
    ``association``, else ``[estimators] association``, else ``known`` with the oracle
    detector and ``jcbb`` with the scan detector, which names no pole."""
    default = shared or ("known" if lidar.detector == "oracle" else "jcbb")
    chosen = []
    for name in names:
        table = f.table(name)
        own = table.string("association", choices=ASSOCIATIONS) if table.has("association") \
            else None
        method = own or default
        if method == "known" and lidar.detector != "oracle":
            where = f"{name}.association" if own else "association"
            raise f.error(where, f'"known" needs names for the poles, and the {lidar.detector} '
                          'detector gives none: use "nearest" or "jcbb"')
        chosen.append((name, method))
    return tuple(chosen)


def _watchdog(k: WatchdogKeys) -> WatchdogConfig:
    return WatchdogConfig(
        window_scans=k.window_scans, probability=k.probability, gated_share=k.gated_share,
        min_gated=k.min_gated, lost_scans=k.lost_scans, lost_nis=k.lost_nis,
        relocalise=k.relocalise, fix_observations=k.fix_observations,
        spin=math.radians(k.spin_deg_s), look_every=math.radians(k.look_every_deg),
        look_s=k.look_s, resume_sigma_m=k.resume_sigma_m,
        resume_sigma=math.radians(k.resume_sigma_deg))


def _pose(f: Fields, key: str, pose: tuple[float, float, float],
          largest_m: float = math.inf) -> tuple[float, float, float]:
    """An [x, y, heading] as read: x and y [m] within +/-``largest_m``, the heading in degrees
    within +/-360, returned in radians."""
    x, y, heading = pose
    for i, (value, limit) in enumerate(((x, largest_m), (y, largest_m), (heading, 360.0))):
        if abs(value) > limit:
            unit = "degrees" if i == 2 else "m"
            raise f.error(f"{key}[{i}]", f"must lie within +/-{limit:g} {unit}, not {value:g}")
    return x, y, math.radians(heading)


def _read_fault(f: Fields, duration_s: float) -> Fault:
    kind = f.string("kind", choices=FAULT_KINDS)
    k = read_params(f, FAULT_KEYS[kind])
    if isinstance(k, KidnapKeys):
        if k.at_s > duration_s:
            raise f.error("at_s", f"must be at most {duration_s:g}, not {k.at_s:g}")
        dx, dy, dheading = _pose(f, "offset", k.offset, largest_m=100.0)
        return Fault(kind, k.at_s, k.at_s, offset=(dx, dy, dheading))
    if k.from_s > duration_s:
        raise f.error("from_s", f"must be at most {duration_s:g}, not {k.from_s:g}")
    if isinstance(k, WheelFaultKeys):
        return Fault(kind, k.from_s, k.to_s, wheel=WHEELS.index(k.wheel))
    if isinstance(k, SpuriousKeys):
        return Fault(kind, k.from_s, k.to_s, rate_hz=k.rate_hz)
    if isinstance(k, LidarBiasKeys):
        return Fault(kind, k.from_s, k.to_s, range_bias=k.range_m,
                     bearing_bias=math.radians(k.bearing_deg))
    return Fault(kind, k.from_s, k.to_s)


def _read_faults(f: Fields, duration_s: float) -> tuple[Fault, ...]:
    """``[[faults]]``: each with its ``kind`` and that kind's keys (config.keys.FAULT_KEYS)."""
    return tuple(_read_fault(table, duration_s) for table in f.tables("faults"))


def _calibration(f: Fields, name: str | None, folder: Path) -> Calibration | None:
    """The calibration file ``estimators.calibration`` names (a shipped name or a path), read;
    ``"none"`` (as a scenario that extends a calibrated one may say) for none."""
    if name is None or name == "none":  # the lidar's stated noise, the default Q, the nominal
        return None  # robot
    path = resources.resolve("calibration", name, folder, (f.file, f.name("calibration")))
    return read_calibration(path)


def _process_noise(k: ProcessNoiseKeys, calibration: Calibration | None) -> ProcessNoiseConfig:
    """``[estimators.process_noise]``: each key given overrides the calibration's (or the
    default, the paper's speed_turn model with sigma_v 0.05 m/s, sigma_gamma 0.05 deg)."""
    base = calibration.process_noise if calibration is not None else DEFAULT_PROCESS_NOISE

    def given(value: Any, default: Any) -> Any:
        return default if value is None else value

    return ProcessNoiseConfig(
        model=given(k.model, base.model), sigma_v=given(k.sigma_v_m_s, base.sigma_v),
        sigma_gamma=math.radians(given(k.sigma_gamma_deg, math.degrees(base.sigma_gamma))),
        wheel_k=given(k.wheel_k, base.wheel_k),
        wheel_floor=given(k.wheel_floor_m, base.wheel_floor),
        wheel_c=given(k.wheel_c, base.wheel_c),
        wheel_common=given(k.wheel_common, base.wheel_common),
        per_friction=given(k.per_friction, base.per_friction))


def _kinematics(k: KinematicsKeys, calibration: Calibration | None) -> Kinematics:
    """``[estimators.kinematics]``: the odometry's wheel radii and wheel base, each key given
    overriding the calibration's (or the nominal robot's)."""
    base = calibration.kinematics if calibration is not None else NOMINAL_KINEMATICS
    return Kinematics(base.wheel_radius_l if k.wheel_radius_l_m is None else k.wheel_radius_l_m,
                      base.wheel_radius_r if k.wheel_radius_r_m is None else k.wheel_radius_r_m,
                      base.wheel_base if k.wheel_base_m is None else k.wheel_base_m)


def _default_name(f: Fields, given: str | None, fallback: str) -> str:
    """A component's name: ``name``, else the class's own name, else ``fallback``."""
    if given is not None:
        return _check_name(f, "name", given)
    reference = f.data.get("class")
    if isinstance(reference, str) and ":" in reference:
        return reference.rsplit(":", 1)[1].split(".")[0]
    return fallback


def _own_keys(kind: type) -> tuple[str, ...]:
    return tuple(file_key(spec) for spec, _ in table_fields(kind))


def _read_planner(f: Fields, world: World, folder: Path,
                  limit_s: float) -> tuple[PlanningConfig, ReplanConfig]:
    k: PlannerKeys = read_params(f, PlannerKeys, finish=False)
    name = _default_name(f, k.name, DEFAULT_PLANNER)
    width = world.bounds_max[0] - world.bounds_min[0]
    height = world.bounds_max[1] - world.bounds_min[1]
    cells = (width / k.resolution_m + 1) * (height / k.resolution_m + 1)
    if cells > MAX_GRID_CELLS:
        raise f.error("resolution_m", f"{k.resolution_m:g} m makes a grid of {cells:.3g} cells "
                      f"over this world, more than {MAX_GRID_CELLS:.3g}: choose a coarser one")
    replan = ReplanConfig(stray=k.replan_stray_m, stall_s=k.replan_stall_s,
                          progress=k.replan_progress_m, max_replans=k.max_replans,
                          stop_for_unmapped=(k.stop_for_unmapped
                                             if k.stop_for_unmapped is not None
                                             else bool(world.people)),
                          lookahead=k.unmapped_lookahead_m, blocked_s=k.blocked_replan_s)
    spec = _component(PLANNERS, f, name, folder, f.name("name"), limit_s,
                      _own_keys(PlannerKeys))
    return PlanningConfig(spec, k.margin_m, k.resolution_m), replan


def _read_controller(f: Fields, folder: Path, limit_s: float) -> ControllerConfig:
    k: ControllerKeys = read_params(f, ControllerKeys, finish=False)
    name = _default_name(f, k.name, DEFAULT_CONTROLLER)
    spec = _component(CONTROLLERS, f, name, folder, f.name("name"), limit_s,
                      _own_keys(ControllerKeys))
    return ControllerConfig(spec, k.goal_tolerance_m)


def _read_sensors(root: Fields, folder: Path, limit_s: float) -> tuple[ComponentSpec, ...]:
    """``[[sensors]]``: each a sensor by registered name or import path, with its settings;
    every name once, and none of the robot's own."""
    specs: list[ComponentSpec] = []
    for f in root.tables("sensors"):
        k: SensorKeys = read_params(f, SensorKeys, finish=False)
        if k.name is None and k.reference is None:
            raise f.error("name", "name a registered sensor, or give its class = "
                          "\"module:Class\"")
        name = _default_name(f, k.name, "")
        if name in ROBOT_SENSORS or name in (spec.name for spec in specs):
            raise f.error("name", f"{name!r} is already a sensor of the run (the robot's own: "
                          f"{', '.join(ROBOT_SENSORS)}); give it another name")
        specs.append(_component(SENSORS, f, name, folder, f.name("name"), limit_s,
                                _own_keys(SensorKeys)))
    return tuple(specs)


def _read_reference(f: Fields) -> tuple[dict[str, dict[str, float]], str]:
    source = f.string("source", "")
    numbers: dict[str, dict[str, float]] = {}
    for name in [key for key in f.data if key != "source"]:
        row = f.table(_check_name(f, name, name))
        numbers[name] = {key: row.number(key) for key in REFERENCE_METRICS if row.has(key)}
        row.finish()
    f.finish()
    return numbers, source


def _read_world(root: Fields, given: GeneratedWorldKeys | str, path: Path, here: Path,
                world_seed: int | None) -> tuple[World, Any]:
    """The scenario's world: a file (a path or a shipped name), or generated from a table
    ``{ generate = KIND, seed = S, size = [W, H] }`` (then also what the generator drew, for
    the start and the goal)."""
    if isinstance(given, str):
        if world_seed is not None:
            raise root.error("world", "a world drawn anew for every seed (--vary world) must "
                             "be generated: world = { generate = \"rooms\", seed = 0 }")
        world_path = resources.resolve("world", given, here, (path, "world"))
        return load_world(world_path), None
    from testbed.worlds.from_map import GridError
    from testbed.worlds.generate import MAX_SIZE, MIN_SIZE, generate, world_document

    f = root.table("world")
    if given.size is not None:
        for i, side in enumerate(given.size):
            if not MIN_SIZE <= side <= MAX_SIZE:
                raise f.error(f"size[{i}]", f"must be from {MIN_SIZE:g} to {MAX_SIZE:g} m, "
                              f"not {side:g}")
    drawn = generate(given.generate, given.seed if world_seed is None else world_seed,
                     given.size)
    try:
        text = world_document(drawn, f"{given.generate}-seed{drawn.seed}")
    except GridError as err:
        raise f.error("size" if given.size else "generate", str(err)) from None
    return world_from_document(tomllib.loads(text), path), drawn


def _with_people(root: Fields, world: World, footprint: Footprint) -> World:
    """The world with the scenario's ``[[people]]`` walking in it beside its own, clear of
    its ``footprint``."""
    tables = root.tables("people")
    if not tables:
        return world
    keys = tuple(read_params(table, PersonKeys) for table in tables)
    added = read_people(root, keys, world.bounds_min, world.bounds_max, footprint,
                        len(world.people))
    return dataclasses.replace(world, people=world.people + added)


def _check_place(f: Fields, key: str, footprint: Footprint, xy: tuple[float, ...]) -> None:
    problem = placement_problem(footprint, xy, float(footprint.distance([xy[:2]])[0]), 0.0, "")
    if problem:
        raise f.error(key, problem)


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` laid over it, tables merged key by key."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _scenario_data(path: Path, seen: tuple[Path, ...] = (),
                   chain: list[Path] | None = None) -> dict[str, Any]:
    """A scenario file's table, with the scenario it ``extends`` (if any) laid under it; each
    file it extends is appended to ``chain``, nearest first."""
    data = load_toml(path)
    if "extends" not in data:
        return data
    parent = data.pop("extends")
    if not isinstance(parent, str):
        raise ConfigError(path, "extends", f"must be a scenario name or path, not {quoted(parent)}")
    base = resources.resolve("scenario", parent, path.parent, (path, "extends"))
    if base.resolve() in seen or base.resolve() == path.resolve():
        raise ConfigError(path, "extends", f"{quoted(parent)} extends this file again (a cycle)")
    if chain is not None:
        chain.append(base)
    inherited = _scenario_data(base, (*seen, path.resolve()), chain)
    for own in ("name", "description", "expect"):  # each scenario says what it is for
        inherited.pop(own, None)
    return _merge(inherited, data)


def scenario_document(path: Path) -> dict[str, Any]:
    """A scenario file's settings as read, with those of the scenarios it ``extends`` laid
    under them (unchecked)."""
    return _scenario_data(path)


def load_scenario(source: str | os.PathLike[str], calibrated: bool = True,
                  world_seed: int | None = None) -> Scenario:
    """Read and validate a scenario file (and the world it names): ``source`` is a path, or a
    ``str`` that is a shipped scenario's name (``"paper"``) or a path (it ends in ``.toml`` or
    holds a separator; relative to the working directory). A scenario may say
    ``extends = "other"`` to start from another scenario's settings and change some; its own
    name, description and expectations are never inherited, and paths (and plug-in modules)
    are taken relative to this file. With ``calibrated`` false the estimators' calibration
    file is not read (``testbed calibrate`` makes it). A generated world (``world = {
    generate = ... }``) is drawn from ``world_seed`` when given (``testbed sweep --vary
    world``), else from its own ``seed``."""
    path = find_scenario(source) if isinstance(source, str) else Path(source)
    extends: list[Path] = []
    root = Fields(_scenario_data(path, chain=extends), path)
    here = path.parent
    k: ScenarioKeys = read_params(root, ScenarioKeys, finish=False)
    name = _run_name(root, k.name if k.name is not None else path.stem)
    world, generated = _read_world(root, k.world, path, here, world_seed)
    if generated is not None and k.start is None and k.goal is None:
        from testbed.worlds.generate import ROBOT_CLEARANCE, endpoints

        start_deg, goal = endpoints(generated, world, ROBOT_CLEARANCE)  # in different rooms
        start = (start_deg[0], start_deg[1], math.radians(start_deg[2]))
    else:
        if generated is not None and (k.start is None or k.goal is None):
            raise root.error("start" if k.start is None else "goal",
                             "give both start and goal, or neither (a generated world's "
                             "generator then picks them, in different rooms)")
        if k.start is None or k.goal is None:
            raise root.error("start" if k.start is None else "goal", "is required but missing")
        start = _pose(root, "start", k.start)  # x, y inside the bounds: _check_place
        goal = k.goal
    waypoints = k.waypoints
    duration_s = k.duration_s
    footprint = world_footprint(world)  # the people walking in it are no part of it
    world = _with_people(root, world, footprint)
    _check_place(root, "start", footprint, start)
    _check_place(root, "goal", footprint, goal)
    for i, point in enumerate(waypoints):
        _check_place(root, f"waypoints[{i}]", footprint, point)
    rates = _read_rates(root.table("rates"))
    lidar = _read_lidar(root.table("lidar"), rates)
    reference, reference_source = _read_reference(root.table("reference"))
    limit_s = k.plugin_timeout_s
    planner, replan = _read_planner(root.table("planner"), world, here, limit_s)
    robot = _read_robot(root.table("robot"), here)
    controller = _read_controller(root.table("controller"), here, limit_s)
    estimators = _read_estimators(root.table("estimators"), lidar, here, limit_s, calibrated)
    _check_run_size(root, duration_s, rates.control_hz, len(estimators.run))
    scenario = Scenario(
        name=name, description=k.description, path=path, world=world, seed=k.seed,
        duration_s=duration_s, start=(start[0], start[1], start[2]), goal=(goal[0], goal[1]),
        waypoints=waypoints, rates=rates, robot=robot, lidar=lidar, controller=controller,
        estimators=estimators, planner=planner, replan=replan,
        reference=reference, reference_source=reference_source,
        faults=_read_faults(root, duration_s), sensors=_read_sensors(root, here, limit_s),
        expect=read_expectations(root.table("expect"), [spec.name for spec in estimators.run]),
        extends=tuple(extends),
    )
    root.finish()
    return scenario


MAX_RUN_ROWS = 10_000_000  # control ticks times estimators: about 1 GB of trace


def _check_run_size(root: Fields, duration_s: float, control_hz: int, estimators: int) -> None:
    """A run's trace is allocated for its whole time limit: keep it within MAX_RUN_ROWS."""
    ticks = duration_s * control_hz
    if ticks * max(estimators, 1) > MAX_RUN_ROWS:
        raise root.error("duration_s", f"{duration_s:g} s at {control_hz} Hz with "
                         f"{estimators} estimators is {ticks * max(estimators, 1):.3g} rows of "
                         f"trace, beyond the {MAX_RUN_ROWS:,} a run may hold: shorten it")


def calibration_named(path: Path) -> str | None:
    """What a scenario file's ``estimators.calibration`` says (inherited through ``extends``),
    unread; None if it names none."""
    estimators = _scenario_data(path).get("estimators", {})
    value = estimators.get("calibration") if isinstance(estimators, dict) else None
    return value if isinstance(value, str) else None


def files_read(scenario: Scenario) -> list[tuple[str, Path]]:
    """Every file a run of ``scenario`` reads, what each is and its path: the scenario file and
    those it extends, its world's file and the map (YAML and image) it was imported from, its
    calibration, its robot's URDF, and each plug-in's module. No command writes onto one."""
    files = [("the scenario file", scenario.path)]
    files += [("a scenario file it extends", path) for path in scenario.extends]
    files += world_files_read(scenario.world)
    if scenario.estimators.calibration is not None:
        files.append(("the calibration file", scenario.estimators.calibration))
    files.append(("the robot's URDF", scenario.robot.urdf))
    specs = [*scenario.estimators.run, scenario.planner.spec, scenario.controller.spec,
             *scenario.sensors]
    for spec in specs:
        if spec.source == "testbed":
            continue
        try:
            module = inspect.getsourcefile(spec.factory)
        except TypeError:  # built in: no file
            continue
        if module is not None:
            files.append((f"the module of the plug-in {spec.name}", Path(module)))
    return files


def find_scenario(name_or_path: str | None) -> Path:
    """A scenario file by shipped name or path; ``None`` is the default scenario."""
    return resources.resolve("scenario", name_or_path or DEFAULT_SCENARIO, Path.cwd())
