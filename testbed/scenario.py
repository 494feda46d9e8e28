"""Scenario files: which world, which robot, the sensors, the route and the controller.

The format is documented in ``scenarios/README.md``. Loading validates everything and returns
frozen objects; a problem is a one-line :class:`~testbed.errors.ConfigError` naming the file
and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed import resources
from testbed.errors import ConfigError
from testbed.footprint import Footprint
from testbed.planning import PLANNERS, PlannerConfig
from testbed.tomlfields import Fields, load_toml
from testbed.world import World, load_world

DEFAULT_SCENARIO = "paper"


@dataclass(frozen=True)
class Rates:
    physics_hz: int  # physics steps per second
    control_hz: int  # encoder reads, estimator predicts and motor commands per second
    lidar_hz: int  # lidar scans per second
    solver_iterations: int

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return self.physics_hz // self.control_hz

    @property
    def ticks_per_scan(self) -> int:
        """Control ticks per lidar scan."""
        return self.control_hz // self.lidar_hz


@dataclass(frozen=True)
class RobotConfig:
    urdf: Path
    wheel_friction: float  # tyre friction coefficient; PyBullet multiplies it by the floor's
    max_wheel_torque: float  # [N m] motor torque limit per wheel
    max_wheel_speed: float  # [m/s] rim speed limit per wheel
    encoder_ticks_per_rev: int  # 0: ideal encoders (joint angle as PyBullet reports it)


@dataclass(frozen=True)
class NoiseStep:
    """From ``from_s`` on (sim time [s]) the lidar's added noise has these standard deviations."""

    from_s: float
    range_sigma: float  # [m]
    bearing_sigma: float  # [rad]


@dataclass(frozen=True)
class LidarConfig:
    fov: float  # [rad] full field of view, centred on the robot's heading
    max_range: float  # [m]
    rays: int
    noise: tuple[NoiseStep, ...]  # sorted by from_s; the first starts at 0

    def noise_at(self, t: float) -> NoiseStep:
        """The noise in force at sim time ``t`` [s]."""
        current = self.noise[0]
        for step in self.noise:
            if step.from_s <= t:
                current = step
        return current


@dataclass(frozen=True)
class ControllerConfig:
    speed: float  # [m/s] cruise speed
    max_turn_rate: float  # [rad/s]
    max_accel: float  # [m/s^2] forward acceleration and braking limit
    max_turn_accel: float  # [rad/s^2]
    heading_gain: float  # [1/s] turn rate per radian of heading error
    turn_in_place: float  # [rad] heading error above which the robot stops and turns
    waypoint_tolerance: float  # [m] distance at which an intermediate waypoint counts as passed
    goal_tolerance: float  # [m] distance to the goal at which the robot stops


ESTIMATOR_NAMES = ("odometry", "ekf", "ukf", "faukf", "aukf")
FUZZY_INPUT_SETS = ("S", "MS", "ZE", "MB", "B")
FUZZY_OUTPUT_SETS = ("RL", "R", "M", "I", "IL")


@dataclass(frozen=True)
class ProcessNoiseConfig:
    model: str  # "speed_turn" (the paper's sigma_v, sigma_gamma) or "wheel"
    sigma_v: float  # [m/s]
    sigma_gamma: float  # [rad] per control tick
    wheel_k: float  # [sqrt(m)]
    wheel_floor: float  # [m]


@dataclass(frozen=True)
class FuzzyConfig:
    window: int  # landmark innovations in the window
    dom: str  # "trace" (the paper's) or "nis"
    input_range: tuple[float, float]
    input_sets: tuple[tuple[float, float, float, float], ...]  # S, MS, ZE, MB, B corners
    output_range: tuple[float, float]
    output_points: int
    output_sets: tuple[tuple[float, float, float, float], ...]  # RL, R, M, I, IL corners
    r_min_factor: float  # R's diagonal is held within these multiples of the initial R
    r_max_factor: float


@dataclass(frozen=True)
class SageHusaConfig:
    fading: float  # b
    r_min_factor: float
    r_max_factor: float


@dataclass(frozen=True)
class EstimatorsConfig:
    names: tuple[str, ...]  # which estimators run, in this order
    in_loop: str  # the one whose estimate drives the controller
    initial_sigma: tuple[float, float, float]  # [m, m, rad]
    range_sigma: float  # [m] the filters' R (the adaptive filters' starting R)
    bearing_sigma: float  # [rad]
    gate_probability: float | None  # chi-square gate on each landmark's innovation
    process_noise: ProcessNoiseConfig
    alpha: float  # sigma points
    beta: float
    kappa: float
    fuzzy: FuzzyConfig
    sage_husa: SageHusaConfig


