"""Scenario files: which world, which robot, the sensors, the route and the controller.

The format is documented in ``scenarios/README.md``. Loading validates everything and returns
frozen objects; a problem is a one-line :class:`~testbed.errors.ConfigError` naming the file
and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from testbed import resources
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
    waypoints: tuple[tuple[float, float], ...]  # [m] the route, goal excluded
    rates: Rates
    robot: RobotConfig
    lidar: LidarConfig
    controller: ControllerConfig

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


def _check_place(f: Fields, key: str, world: World, xy: tuple[float, ...]) -> None:
    footprint = world.footprint()
    if not footprint.inside_bounds([xy[:2]])[0]:
        raise f.error(key, f"{[round(v, 4) for v in xy[:2]]} lies outside the bounds of world "
                      f"{world.name!r} {list(world.bounds_min)}-{list(world.bounds_max)}")
    if footprint.distance([xy[:2]])[0] <= 0:
        raise f.error(key, f"{[round(v, 4) for v in xy[:2]]} lies inside an obstacle of world "
                      f"{world.name!r}")


def load_scenario(path: Path) -> Scenario:
    """Read and validate a scenario file (and the world it names)."""
    root = Fields(load_toml(path), path)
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
    _check_place(root, "start", world, start)
    _check_place(root, "goal", world, goal)
    for i, point in enumerate(waypoints):
        _check_place(root, f"waypoints[{i}]", world, point)
    scenario = Scenario(
        name=name, description=description, path=path, world=world, seed=seed,
        duration_s=duration_s, start=(start[0], start[1], start[2]), goal=(goal[0], goal[1]),
        waypoints=waypoints,
        rates=_read_rates(root.table("rates")),
        robot=_read_robot(root.table("robot"), here),
        lidar=_read_lidar(root.table("lidar")),
        controller=_read_controller(root.table("controller")),
    )
    root.finish()
    return scenario


def find_scenario(name_or_path: str | None) -> Path:
    """A scenario file by shipped name or path; ``None`` is the default scenario."""
    return resources.resolve("scenario", name_or_path or DEFAULT_SCENARIO, Path.cwd())
