"""Scenario files: which world, which robot, the sensors, the route, the estimators, the
planner and the controller (README, "Scenarios").

Loading validates everything and returns a frozen :class:`~testbed.config.types.Scenario`; a problem
is a one-line :class:`~testbed.core.errors.ConfigError` naming the file and the field. Estimators,
planners and controllers are found by name or import path through :mod:`testbed.config.registry`,
and their own tables are read into their parameter dataclasses.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from testbed.config import resources
from testbed.config.fields import Fields, load_toml, read_params
from testbed.config.registry import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    DEFAULT_ESTIMATORS,
    DEFAULT_IN_LOOP,
    DEFAULT_PLANNER,
    ESTIMATORS,
    PLANNERS,
    ComponentError,
    Registry,
)
from testbed.config.types import (
    DEFAULT_PHYSICS_HZ,
    DEFAULT_PROCESS_NOISE,
    DEFAULT_SOLVER_ITERATIONS,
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
    ProcessNoiseConfig,
    Rates,
    ReplanConfig,
    RobotConfig,
    RobotVariation,
    Scenario,
    SigmaPointsConfig,
    WatchdogConfig,
    World,
)
from testbed.core.errors import ConfigError
from testbed.evaluation.expect import read_expectations
from testbed.scenario.calibration_file import read_calibration
from testbed.worlds.footprint import Footprint, placement_problem, world_footprint
from testbed.worlds.loading import load_world, world_from_document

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
               shared: tuple[str, ...] = ()) -> ComponentSpec:
    """A component named ``name`` (or given by the table's ``class``), its parameters read
    from the rest of the table ``f`` (but the keys in ``shared``, which the caller reads)."""
    reference = f.string("class") if f.has("class") else None
    try:
        found = registry.resolve(name, reference, folder)
    except ComponentError as err:
        if reference is not None:
            raise f.error("class", str(err)) from None
        hint = f'; for a plug-in, set {f.path}.class = "module:Class"'
        raise ConfigError(f.file, name_field, f"{err}{hint}") from None
    params = read_params(f, found.params, (*shared, "class"))
    return ComponentSpec(name, found.factory, params, found.source)


def _read_rates(f: Fields) -> Rates:
    physics_hz = f.integer("physics_hz", DEFAULT_PHYSICS_HZ, minimum=240, maximum=20_000)
    control_hz = f.integer("control_hz", 50, minimum=1, maximum=physics_hz)
    lidar_hz = f.integer("lidar_hz", 5, minimum=1, maximum=control_hz)
    iterations = f.integer("solver_iterations", DEFAULT_SOLVER_ITERATIONS, minimum=1,
                           maximum=10_000)
    cone = f.boolean("cone_friction", False)
    f.finish()
    if physics_hz % control_hz:
        raise f.error("control_hz", f"must divide physics_hz ({physics_hz}), not {control_hz}")
    if control_hz % lidar_hz:
        raise f.error("lidar_hz", f"must divide control_hz ({control_hz}), not {lidar_hz}")
    return Rates(physics_hz, control_hz, lidar_hz, iterations, cone)


VARIATION_KEYS = (  # [robot.variation] key, RobotVariation field, unit factor, largest sd
    ("wheel_radius_pct", "wheel_radius", 0.01, 10.0),
    ("wheel_mismatch_pct", "wheel_mismatch", 0.01, 10.0),
    ("wheel_base_pct", "wheel_base", 0.01, 20.0),
    ("tyre_friction_pct", "tyre_friction", 0.01, 30.0),
    ("mass_pct", "mass", 0.01, 30.0),
    ("com_offset_mm", "com_offset", 0.001, 10.0),
    ("motor_gain_pct", "motor_gain", 0.01, 30.0),
)


def _read_variation(f: Fields) -> RobotVariation:
    """``[robot.variation]``: standard deviations, or ``variation = "none"``."""
    raw = f.data.get("variation")
    if raw is not None and not isinstance(raw, dict):
        if raw != "none":
            raise f.error("variation", f'must be "none" or a table of standard deviations, '
                          f"not {str(raw)[:40]!r}")
        f.string("variation")
        return NO_VARIATION
    table = f.table("variation")
    default = RobotVariation()
    sds = {field: table.number(key, getattr(default, field) / unit, minimum=0.0,
                               maximum=largest) * unit
           for key, field, unit, largest in VARIATION_KEYS}
    table.finish()
    return RobotVariation(**sds)


def _read_robot(f: Fields, here: Path) -> RobotConfig:
    urdf = resources.resolve("urdf", f.string("urdf", "diffbot"), here, (f.file, f.name("urdf")))
    if f.has("max_wheel_torque_nm"):
        raise f.error("max_wheel_torque_nm", "the motors are now a torque-speed line: set "
                      "stall_torque_nm and no_load_speed_rpm instead")
    d = RobotConfig(urdf=urdf)
    config = RobotConfig(
        urdf=urdf,
        wheel_friction=f.number("wheel_friction", d.wheel_friction, positive=True,
                                maximum=100.0),
        max_wheel_speed=f.number("max_wheel_speed_m_s", d.max_wheel_speed, positive=True,
                                 maximum=100.0),
        motor_time_constant=f.number("motor_time_constant_s", d.motor_time_constant,
                                     minimum=0.0, maximum=10.0),
        stall_torque=f.number("stall_torque_nm", d.stall_torque, positive=True,
                              maximum=1000.0),
        no_load_speed=f.number("no_load_speed_rpm", d.no_load_speed * 60 / (2 * math.pi),
                               positive=True, maximum=1e6) * 2 * math.pi / 60,
        encoder_ticks_per_rev=f.number("encoder_ticks_per_rev", d.encoder_ticks_per_rev,
                                       minimum=0.0, maximum=1e9),
        settle_s=f.number("settle_s", d.settle_s, minimum=0.0, maximum=10.0),
        variation=_read_variation(f),
    )
    f.finish()
    return config


def _read_noise_step(f: Fields, from_s: float) -> NoiseStep:
    return NoiseStep(from_s, f.number("range_sigma_m", minimum=0.0, maximum=1e3),
                     math.radians(f.number("bearing_sigma_deg", minimum=0.0, maximum=1e3)))


def _read_lidar(f: Fields, rates: Rates) -> LidarConfig:
    for key in ("range_sigma_m", "bearing_sigma_deg", "noise_schedule"):
        if f.has(key):
            raise f.error(key, "the per-landmark noise is now [lidar.landmark_noise] "
                          "(range_sigma_m, bearing_sigma_deg, [[lidar.landmark_noise.schedule]])"
                          "; the rays have their own (ray_range_sigma_m, ray_dropout)")
    d = LidarConfig(0.0, 0.0, 0, ())
    fov = math.radians(f.number("fov_deg", 90.0, positive=True, maximum=360.0))
    max_range = f.number("range_m", 0.5, positive=True, maximum=1e3)
    rays = f.integer("rays", 91, minimum=2, maximum=16383)  # PyBullet's batch holds 16383
    min_hits = f.integer("min_hits", d.min_hits, minimum=1, maximum=rays)
    ray_sigma = f.number("ray_range_sigma_m", d.ray_range_sigma, minimum=0.0, maximum=max_range)
    dropout = f.number("ray_dropout", d.ray_dropout, minimum=0.0, maximum=1.0)
    scan_period = 1.0 / rates.lidar_hz
    scan_time = f.number("scan_time_s", d.scan_time, minimum=0.0, maximum=scan_period)
    latency = f.number("latency_s", d.latency, minimum=0.0, maximum=10.0)
    noise = [NoiseStep(0.0, 0.0, 0.0)]
    if f.has("landmark_noise"):
        table = f.table("landmark_noise")
        noise = [_read_noise_step(table, 0.0)]
        for step in table.tables("schedule"):
            from_s = step.number("from_s", minimum=0.0, maximum=1e9)
            if from_s <= noise[-1].from_s and len(noise) > 1:
                raise step.error("from_s",
                                 f"must be later than the step before ({noise[-1].from_s:g} s)")
            noise.append(_read_noise_step(step, from_s))
            step.finish()
        table.finish()
    f.finish()
    return LidarConfig(fov, max_range, rays, tuple(noise), ray_range_sigma=ray_sigma,
                       ray_dropout=dropout, min_hits=min_hits, scan_time=scan_time,
                       latency=latency)


def _read_estimators(f: Fields, lidar: LidarConfig, folder: Path,
                     calibrated: bool = True) -> EstimatorsConfig:
    names = f.value_list("run", list(DEFAULT_ESTIMATORS))
    for i, name in enumerate(names):
        _check_name(f, f"run[{i}]", name)
        if name in SHARED_ESTIMATOR_TABLES:
            raise f.error(f"run[{i}]", f"{name!r} is the table of a setting every estimator "
                          f"shares, not an estimator")
    in_loop = f.string("in_loop", DEFAULT_IN_LOOP)  # one of them: checked once they are known
    sx, sy, sth = f.vector("initial_sigma", 3, [0.01, 0.01, 1.0])
    for i, (v, largest) in enumerate(((sx, 1e3), (sy, 1e3), (sth, 360.0))):
        if not 0 < v <= largest:
            raise f.error(f"initial_sigma[{i}]", f"must be positive and at most {largest:g} "
                          f"({'degrees' if i == 2 else 'm'}), not {v:g}")
    calibration = _read_calibration_key(f, folder) if calibrated else None
    if not calibrated:
        f.string("calibration", "")
    process = _read_process_noise(f.table("process_noise"), calibration)
    sigma = f.table("sigma_points")
    sigma_points = SigmaPointsConfig(alpha=sigma.number("alpha", 1.0, positive=True,
                                                        maximum=10.0),
                                     beta=sigma.number("beta", 2.0, minimum=-1e3, maximum=1e3),
                                     kappa=sigma.number("kappa", 0.0, minimum=-3.0,
                                                        maximum=1e3))
    sigma.finish()
    if sigma_points.alpha**2 * (3 + sigma_points.kappa) <= 0:
        raise sigma.error("kappa", "alpha^2 (3 + kappa) must be positive")
    gate = f.number("gate_probability", 0.999, positive=True, maximum=1.0)
    initial = f.string("initial", "draw", choices=("draw", "truth"))
    if calibration is not None:  # what the lab measured
        told = (calibration.range_sigma, calibration.bearing_sigma)
        bias = (calibration.range_bias, calibration.bearing_bias)
    else:  # the sensor's stated noise
        base = lidar.landmark_noise[0]
        told = (base.range_sigma or 0.05, base.bearing_sigma or math.radians(0.05))
        bias = (0.0, 0.0)
    range_sigma = f.number("range_sigma_m", told[0], minimum=1e-6, maximum=1e3)
    bearing_sigma = math.radians(f.number("bearing_sigma_deg", math.degrees(told[1]),
                                          minimum=1e-6, maximum=180.0))
    range_bias = f.number("range_bias_m", bias[0], minimum=-1e3, maximum=1e3)
    bearing_bias = math.radians(f.number("bearing_bias_deg", math.degrees(bias[1]),
                                         minimum=-180.0, maximum=180.0))
    kinematics = _read_kinematics(f.table("kinematics"), calibration)
    watchdog = _read_watchdog(f.table("watchdog"))
    specs = tuple(_component(ESTIMATORS, f.table(name), name, folder, f.name(f"run[{i}]"))
                  for i, name in enumerate(names))
    if in_loop not in names:
        raise f.error("in_loop", f"{in_loop!r} must be one of the estimators that run "
                      f"({', '.join(names)})")
    for key, value in f.data.items():  # the table of an estimator that does not run this time
        if key in names or key in SHARED_ESTIMATOR_TABLES or not isinstance(value, dict):
            continue
        if "class" in value or ESTIMATORS.find(key) is not None:
            _component(ESTIMATORS, f.table(key), _check_name(f, key, key), folder, f.name(key))
    f.finish()
    return EstimatorsConfig(
        run=specs, in_loop=in_loop, initial_sigma=(sx, sy, math.radians(sth)),
        range_sigma=range_sigma, bearing_sigma=bearing_sigma,
        gate_probability=None if gate >= 1.0 else gate, process_noise=process,
        sigma_points=sigma_points, initial=initial, kinematics=kinematics,
        range_bias=range_bias, bearing_bias=bearing_bias,
        calibration=None if calibration is None else calibration.path, watchdog=watchdog)


def _read_watchdog(f: Fields) -> WatchdogConfig:
    d = WatchdogConfig()
    config = WatchdogConfig(
        window_scans=f.integer("window_scans", d.window_scans, minimum=1, maximum=10_000),
        probability=f.number("probability", d.probability, positive=True, maximum=1.0 - 1e-12),
        gated_share=f.number("gated_share", d.gated_share, minimum=0.0, maximum=1.0),
        min_gated=f.integer("min_gated", d.min_gated, minimum=1, maximum=1_000_000),
        lost_scans=f.integer("lost_scans", d.lost_scans, minimum=1, maximum=10_000),
        lost_nis=f.number("lost_nis", d.lost_nis, positive=True, maximum=1e12),

        relocalise=f.boolean("relocalise", d.relocalise),
        fix_observations=f.integer("fix_observations", d.fix_observations, minimum=2,
                                   maximum=10_000),
        spin=math.radians(f.number("spin_deg_s", math.degrees(d.spin), positive=True,
                                   maximum=3600.0)),
        look_every=math.radians(f.number("look_every_deg", math.degrees(d.look_every),
                                         positive=True, maximum=360.0)),
        look_s=f.number("look_s", d.look_s, minimum=0.0, maximum=60.0),
        resume_sigma_m=f.number("resume_sigma_m", d.resume_sigma_m, positive=True,
                                maximum=1e3),
        resume_sigma=math.radians(f.number("resume_sigma_deg", math.degrees(d.resume_sigma),
                                           positive=True, maximum=360.0)))
    f.finish()
    return config


def _pose(f: Fields, key: str, largest_m: float = math.inf) -> tuple[float, float, float]:
    """An [x, y, heading] array: x and y [m] within +/-``largest_m``, the heading in degrees
    within +/-360, returned in radians."""
    x, y, heading = f.vector(key, 3)
    for i, (value, limit) in enumerate(((x, largest_m), (y, largest_m), (heading, 360.0))):
        if abs(value) > limit:
            unit = "degrees" if i == 2 else "m"
            raise f.error(f"{key}[{i}]", f"must lie within +/-{limit:g} {unit}, not {value:g}")
    return x, y, math.radians(heading)


def _read_fault(f: Fields, duration_s: float) -> Fault:
    kind = f.string("kind", choices=FAULT_KINDS)
    if kind == "kidnap":
        at_s = f.number("at_s", minimum=0.0, maximum=duration_s)
        dx, dy, dheading = _pose(f, "offset", largest_m=100.0)
        f.finish()
        return Fault(kind, at_s, at_s, offset=(dx, dy, dheading))
    from_s = f.number("from_s", minimum=0.0, maximum=duration_s)
    to_s = f.number("to_s", maximum=1e9)
    if to_s <= from_s:
        raise f.error("to_s", f"must be later than from_s ({from_s:g} s), not {to_s:g}")
    fault = Fault(kind, from_s, to_s)
    if kind in ("encoder_freeze", "wheel_stall"):
        fault = Fault(kind, from_s, to_s, wheel=WHEELS.index(f.string("wheel", choices=WHEELS)))
    elif kind == "spurious_landmarks":
        fault = Fault(kind, from_s, to_s, rate_hz=f.number("rate_hz", positive=True,
                                                           maximum=1000.0))
    elif kind == "lidar_bias":
        fault = Fault(kind, from_s, to_s,
                      range_bias=f.number("range_m", 0.0, minimum=-10.0, maximum=10.0),
                      bearing_bias=math.radians(f.number("bearing_deg", 0.0, minimum=-180.0,
                                                         maximum=180.0)))
    f.finish()
    return fault


def _read_faults(f: Fields, duration_s: float) -> tuple[Fault, ...]:
    """``[[faults]]``: each with its ``kind`` and that kind's keys (README, "Faults")."""
    return tuple(_read_fault(table, duration_s) for table in f.tables("faults"))


def _read_calibration_key(f: Fields, folder: Path) -> Calibration | None:
    """The calibration file ``estimators.calibration`` names (a shipped name or a path), read;
    ``"none"`` (as a scenario that extends a calibrated one may say) for none."""
    if not f.has("calibration"):
        return None
    name = f.string("calibration")
    if name == "none":  # the lidar's stated noise, the default Q, the nominal robot
        return None
    path = resources.resolve("calibration", name, folder, (f.file, f.name("calibration")))
    return read_calibration(path)


def _read_process_noise(noise: Fields, calibration: Calibration | None) -> ProcessNoiseConfig:
    """``[estimators.process_noise]``: each key given overrides the calibration's (or the
    default, the paper's speed_turn model with sigma_v 0.05 m/s, sigma_gamma 0.05 deg)."""
    base = calibration.process_noise if calibration is not None else DEFAULT_PROCESS_NOISE
    process = ProcessNoiseConfig(
        model=noise.string("model", base.model, choices=("speed_turn", "wheel")),
        sigma_v=noise.number("sigma_v_m_s", base.sigma_v, positive=True, maximum=1e3),
        sigma_gamma=math.radians(noise.number("sigma_gamma_deg", math.degrees(base.sigma_gamma),
                                              positive=True, maximum=180.0)),
        wheel_k=noise.number("wheel_k", base.wheel_k, minimum=0.0, maximum=1e3),
        wheel_floor=noise.number("wheel_floor_m", base.wheel_floor, positive=True, maximum=1e3),
        wheel_c=noise.number("wheel_c", base.wheel_c, minimum=0.0, maximum=1e3),
        wheel_common=noise.number("wheel_common", base.wheel_common, minimum=0.0, maximum=1e3),
        per_friction=noise.boolean("per_friction", base.per_friction))
    noise.finish()
    return process


def _read_kinematics(f: Fields, calibration: Calibration | None) -> Kinematics:
    """``[estimators.kinematics]``: the odometry's wheel radii and wheel base, each key given
    overriding the calibration's (or the nominal robot's)."""
    base = calibration.kinematics if calibration is not None else NOMINAL_KINEMATICS

    def value(key: str, default: float | None) -> float | None:
        if not f.has(key):
            return default
        return f.number(key, minimum=1e-3, maximum=100.0)  # from a millimetre to 100 m

    kinematics = Kinematics(value("wheel_radius_l_m", base.wheel_radius_l),
                            value("wheel_radius_r_m", base.wheel_radius_r),
                            value("wheel_base_m", base.wheel_base))
    f.finish()
    return kinematics


PLANNING_KEYS = ("name", "margin_m", "resolution_m", "replan_stray_m", "replan_stall_s",
                 "replan_progress_m", "max_replans")


def _default_name(f: Fields, fallback: str) -> str:
    """A component's name: ``name``, else the class's own name, else ``fallback``."""
    if f.has("name"):
        return _check_name(f, "name", f.string("name"))
    reference = f.data.get("class")
    if isinstance(reference, str) and ":" in reference:
        return reference.rsplit(":", 1)[1].split(".")[0]
    return fallback


def _read_planner(f: Fields, world: World, folder: Path) -> tuple[PlanningConfig, ReplanConfig]:
    name = _default_name(f, DEFAULT_PLANNER)
    margin = f.number("margin_m", 0.08, minimum=0.0)
    resolution = f.number("resolution_m", 0.01, positive=True, maximum=0.1)
    width = world.bounds_max[0] - world.bounds_min[0]
    height = world.bounds_max[1] - world.bounds_min[1]
    cells = (width / resolution + 1) * (height / resolution + 1)
    if cells > MAX_GRID_CELLS:
        raise f.error("resolution_m", f"{resolution:g} m makes a grid of {cells:.3g} cells "
                      f"over this world, more than {MAX_GRID_CELLS:.3g}: choose a coarser one")
    replan = ReplanConfig(stray=f.number("replan_stray_m", 0.25, positive=True),
                          stall_s=f.number("replan_stall_s", 6.0, positive=True),
                          progress=f.number("replan_progress_m", 0.05, minimum=0.0),
                          max_replans=f.integer("max_replans", 5, minimum=0))
    spec = _component(PLANNERS, f, name, folder, f.name("name"), PLANNING_KEYS)
    return PlanningConfig(spec, margin, resolution), replan


def _read_controller(f: Fields, folder: Path) -> ControllerConfig:
    name = _default_name(f, DEFAULT_CONTROLLER)
    tolerance = f.number("goal_tolerance_m", 0.05, positive=True)
    spec = _component(CONTROLLERS, f, name, folder, f.name("name"), ("name", "goal_tolerance_m"))
    return ControllerConfig(spec, tolerance)


def _read_reference(f: Fields) -> tuple[dict[str, dict[str, float]], str]:
    source = f.string("source", "")
    numbers: dict[str, dict[str, float]] = {}
    for name in [key for key in f.data if key != "source"]:
        row = f.table(_check_name(f, name, name))
        numbers[name] = {key: row.number(key) for key in REFERENCE_METRICS if row.has(key)}
        row.finish()
    f.finish()
    return numbers, source


def _read_world(root: Fields, path: Path, here: Path,
                world_seed: int | None) -> tuple[World, Any]:
    """The scenario's world: a file (a path or a shipped name), or generated from a table
    ``{ generate = KIND, seed = S, size = [W, H] }`` (then also what the generator drew, for
    the start and the goal)."""
    if not isinstance(root.raw("world"), dict):
        if world_seed is not None:
            raise root.error("world", "a world drawn anew for every seed (--vary world) must "
                             "be generated: world = { generate = \"rooms\", seed = 0 }")
        world_path = resources.resolve("world", root.string("world"), here, (path, "world"))
        return load_world(world_path), None
    from testbed.worlds.from_map import GridError
    from testbed.worlds.generate import KINDS, MAX_SIZE, MIN_SIZE, generate, world_document

    f = root.table("world")
    kind = f.string("generate", choices=KINDS)
    seed = f.integer("seed", 0, minimum=0)
    size = None
    if f.has("size"):
        size = f.vector("size", 2)
        for i, side in enumerate(size):
            if not MIN_SIZE <= side <= MAX_SIZE:
                raise f.error(f"size[{i}]", f"must be from {MIN_SIZE:g} to {MAX_SIZE:g} m, "
                              f"not {side:g}")
    f.finish()
    drawn = generate(kind, seed if world_seed is None else world_seed,
                     (size[0], size[1]) if size else None)
    try:
        text = world_document(drawn, f"{kind}-seed{drawn.seed}")
    except GridError as err:
        raise f.error("size" if size else "generate", str(err)) from None
    return world_from_document(tomllib.loads(text), path), drawn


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


def _scenario_data(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A scenario file's table, with the scenario it ``extends`` (if any) laid under it."""
    data = load_toml(path)
    if "extends" not in data:
        return data
    parent = data.pop("extends")
    if not isinstance(parent, str):
        raise ConfigError(path, "extends", f"must be a scenario name or path, not {parent!r}")
    base = resources.resolve("scenario", parent, path.parent, (path, "extends"))
    if base.resolve() in seen or base.resolve() == path.resolve():
        raise ConfigError(path, "extends", f"{parent!r} extends this file again (a cycle)")
    inherited = _scenario_data(base, (*seen, path.resolve()))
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
    root = Fields(_scenario_data(path), path)
    here = path.parent
    name = _run_name(root, root.string("name", path.stem))
    description = root.string("description", "")
    world, generated = _read_world(root, path, here, world_seed)
    seed = root.integer("seed", 0, minimum=0)
    duration_s = root.number("duration_s", positive=True, maximum=MAX_DURATION_S)
    if generated is not None and not (root.has("start") or root.has("goal")):
        from testbed.worlds.generate import ROBOT_CLEARANCE, endpoints

        start_deg, goal = endpoints(generated, world, ROBOT_CLEARANCE)  # in different rooms
        start = (start_deg[0], start_deg[1], math.radians(start_deg[2]))
    else:
        if generated is not None and not (root.has("start") and root.has("goal")):
            raise root.error("start" if not root.has("start") else "goal",
                             "give both start and goal, or neither (a generated world's "
                             "generator then picks them, in different rooms)")
        start = _pose(root, "start")  # x, y inside the bounds: _check_place
        goal = root.vector("goal", 2)
    waypoints = root.points("waypoints", [])
    footprint = world_footprint(world)
    _check_place(root, "start", footprint, start)
    _check_place(root, "goal", footprint, goal)
    for i, point in enumerate(waypoints):
        _check_place(root, f"waypoints[{i}]", footprint, point)
    rates = _read_rates(root.table("rates"))
    lidar = _read_lidar(root.table("lidar"), rates)
    reference, reference_source = _read_reference(root.table("reference"))
    planner, replan = _read_planner(root.table("planner"), world, here)
    robot = _read_robot(root.table("robot"), here)
    controller = _read_controller(root.table("controller"), here)
    estimators = _read_estimators(root.table("estimators"), lidar, here, calibrated)
    _check_run_size(root, duration_s, rates.control_hz, len(estimators.run))
    scenario = Scenario(
        name=name, description=description, path=path, world=world, seed=seed,
        duration_s=duration_s, start=(start[0], start[1], start[2]), goal=(goal[0], goal[1]),
        waypoints=waypoints, rates=rates, robot=robot, lidar=lidar, controller=controller,
        estimators=estimators, planner=planner, replan=replan,
        reference=reference, reference_source=reference_source,
        faults=_read_faults(root, duration_s),
        expect=read_expectations(root.table("expect"), [spec.name for spec in estimators.run]),
    )
    root.finish()
    return scenario


MAX_DURATION_S = 86_400.0  # [s] a day of simulated time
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


def find_scenario(name_or_path: str | None) -> Path:
    """A scenario file by shipped name or path; ``None`` is the default scenario."""
    return resources.resolve("scenario", name_or_path or DEFAULT_SCENARIO, Path.cwd())