@dataclass(frozen=True)
class ReplanConfig:
    stray: float  # [m] replan when the estimate is this far from the path
    stall_s: float  # [s] replan when the robot has come no closer to the goal for this long
    max_replans: int


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    path: Path
    world: World
    seed: int
    duration_s: float  # [s] time limit
    start: tuple[float, float, float]  # [m, m, rad]
    goal: tuple[float, float]  # [m]
    waypoints: tuple[tuple[float, float], ...]  # [m] a fixed route instead of a plan, goal
    # excluded; empty: plan from start to goal
    rates: Rates
    robot: RobotConfig
    lidar: LidarConfig
    controller: ControllerConfig
    estimators: EstimatorsConfig
    planner: PlannerConfig
    replan: ReplanConfig
    reference: dict[str, dict[str, float]]  # published numbers to print beside ours
    reference_source: str

    @property
    def route(self) -> tuple[tuple[float, float], ...]:
        """The waypoints followed by the goal."""
        return (*self.waypoints, self.goal)


def _read_rates(f: Fields) -> Rates:
    physics_hz = f.integer("physics_hz", 250, minimum=240)
    control_hz = f.integer("control_hz", 50, minimum=1)
    lidar_hz = f.integer("lidar_hz", 5, minimum=1)
    iterations = f.integer("solver_iterations", 50, minimum=1)
    f.finish()
    if physics_hz % control_hz:
        raise f.error("control_hz", f"must divide physics_hz ({physics_hz}), not {control_hz}")
    if control_hz % lidar_hz:
        raise f.error("lidar_hz", f"must divide control_hz ({control_hz}), not {lidar_hz}")
    return Rates(physics_hz, control_hz, lidar_hz, iterations)


def _read_robot(f: Fields, here: Path) -> RobotConfig:
    urdf = resources.resolve("urdf", f.string("urdf", "diffbot"), here, (f.file, f.name("urdf")))
    config = RobotConfig(
        urdf=urdf,
        wheel_friction=f.number("wheel_friction", 1.0, positive=True),
        max_wheel_torque=f.number("max_wheel_torque_nm", 0.02, positive=True),
        max_wheel_speed=f.number("max_wheel_speed_m_s", 1.5, positive=True),
        encoder_ticks_per_rev=f.integer("encoder_ticks_per_rev", 0, minimum=0),
    )
    f.finish()
    return config


def _read_lidar(f: Fields) -> LidarConfig:
    fov = math.radians(f.number("fov_deg", 90.0, positive=True, maximum=360.0))
    max_range = f.number("range_m", 0.5, positive=True)
    rays = f.integer("rays", 91, minimum=2)
    noise = [NoiseStep(0.0, f.number("range_sigma_m", 0.0, minimum=0.0),
                       math.radians(f.number("bearing_sigma_deg", 0.0, minimum=0.0)))]
    for step in f.tables("noise_schedule"):
        from_s = step.number("from_s", minimum=0.0)
        if from_s <= noise[-1].from_s and len(noise) > 1:
            raise step.error("from_s",
                             f"must be later than the step before ({noise[-1].from_s:g} s)")
        noise.append(NoiseStep(from_s, step.number("range_sigma_m", minimum=0.0),
                               math.radians(step.number("bearing_sigma_deg", minimum=0.0))))
        step.finish()
    f.finish()
    return LidarConfig(fov, max_range, rays, tuple(noise))


def _read_controller(f: Fields) -> ControllerConfig:
    config = ControllerConfig(
        speed=f.number("speed_m_s", 1.0, positive=True),
        max_turn_rate=math.radians(f.number("max_turn_rate_deg_s", 79.5, positive=True)),
        max_accel=f.number("max_accel_m_s2", 3.5, positive=True),
        max_turn_accel=math.radians(f.number("max_turn_accel_deg_s2", 720.0, positive=True)),
        heading_gain=f.number("heading_gain", 4.0, positive=True),
        turn_in_place=math.radians(f.number("turn_in_place_deg", 45.0, positive=True,
                                            maximum=180.0)),
        waypoint_tolerance=f.number("waypoint_tolerance_m", 0.05, positive=True),
        goal_tolerance=f.number("goal_tolerance_m", 0.05, positive=True),
    )
    f.finish()
    return config


def _corners(f: Fields, key: str, default: tuple[float, ...]) -> tuple[float, float, float, float]:
    a, b, c, d = f.vector(key, 4, list(default))
    if not a <= b <= c <= d:
        raise f.error(key, f"corners must be ordered a <= b <= c <= d, not {[a, b, c, d]}")
    return a, b, c, d


def _read_fuzzy(f: Fields) -> FuzzyConfig:
    # Defaults: ZE covers DOM's 95% band for a well-matched filter at W = 20 (about 0.6-1.5,
    # METHOD.md 4); the output universe keeps one update's change of R within a factor
    # (1 +/- 0.6^3) = 0.78..1.22.
    input_defaults = ((0.0, 0.0, 0.3, 0.6), (0.3, 0.6, 0.6, 1.0), (0.6, 1.0, 1.0, 1.6),
                      (1.0, 1.6, 1.6, 2.5), (1.6, 2.5, 4.0, 4.0))
    output_defaults = ((-0.6, -0.6, -0.6, -0.3), (-0.6, -0.3, -0.3, 0.0), (-0.3, 0.0, 0.0, 0.3),
                       (0.0, 0.3, 0.3, 0.6), (0.3, 0.6, 0.6, 0.6))
    lo, hi = f.vector("input_range", 2, [0.0, 4.0])
    out_lo, out_hi = f.vector("output_range", 2, [-0.6, 0.6])
    if not (hi > lo and out_hi > out_lo):
        raise f.error("input_range", "each range must run from low to high")
    config = FuzzyConfig(
        window=f.integer("window", 20, minimum=1),
        dom=f.string("dom", "trace", choices=("trace", "nis")),
        input_range=(lo, hi),
        input_sets=tuple(_corners(f, k, d) for k, d in zip(FUZZY_INPUT_SETS, input_defaults,
                                                          strict=True)),
        output_range=(out_lo, out_hi),
        output_points=f.integer("output_points", 241, minimum=3),
        output_sets=tuple(_corners(f, k, d) for k, d in zip(FUZZY_OUTPUT_SETS, output_defaults,
                                                           strict=True)),
        r_min_factor=f.number("r_min_factor", 0.01, positive=True),
        r_max_factor=f.number("r_max_factor", 100.0, positive=True),
    )
    f.finish()
    return config


def _read_estimators(f: Fields, lidar: LidarConfig) -> EstimatorsConfig:
    names = f.value_list("run", list(ESTIMATOR_NAMES), choices=ESTIMATOR_NAMES)
    in_loop = f.string("in_loop", "faukf", choices=ESTIMATOR_NAMES)
    if in_loop not in names:
        raise f.error("in_loop", f"{in_loop!r} must be one of the estimators that run "
                      f"({', '.join(names)})")
    sx, sy, sth = f.vector("initial_sigma", 3, [0.01, 0.01, 1.0])
    for i, v in enumerate((sx, sy, sth)):
        if v <= 0:
            raise f.error(f"initial_sigma[{i}]", f"must be positive, not {v:g}")
    noise = f.table("process_noise")
    process = ProcessNoiseConfig(
        model=noise.string("model", "speed_turn", choices=("speed_turn", "wheel")),
        sigma_v=noise.number("sigma_v_m_s", 0.05, positive=True),
        sigma_gamma=math.radians(noise.number("sigma_gamma_deg", 0.05, positive=True)),
        wheel_k=noise.number("wheel_k", 0.002, positive=True),
        wheel_floor=noise.number("wheel_floor_m", 1e-5, positive=True))
    noise.finish()
    sigma = f.table("sigma_points")
    alpha = sigma.number("alpha", 1.0, positive=True)
    beta = sigma.number("beta", 2.0)
    kappa = sigma.number("kappa", 0.0)
    sigma.finish()
    if alpha**2 * (3 + kappa) <= 0:
        raise sigma.error("kappa", "alpha^2 (3 + kappa) must be positive")
    fuzzy = _read_fuzzy(f.table("faukf"))
    sh = f.table("aukf")
    sage_husa = SageHusaConfig(fading=sh.number("fading", 0.97, positive=True, maximum=0.9999),
                               r_min_factor=sh.number("r_min_factor", 0.25, positive=True),
                               r_max_factor=sh.number("r_max_factor", 100.0, positive=True))
    sh.finish()
    gate = f.number("gate_probability", 0.999, positive=True, maximum=1.0)
    base = lidar.noise[0]
    config = EstimatorsConfig(
        names=tuple(names), in_loop=in_loop, initial_sigma=(sx, sy, math.radians(sth)),
        range_sigma=f.number("range_sigma_m", base.range_sigma or 0.05, positive=True),
        bearing_sigma=math.radians(f.number("bearing_sigma_deg",
                                            math.degrees(base.bearing_sigma) or 0.05,
                                            positive=True)),
        gate_probability=None if gate >= 1.0 else gate, process_noise=process,
        alpha=alpha, beta=beta, kappa=kappa, fuzzy=fuzzy, sage_husa=sage_husa)
    f.finish()
    return config


def _read_planner(f: Fields) -> tuple[PlannerConfig, ReplanConfig]:
    time_s = f.number("time_s", 0.0, minimum=0.0)
    range_m = f.number("range_m", 1.0, minimum=0.0)
    config = PlannerConfig(
        name=f.string("name", "rrtstar", choices=tuple(PLANNERS)),
        iterations=f.integer("iterations", 4000, minimum=1),
        time_s=time_s or None, simplify=f.boolean("simplify", True),
        margin=f.number("margin_m", 0.08, minimum=0.0), range=range_m or None)
    replan = ReplanConfig(stray=f.number("replan_stray_m", 0.25, positive=True),
                          stall_s=f.number("replan_stall_s", 6.0, positive=True),
                          max_replans=f.integer("max_replans", 5, minimum=0))
    f.finish()
    return config, replan


def _read_reference(f: Fields) -> tuple[dict[str, dict[str, float]], str]:
    source = f.string("source", "")
    numbers: dict[str, dict[str, float]] = {}
    for name in ESTIMATOR_NAMES:
        if not f.has(name):
            continue
        row = f.table(name)
        numbers[name] = {key: row.number(key) for key in
                         ("mae_x", "mae_y", "mae_theta", "rmse_pos", "cpu_s") if row.has(key)}
        row.finish()
    f.finish()
    return numbers, source


def _check_place(f: Fields, key: str, world: World, footprint: Footprint,
                 xy: tuple[float, ...]) -> None:
    if not footprint.inside_bounds([xy[:2]])[0]:
        raise f.error(key, f"{[round(v, 4) for v in xy[:2]]} lies outside the bounds of world "
                      f"{world.name!r} {list(world.bounds_min)}-{list(world.bounds_max)}")
    if footprint.distance([xy[:2]])[0] <= 0:
        raise f.error(key, f"{[round(v, 4) for v in xy[:2]]} lies inside an obstacle of world "
                      f"{world.name!r}")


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
    inherited.pop("name", None)
    inherited.pop("description", None)
    return _merge(inherited, data)


def load_scenario(path: Path) -> Scenario:
    """Read and validate a scenario file (and the world it names). A scenario may say
    ``extends = "other"`` to start from another scenario's settings and change some; its own
    name and description are never inherited, and paths are taken relative to this file."""
    root = Fields(_scenario_data(path), path)
    here = path.parent
    name = root.string("name", path.stem)
    description = root.string("description", "")
    world_path = resources.resolve("world", root.string("world"), here, (path, "world"))
    world = load_world(world_path)
    seed = root.integer("seed", 0, minimum=0)
    duration_s = root.number("duration_s", positive=True)
    start = root.vector("start", 3)
    goal = root.vector("goal", 2)
    waypoints = root.points("waypoints", [])
    footprint = world.footprint()
    _check_place(root, "start", world, footprint, start)
    _check_place(root, "goal", world, footprint, goal)
    for i, point in enumerate(waypoints):
        _check_place(root, f"waypoints[{i}]", world, footprint, point)
    lidar = _read_lidar(root.table("lidar"))
    reference, reference_source = _read_reference(root.table("reference"))
    planner, replan = _read_planner(root.table("planner"))
    scenario = Scenario(
        name=name, description=description, path=path, world=world, seed=seed,
        duration_s=duration_s, start=(start[0], start[1], start[2]), goal=(goal[0], goal[1]),
        waypoints=waypoints,
        rates=_read_rates(root.table("rates")),
        robot=_read_robot(root.table("robot"), here),
        lidar=lidar,
        controller=_read_controller(root.table("controller")),
        estimators=_read_estimators(root.table("estimators"), lidar),
        planner=planner, replan=replan,
        reference=reference, reference_source=reference_source,
    )
    root.finish()
    return scenario


def find_scenario(name_or_path: str | None) -> Path:
    """A scenario file by shipped name or path; ``None`` is the default scenario."""
    return resources.resolve("scenario", name_or_path or DEFAULT_SCENARIO, Path.cwd())
