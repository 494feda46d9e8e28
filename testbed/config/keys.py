"""The keys of world and scenario files, one frozen dataclass a table.

Each field is a key as the file spells it (with its unit in its name: ``_m``, ``_deg``,
``_s``), declared with :func:`~testbed.config.types.param`: its type, its default (none: the
key is required), the range it must lie in, and what it means. The loaders
(:mod:`testbed.worlds.loading`, :mod:`testbed.scenario.loading`) read every table through
these (:func:`testbed.config.fields.read_params`: an unknown key is an error with a "did you
mean"), check what one key says of another, and turn them into the configuration types of
:mod:`testbed.config.types`, in SI units. The docs' key reference is generated from them
(``python docs/generate.py``), so what it says is what the code does.

A default of ``None`` marks a key whose absence the loader fills from elsewhere (a
calibration, the nominal robot, another key): its ``doc`` says from where.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from testbed.config.registry import DEFAULT_IN_LOOP
from testbed.config.types import (
    ASSOCIATIONS,
    DEFAULT_INITIAL_SIGMA,
    DEFAULT_MAP_RESOLUTION,
    DEFAULT_PHYSICS_HZ,
    DEFAULT_SOLVER_ITERATIONS,
    DETECTORS,
    FAULT_KINDS,
    FURNITURE_KINDS,
    GENERATED_KINDS,
    GENERATED_SIZE,
    JCBB_MAX_NODES,
    MAX_GENERATED_SIZE,
    MIN_GENERATED_SIZE,
    PLUGIN_TIME_LIMIT_S,
    WHEELS,
    LidarConfig,
    Person,
    PoleDetectorConfig,
    ReplanConfig,
    RobotConfig,
    RobotVariation,
    WatchdogConfig,
    param,
)

DEFAULT_HEIGHT = 0.3  # [m] walls, boxes, cylinders and landmark poles
MAX_DURATION_S = 86_400.0  # [s] a day of simulated time: a scenario's time limit
MAX_HEIGHT_M = 100.0  # [m]

# -- world files ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class BoundsKeys:
    """``[bounds]``: the rectangle the world fills; its edges are walls."""

    min: tuple[float, float] = param(doc="[m] the lower left corner, within +/-1e4 m")
    max: tuple[float, float] = param(doc="[m] the upper right corner: greater than min on "
                                         "both axes")


@dataclass(frozen=True, kw_only=True)
class FloorKeys:
    """``[floor]``: the floor outside every friction zone."""

    friction: float = param(0.8, positive=True,
                            doc="its friction coefficient; a tyre's own multiplies it")


@dataclass(frozen=True, kw_only=True)
class MapKeys:
    """``[map]``: where an imported world came from (``testbed worlds import`` writes it)."""

    yaml: str | None = param(None, doc="the ROS map_server map's YAML file, relative to the "
                                       "world file; its image is shown in the world's "
                                       "recordings")


@dataclass(frozen=True, kw_only=True)
class WallKeys:
    """``[[walls]]``: a straight wall, a box centred on the segment from ``from`` to ``to``,
    reaching half its thickness past each end so that walls meeting at a point close the
    corner."""

    start: tuple[float, float] = param(key="from", doc="[m] one end, inside the bounds")
    end: tuple[float, float] = param(key="to", doc="[m] the other end: not the same point")
    thickness: float = param(0.05, positive=True, doc="[m] at most twice the world's span")
    height: float = param(DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M, doc="[m]")


@dataclass(frozen=True, kw_only=True)
class BoxKeys:
    """``[[boxes]]``: a box standing on the floor."""

    center: tuple[float, float] = param(doc="[m] inside the bounds")
    size: tuple[float, float] = param(doc="[m] along its own x and y: positive, at most twice "
                                          "the world's span")
    height: float = param(DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M, doc="[m]")
    yaw_deg: float = param(0.0, minimum=-360.0, maximum=360.0,
                           doc="[deg] its x axis from the world's, anticlockwise")


@dataclass(frozen=True, kw_only=True)
class CylinderKeys:
    """``[[cylinders]]``: a round obstacle (a pillar). The lidar sees it, but it is no
    landmark."""

    center: tuple[float, float] = param(doc="[m] inside the bounds")
    radius: float = param(positive=True, doc="[m] at most the world's span")
    height: float = param(DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M, doc="[m]")


@dataclass(frozen=True, kw_only=True)
class FurnitureKeys:
    """``[[furniture]]``: a chair or a table, four round legs and a seat or top above the
    robot. Its legs are obstacles, and look like poles to the scan detector; they are not
    landmarks."""

    kind: str = param(choices=FURNITURE_KINDS, doc="chair or table")
    center: tuple[float, float] = param(doc="[m] inside the bounds")
    yaw_deg: float = param(0.0, minimum=-360.0, maximum=360.0,
                           doc="[deg] its x axis from the world's, anticlockwise")
    size: tuple[float, float] | None = param(
        None, doc="[m] between the legs' centres along its x and y; default chair 0.42 x "
                  "0.42, table 1.2 x 0.7")
    leg_radius_m: float | None = param(None, positive=True, maximum=1.0,
                                       doc="[m] default chair 0.012, table 0.02")
    height_m: float | None = param(None, positive=True, maximum=MAX_HEIGHT_M,
                                   doc="[m] of the seat or top; default chair 0.45, "
                                       "table 0.74")


@dataclass(frozen=True, kw_only=True)
class LandmarkKeys:
    """``[[landmarks]]``: a pole at a known place, the filters' map. No two overlap, and none
    touches a wall or an obstacle."""

    id: int = param(minimum=0, doc="its identifier, unique in the world")
    position: tuple[float, float] = param(doc="[m] its centre, inside the bounds")
    radius: float = param(0.02, positive=True, doc="[m]")
    height: float = param(DEFAULT_HEIGHT, positive=True, maximum=MAX_HEIGHT_M, doc="[m]")


_PERSON: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(Person)}  # defaults


@dataclass(frozen=True, kw_only=True)
class PersonKeys:
    """``[[people]]``: someone walking along waypoints, there and back, in a world file or a
    scenario (which adds to its world's). Two legs and a body, moved as told (nothing pushes
    them): they hide poles, look like poles to the scan detector, and stand in the robot's
    way. A run draws each one's speed and start from its own stream (``people``)."""

    waypoints: tuple[tuple[float, float], ...] = param(doc="[m] at least two, inside the "
                                                           "bounds")
    speed_m_s: float = param(1.0, positive=True, maximum=5.0, doc="[m/s] walking speed")
    speed_variation_pct: float = param(100.0 * _PERSON["speed_variation"], minimum=0.0,
                                       maximum=50.0,
                                       doc="[%] a run's speed, its standard deviation")
    start_s: float = param(0.0, minimum=0.0, maximum=86_400.0,
                           doc="[s] standing at the first waypoint until then")
    start_jitter_s: float = param(0.0, minimum=0.0, maximum=86_400.0,
                                  doc="[s] and a run's draw of up to this much longer")
    pause_s: float = param(_PERSON["pause_s"], minimum=0.0, maximum=86_400.0,
                           doc="[s] standing at each end of the walk")
    loop: bool = param(False, doc="on from the last waypoint to the first, not back")
    leg_radius_m: float = param(_PERSON["leg_radius"], positive=True, maximum=0.5,
                                doc="[m] a leg at the lidar's height (an ankle)")
    name: str | None = param(None, doc="1 to 128 printable characters; default personN, N "
                                       "its place among the people from 0")


@dataclass(frozen=True, kw_only=True)
class ZoneKeys:
    """``[[zones]]``: a rectangle of floor with a friction of its own (a wet or polished
    patch). Zones do not overlap."""

    min: tuple[float, float] = param(doc="[m] the lower left corner, inside the bounds")
    max: tuple[float, float] = param(doc="[m] the upper right corner, inside the bounds")
    friction: float = param(positive=True, doc="its friction coefficient")
    name: str | None = param(None, doc="1 to 128 printable characters; default zoneN, N its "
                                       "place in the file from 0")


@dataclass(frozen=True, kw_only=True)
class WorldKeys:
    """A world file: the floor, its obstacles and the landmark poles."""

    name: str | None = param(None, doc="1 to 128 printable characters; default the file's "
                                       "name without .toml")
    description: str = param("", doc="one line for people")
    bounds: BoundsKeys = param(doc="the rectangle the world fills: [bounds]")
    floor: FloorKeys = param(FloorKeys(), doc="the floor: [floor]")
    map: MapKeys = param(MapKeys(), doc="where it was imported from: [map]")
    walls: tuple[WallKeys, ...] = param((), doc="[[walls]]")
    boxes: tuple[BoxKeys, ...] = param((), doc="[[boxes]]")
    cylinders: tuple[CylinderKeys, ...] = param((), doc="[[cylinders]]")
    furniture: tuple[FurnitureKeys, ...] = param((), doc="chairs and tables: [[furniture]]")
    landmarks: tuple[LandmarkKeys, ...] = param((), doc="the poles: [[landmarks]]")
    zones: tuple[ZoneKeys, ...] = param((), doc="friction zones: [[zones]]")
    people: tuple[PersonKeys, ...] = param((), doc="who walks through it: [[people]]")


# -- scenario files: the simulation and the robot ---------------------------------------------


@dataclass(frozen=True, kw_only=True)
class RatesKeys:
    """``[rates]``: how often the physics steps, the loop runs and the lidar scans."""

    physics_hz: int = param(DEFAULT_PHYSICS_HZ, minimum=240, maximum=20_000,
                            doc="physics steps per second (chosen by benchmarks/convergence.py)")
    control_hz: int = param(50, minimum=1, maximum=20_000,
                            doc="encoder reads, predictions and motor commands per second; "
                                "divides physics_hz")
    lidar_hz: int = param(5, minimum=1, maximum=20_000,
                          doc="lidar scans per second; divides control_hz")
    solver_iterations: int = param(DEFAULT_SOLVER_ITERATIONS, minimum=1, maximum=10_000,
                                   doc="PyBullet's constraint solver iterations per step")
    cone_friction: bool = param(False, doc="PyBullet's cone friction; off, because with it a "
                                           "straight run drifts 6-16%")

    def __post_init__(self) -> None:
        if self.control_hz > self.physics_hz:
            raise ValueError(f"control_hz: must be at most {self.physics_hz}, not "
                             f"{self.control_hz}")
        if self.lidar_hz > self.control_hz:
            raise ValueError(f"lidar_hz: must be at most {self.control_hz}, not "
                             f"{self.lidar_hz}")
        if self.physics_hz % self.control_hz:
            raise ValueError(f"control_hz: must divide physics_hz ({self.physics_hz}), not "
                             f"{self.control_hz}")
        if self.control_hz % self.lidar_hz:
            raise ValueError(f"lidar_hz: must divide control_hz ({self.control_hz}), not "
                             f"{self.lidar_hz}")


_VARIATION = RobotVariation()


@dataclass(frozen=True, kw_only=True)
class VariationKeys:
    """``[robot.variation]``: how much each run's robot differs from the drawing, as standard
    deviations of normal draws from the run's robot stream (or ``variation = "none"``: the
    nominal robot in every run)."""

    wheel_radius_pct: float = param(_VARIATION.wheel_radius / 0.01, minimum=0.0, maximum=10.0,
                                    doc="[%] both wheels' radius together (a batch)")
    wheel_mismatch_pct: float = param(_VARIATION.wheel_mismatch / 0.01, minimum=0.0,
                                      maximum=10.0, doc="[%] each wheel's own radius")
    wheel_base_pct: float = param(_VARIATION.wheel_base / 0.01, minimum=0.0, maximum=20.0,
                                  doc="[%] the wheel joints' spacing")
    tyre_friction_pct: float = param(_VARIATION.tyre_friction / 0.01, minimum=0.0,
                                     maximum=30.0, doc="[%] each tyre's friction")
    mass_pct: float = param(_VARIATION.mass / 0.01, minimum=0.0, maximum=30.0,
                            doc="[%] every link's mass and inertia together")
    com_offset_mm: float = param(_VARIATION.com_offset / 0.001, minimum=0.0, maximum=10.0,
                                 doc="[mm] the chassis' centre of mass, along x and along y")
    motor_gain_pct: float = param(_VARIATION.motor_gain / 0.01, minimum=0.0, maximum=30.0,
                                  doc="[%] each motor's speed per commanded speed")
    tyre_stiffness_pct: float = param(_VARIATION.tyre_stiffness / 0.01, minimum=0.0,
                                      maximum=50.0, doc="[%] each tyre's slip stiffness")


_ROBOT = RobotConfig  # its defaults, as class attributes


@dataclass(frozen=True, kw_only=True)
class RobotKeys:
    """``[robot]``: the robot that is built, and how it is driven."""

    urdf: str = param("diffbot", doc="a shipped robot's name or a URDF path, relative to the "
                                     "scenario")
    wheel_friction: float = param(_ROBOT.wheel_friction, positive=True, maximum=100.0,
                                  doc="the tyres' friction coefficient; the floor's multiplies "
                                      "it")
    max_wheel_speed_m_s: float = param(_ROBOT.max_wheel_speed, positive=True, maximum=100.0,
                                       doc="[m/s] the rim speed the motor controller commands "
                                           "at most")
    motor_time_constant_s: float = param(_ROBOT.motor_time_constant, minimum=0.0,
                                         maximum=10.0,
                                         doc="[s] each motor's first-order speed lag")
    stall_torque_nm: float = param(_ROBOT.stall_torque, positive=True, maximum=1000.0,
                                   doc="[N m] at the wheel, at standstill")
    no_load_speed_rpm: float = param(_ROBOT.no_load_speed * 60 / (2 * math.pi), positive=True,
                                     maximum=1e6,
                                     doc="[rpm] of the wheel, where the torque falls to zero")
    encoder_ticks_per_rev: float = param(_ROBOT.encoder_ticks_per_rev, minimum=0.0,
                                         maximum=1e9,
                                         doc="counts per wheel revolution (12 a motor turn on "
                                             "a 29.86:1 gearbox); 0: ideal encoders")
    assumed_floor_friction: float = param(
        _ROBOT.assumed_floor_friction, positive=True, maximum=100.0,
        doc="the floor's friction coefficient the robot assumes everywhere (its controller's "
            "traction limit, a floor-aware process noise): it cannot see the floor, and the "
            "world's friction zones are never read on its side")
    tyre_longitudinal_stiffness: float = param(
        _ROBOT.tyre.longitudinal, positive=True, maximum=1e4,
        doc="the tyres' longitudinal slip stiffness per unit load (force per load per unit "
            "slip ratio)")
    tyre_cornering_stiffness: float = param(
        _ROBOT.tyre.cornering, positive=True, maximum=1e4,
        doc="the tyres' cornering stiffness per unit load (force per load per radian of slip "
            "angle)")
    caster_rolling_resistance: float = param(
        _ROBOT.caster_rolling_resistance, minimum=0.0, maximum=1.0,
        doc="the ball casters' rolling resistance, force per unit load")
    settle_s: float = param(_ROBOT.settle_s, minimum=0.0, maximum=10.0,
                            doc="[s] the robot rests on its wheels this long before the clock "
                                "starts")
    variation: VariationKeys | str = param(VariationKeys(), choices=("none",),
                                           doc='a table, or "none"')


_LIDAR = LidarConfig


@dataclass(frozen=True, kw_only=True)
class NoiseStepKeys:
    """``[[lidar.landmark_noise.schedule]]``: from ``from_s`` on, other noise."""

    from_s: float = param(minimum=0.0, maximum=1e9,
                          doc="[s] sim time; later than the step before")
    range_sigma_m: float = param(minimum=0.0, maximum=1e3, doc="[m]")
    bearing_sigma_deg: float = param(minimum=0.0, maximum=1e3, doc="[deg]")


@dataclass(frozen=True, kw_only=True)
class LandmarkNoiseKeys:
    """``[lidar.landmark_noise]``: Gaussian noise added to each landmark observation, the
    paper's model of its sensor (none unless the table is given)."""

    range_sigma_m: float = param(minimum=0.0, maximum=1e3, doc="[m] from the start")
    bearing_sigma_deg: float = param(minimum=0.0, maximum=1e3, doc="[deg] from the start")
    schedule: tuple[NoiseStepKeys, ...] = param((), doc="later changes, in time order")


_POLES = PoleDetectorConfig()


@dataclass(frozen=True, kw_only=True)
class PoleDetectorKeys:
    """``[lidar.pole_detector]``: what the scan detector takes for a landmark pole
    (``detector = "scan"``; docs/model/perception.md)."""

    radius_m: float | None = param(None, positive=True, maximum=10.0,
                                   doc="[m] the poles' radius it looks for; default the "
                                       "median of the map's poles'")
    radius_tolerance: float = param(_POLES.radius_tolerance, positive=True, maximum=10.0,
                                    doc="a segment's fitted radius may differ from radius_m "
                                        "by this share of it")
    jump_m: float = param(_POLES.jump, positive=True, maximum=1e3,
                          doc="[m] a range step between neighbouring rays beyond this splits "
                              "the scan into segments")
    min_points: int = param(_POLES.min_points, minimum=2, maximum=16383,
                            doc="rays a pole's segment has at least")
    max_residual_m: float = param(_POLES.max_residual, positive=True, maximum=1e3,
                                  doc="[m] the RMS distance of a segment's points from its "
                                      "fitted circle, at most")


@dataclass(frozen=True, kw_only=True)
class LidarKeys:
    """``[lidar]``: the ray-cast lidar in front of the robot."""

    fov_deg: float = param(90.0, positive=True, maximum=360.0,
                           doc="[deg] the field of view, centred on the robot's heading")
    range_m: float = param(0.5, positive=True, maximum=1e3, doc="[m] the longest ray")
    rays: int = param(91, minimum=2, maximum=16383, doc="rays a scan (PyBullet's batch holds "
                                                        "16383)")
    min_hits: int = param(_LIDAR.min_hits, minimum=1, maximum=16383,
                          doc="rays that must hit a pole for it to be reported; at most rays")
    ray_range_sigma_m: float = param(_LIDAR.ray_range_sigma, minimum=0.0, maximum=1e3,
                                     doc="[m] Gaussian noise on each ray's range (a LDROBOT "
                                         "LD19's); at most range_m")
    ray_dropout: float = param(_LIDAR.ray_dropout, minimum=0.0, maximum=1.0,
                               doc="the chance that a ray returns nothing")
    scan_time_s: float = param(_LIDAR.scan_time, minimum=0.0, maximum=1.0,
                               doc="[s] the rays are taken over this time, first to last, "
                                   "while the robot moves; at most a scan's period")
    latency_s: float = param(_LIDAR.latency, minimum=0.0, maximum=10.0,
                             doc="[s] the observations reach the filters this long after the "
                                 "scan began")
    landmark_noise: LandmarkNoiseKeys | None = param(None, doc="none unless given")
    detector: str = param(_LIDAR.detector, choices=DETECTORS,
                          doc="how poles are found in a scan: oracle groups the rays by the "
                              "body each hit and names the pole; scan finds them from the "
                              "ranges alone, with no name (docs/model/perception.md)")
    pole_detector: PoleDetectorKeys = param(PoleDetectorKeys(),
                                            doc="[lidar.pole_detector]: the scan detector's")

    def __post_init__(self) -> None:
        if self.min_hits > self.rays:
            raise ValueError(f"min_hits: must be at most {self.rays}, not {self.min_hits}")
        if self.ray_range_sigma_m > self.range_m:
            raise ValueError(f"ray_range_sigma_m: must be at most {self.range_m:g}, not "
                             f"{self.ray_range_sigma_m:g}")


# -- scenario files: the estimators -----------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ProcessNoiseKeys:
    """``[estimators.process_noise]``: the noise on the wheel distances the filters are told
    of, their Q. Each key given overrides the calibration's; without a calibration, the
    paper's speed_turn model with sigma_v 0.05 m/s and sigma_gamma 0.05 deg."""

    model: str | None = param(None, choices=("speed_turn", "wheel"),
                              doc="speed_turn (the paper's sigma_v, sigma_gamma) or wheel (a "
                                  "per-wheel slip model)")
    sigma_v_m_s: float | None = param(None, positive=True, maximum=1e3,
                                      doc="[m/s] speed_turn: the speed's noise")
    sigma_gamma_deg: float | None = param(None, positive=True, maximum=180.0,
                                          doc="[deg] speed_turn: the heading's per tick")
    wheel_k: float | None = param(None, minimum=0.0, maximum=1e3,
                                  doc="[sqrt(m)] wheel: slip growing with the distance rolled")
    wheel_floor_m: float | None = param(None, positive=True, maximum=1e3,
                                        doc="[m] wheel: the least noise a tick")
    wheel_c: float | None = param(None, minimum=0.0, maximum=1e3,
                                  doc="wheel: slip per unit change of a wheel's increment")
    wheel_common: float | None = param(None, minimum=0.0, maximum=1e3,
                                       doc="wheel: an error common to both wheels, per unit "
                                           "of increment")
    per_friction: bool | None = param(None, doc="wheel: the slip terms grow with 1/mu of the "
                                                "floor under the estimate (from the world's "
                                                "map of its floors)")


@dataclass(frozen=True, kw_only=True)
class SigmaPointsKeys:
    """``[estimators.sigma_points]``: van der Merwe's scaled sigma points, shared by every
    unscented filter of the run (the paper's weights are alpha = a, kappa = 0)."""

    alpha: float = param(1.0, positive=True, maximum=10.0, doc="spread")
    beta: float = param(2.0, minimum=-1e3, maximum=1e3, doc="2 is optimal for a Gaussian")
    kappa: float = param(0.0, minimum=-3.0, maximum=1e3, doc="alpha^2 (3 + kappa) > 0")

    def __post_init__(self) -> None:
        if self.alpha**2 * (3 + self.kappa) <= 0:
            raise ValueError("kappa: alpha^2 (3 + kappa) must be positive")


@dataclass(frozen=True, kw_only=True)
class KinematicsKeys:
    """``[estimators.kinematics]``: the odometry's geometry as the filters know it. Each key
    given overrides the calibration's; without a calibration, the nominal robot's (its
    URDF, measured when it is loaded)."""

    wheel_radius_l_m: float | None = param(None, minimum=1e-3, maximum=100.0,
                                           doc="[m] the encoders turn the left wheel's angle "
                                               "into a distance with it")
    wheel_radius_r_m: float | None = param(None, minimum=1e-3, maximum=100.0,
                                           doc="[m] and the right wheel's")
    wheel_base_m: float | None = param(None, minimum=1e-3, maximum=100.0,
                                       doc="[m] the motion model's L")


_WATCHDOG = WatchdogConfig


@dataclass(frozen=True, kw_only=True)
class WatchdogKeys:
    """``[estimators.watchdog]``: how each estimator's consistency is watched, and what the
    one in the loop does when it is lost."""

    window_scans: int = param(_WATCHDOG.window_scans, minimum=1, maximum=10_000,
                              doc="the last this many scans that saw a landmark are judged "
                                  "together")
    probability: float = param(_WATCHDOG.probability, positive=True, maximum=1.0 - 1e-12,
                               doc="their summed NIS beyond this chi-square quantile, or")
    gated_share: float = param(_WATCHDOG.gated_share, minimum=0.0, maximum=1.0,
                               doc="more than this share of their observations gated out: "
                                   "diverged")
    min_gated: int = param(_WATCHDOG.min_gated, minimum=1, maximum=1_000_000,
                           doc="(gated: at least this many)")
    lost_scans: int = param(_WATCHDOG.lost_scans, minimum=1, maximum=10_000,
                            doc="over the last this many of them, every observation's NIS")
    lost_nis: float = param(_WATCHDOG.lost_nis, positive=True, maximum=1e12,
                            doc="beyond this per degree of freedom: lost")
    relocalise: bool = param(_WATCHDOG.relocalise,
                             doc="the one in the loop, once lost, is set again from the "
                                 "landmarks")
    fix_observations: int = param(_WATCHDOG.fix_observations, minimum=2, maximum=10_000,
                                  doc="from at least this many observations (of two "
                                      "landmarks or more)")
    spin_deg_s: float = param(math.degrees(_WATCHDOG.spin), positive=True, maximum=3600.0,
                              doc="[deg/s] it turns on the spot to look for them,")
    look_every_deg: float = param(math.degrees(_WATCHDOG.look_every), positive=True,
                                  maximum=360.0, doc="[deg] by this much at a time,")
    look_s: float = param(_WATCHDOG.look_s, minimum=0.0, maximum=60.0,
                          doc="[s] standing still this long after each turn to look,")
    resume_sigma_m: float = param(_WATCHDOG.resume_sigma_m, positive=True, maximum=1e3,
                                  doc="[m] and drives on once its position's standard "
                                      "deviation is within this")
    resume_sigma_deg: float = param(math.degrees(_WATCHDOG.resume_sigma), positive=True,
                                    maximum=360.0, doc="[deg] and its heading's within this")


@dataclass(frozen=True, kw_only=True)
class EstimatorsKeys:
    """``[estimators]``: which estimators run, what they share, and what they are told of the
    robot and its sensors. Each estimator's own settings are the table of its name
    (``[estimators.faukf]``); a plug-in's names its class (``class = "module:Class"``)."""

    run: tuple[str, ...] | None = param(None, doc="their names, in order; default every "
                                                  "shipped estimator")
    in_loop: str = param(DEFAULT_IN_LOOP, doc="the one whose estimate the robot drives on; one of "
                                      "run")
    initial_sigma: tuple[float, float, float] = param(
        DEFAULT_INITIAL_SIGMA, doc="[m, m, deg] the start estimate's standard deviations, P0; "
                               "each positive, x and y at most 1e3, the heading at most 360")
    initial: str = param("draw", choices=("draw", "truth"),
                         doc="draw: every estimator starts at one draw from N(start, P0); "
                             "truth: at the true start")
    calibration: str | None = param(None, doc='a calibration file (a shipped name or a path) '
                                              'for R, the kinematics and Q; "none": none. '
                                              'Without one, the filters are told the lidar\'s '
                                              'stated noise and the default Q: the run is '
                                              'uncalibrated')
    gate_probability: float = param(0.999, positive=True, maximum=1.0,
                                    doc="the chi-square gate on each landmark's innovation; "
                                        "1: no gate")
    range_sigma_m: float | None = param(None, minimum=1e-6, maximum=1e3,
                                        doc="[m] the range noise the filters are told (their "
                                            "R); default the calibration's, else the lidar's "
                                            "landmark_noise, else 0.05")
    bearing_sigma_deg: float | None = param(None, minimum=1e-6, maximum=180.0,
                                            doc="[deg] likewise; else 0.05")
    range_bias_m: float | None = param(None, minimum=-1e3, maximum=1e3,
                                       doc="[m] taken off each range before the filters see "
                                           "it; default the calibration's, else 0")
    bearing_bias_deg: float | None = param(None, minimum=-180.0, maximum=180.0,
                                           doc="[deg] likewise")
    process_noise: ProcessNoiseKeys = param(ProcessNoiseKeys(), doc="Q: [estimators.process_noise]")
    sigma_points: SigmaPointsKeys = param(SigmaPointsKeys(),
                                          doc="[estimators.sigma_points]")
    kinematics: KinematicsKeys = param(KinematicsKeys(), doc="[estimators.kinematics]")
    watchdog: WatchdogKeys = param(WatchdogKeys(), doc="[estimators.watchdog]")
    association: str | None = param(None, choices=ASSOCIATIONS,
                                    doc="how every estimator pairs the lidar's detections "
                                        "with the map's poles: known (the oracle's names), "
                                        "nearest or jcbb; default known with the oracle "
                                        "detector, jcbb with the scan detector. "
                                        "[estimators.NAME] association sets one estimator's")
    jcbb_max_nodes: int = param(JCBB_MAX_NODES, minimum=1, maximum=10_000_000,
                                doc="JCBB's bound on its search, in hypotheses visited")
    map_resolution_m: float = param(DEFAULT_MAP_RESOLUTION, minimum=0.001, maximum=10.0,
                                    doc="[m] the cells of the occupancy grid a world file is "
                                        "rasterised into, for the estimators that weigh "
                                        "scans against a map (amcl); a world imported from "
                                        "a ROS map has its map's own")


# -- scenario files: planning and control -----------------------------------------------------


_REPLAN = ReplanConfig  # its defaults, as class attributes


@dataclass(frozen=True, kw_only=True)
class PlannerKeys:
    """``[planner]``: the planner and the configuration space it plans in, and when the robot
    replans. The rest of the table is the planner's own settings."""

    name: str | None = param(None, doc="a planner by name (testbed list); default the class's "
                                       "name with class, else rrtstar")
    reference: str | None = param(None, key="class",
                                  doc="a plug-in planner's import path, module:Class (the "
                                      "module looked for beside the scenario first)")
    margin_m: float = param(0.08, minimum=0.0,
                            doc="[m] the safety margin beyond the robot's radius")
    resolution_m: float = param(0.01, positive=True, maximum=0.1,
                                doc="[m] the configuration space's grid (at most 2e7 cells)")
    replan_stray_m: float = param(0.25, positive=True,
                                  doc="[m] replan when the estimate is this far from the "
                                      "route ahead")
    replan_stall_s: float = param(6.0, positive=True,
                                  doc="[s] or has come no closer to the goal for this long")
    replan_progress_m: float = param(0.05, minimum=0.0,
                                     doc="[m] (closer: by at least this much)")
    max_replans: int = param(5, minimum=0, doc="a run")
    stop_for_unmapped: bool | None = param(
        None, doc="stop while the scan sees something in the way that the map does not have "
                  "(a person), and plan around it once it has stood there blocked_replan_s; "
                  "default true if people walk in the world")
    unmapped_lookahead_m: float = param(_REPLAN.lookahead, positive=True, maximum=100.0,
                                        doc="[m] how far along the route ahead it looks")
    blocked_replan_s: float = param(_REPLAN.blocked_s, positive=True, maximum=86_400.0,
                                    doc="[s] blocked this long, it plans around what blocks it")


@dataclass(frozen=True, kw_only=True)
class ControllerKeys:
    """``[controller]``: the controller that follows the route. The rest of the table is the
    controller's own settings."""

    name: str | None = param(None, doc="a controller by name; default the class's name with "
                                       "class, else follower")
    reference: str | None = param(None, key="class",
                                  doc="a plug-in controller's import path, module:Class")
    goal_tolerance_m: float = param(0.05, positive=True,
                                    doc="[m] the robot has arrived when its estimate is this "
                                        "close to the goal")


@dataclass(frozen=True, kw_only=True)
class SensorKeys:
    """``[[sensors]]``: a sensor beside the robot's own wheel encoders and lidar (which every
    run has), each table one sensor. The rest of the table is the sensor's own settings."""

    name: str | None = param(None, doc="what its readings are called: letters, digits and _; "
                                       "default the class's name")
    reference: str | None = param(None, key="class",
                                  doc="its factory's import path, module:Class (the module "
                                      "looked for beside the scenario first); default: a "
                                      "sensor registered under name")


# -- scenario files: faults -------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class SpanKeys:
    """A fault in force from ``from_s`` until ``to_s``: ``lidar_blackout`` (no returns)."""

    kind: str = param(choices=FAULT_KINDS, doc="what goes wrong")
    from_s: float = param(minimum=0.0, maximum=MAX_DURATION_S,
                          doc="[s] when it begins, within the time limit")
    to_s: float = param(maximum=1e9, doc="[s] when it ends: later than from_s")

    def __post_init__(self) -> None:
        if self.to_s <= self.from_s:
            raise ValueError(f"to_s: must be later than from_s ({self.from_s:g} s), not "
                             f"{self.to_s:g}")


@dataclass(frozen=True, kw_only=True)
class WheelFaultKeys(SpanKeys):
    """``encoder_freeze``: a wheel's encoder stops counting; ``wheel_stall``: its motor gives
    no torque."""

    wheel: str = param(choices=WHEELS, doc="the wheel: left or right")


@dataclass(frozen=True, kw_only=True)
class SpuriousKeys(SpanKeys):
    """``spurious_landmarks``: false returns with wrong ids, at random in the field of
    view."""

    rate_hz: float = param(positive=True, maximum=1000.0, doc="[1/s] false returns a second")


@dataclass(frozen=True, kw_only=True)
class LidarBiasKeys(SpanKeys):
    """``lidar_bias``: every observation off by a constant."""

    range_m: float = param(0.0, minimum=-10.0, maximum=10.0, doc="[m]")
    bearing_deg: float = param(0.0, minimum=-180.0, maximum=180.0, doc="[deg]")


@dataclass(frozen=True, kw_only=True)
class KidnapKeys:
    """``kidnap``: the robot lifted and set down elsewhere, at one instant."""

    kind: str = param(choices=FAULT_KINDS, doc="kidnap")
    at_s: float = param(minimum=0.0, maximum=MAX_DURATION_S, doc="[s] when, within the time limit")
    offset: tuple[float, float, float] = param(
        doc="[m, m, deg] dx, dy in the world frame (each within +/-100 m) and the change of "
            "heading (within +/-360)")


FAULT_KEYS: dict[str, type] = {  # a [[faults]] table's keys, by its kind
    "lidar_blackout": SpanKeys,
    "spurious_landmarks": SpuriousKeys,
    "lidar_bias": LidarBiasKeys,
    "encoder_freeze": WheelFaultKeys,
    "wheel_stall": WheelFaultKeys,
    "kidnap": KidnapKeys,
}


# -- scenario files: the top level ------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class GeneratedWorldKeys:
    """``world = { generate = ... }``: a world generated from a seed instead of a file."""

    generate: str = param(choices=GENERATED_KINDS, doc="its kind")
    seed: int = param(0, minimum=0,
                      doc="its seed (testbed sweep --vary world draws one a run instead)")
    size: tuple[float, float] | None = param(
        None, doc=f"[m] width and height, each {MIN_GENERATED_SIZE:g} to "
                  f"{MAX_GENERATED_SIZE:g}; default the kind's: "
                  + ", ".join(f"{kind} {w:g} x {h:g}" for kind, (w, h) in GENERATED_SIZE.items()))


@dataclass(frozen=True, kw_only=True)
class ScenarioKeys:
    """A scenario file's top level: which world, and the route. ``extends = "other"`` starts
    from another scenario's settings (its name, description and [expect] are never
    inherited); paths are relative to the file."""

    name: str | None = param(None, doc="letters, digits and _ . + -, at most 128 characters "
                                       "(it names the results files); default the file's "
                                       "name")
    description: str = param("", doc="one line for people")
    world: GeneratedWorldKeys | str = param(doc="a shipped world's name, a world file, or a "
                                                "generated world's table")
    seed: int = param(0, minimum=0,
                      doc="the default seed of its runs (testbed run --seed overrides it)")
    duration_s: float = param(positive=True, maximum=MAX_DURATION_S,
                              doc="[s] the time limit of a run")
    start: tuple[float, float, float] | None = param(
        None, doc="[m, m, deg] x, y and heading (within +/-360); required, but with a "
                  "generated world, where start and goal may both be left to its generator")
    goal: tuple[float, float] | None = param(None, doc="[m] x, y; required, as start is")
    waypoints: tuple[tuple[float, float], ...] = param(
        (), doc="[m] a fixed route through these to the goal instead of a plan")
    plugin_timeout_s: float = param(
        PLUGIN_TIME_LIMIT_S, positive=True, maximum=86_400.0,
        doc="[s] the longest one call of a plug-in's code (its factory, a method) may take "
            "before the run fails naming it; the testbed's own components are not timed")


# Every table of a scenario file with fixed keys, where it sits, in the reference's order.
# ([[faults]] are FAULT_KEYS by kind; [expect] and [reference] hold results' fields.)
SCENARIO_TABLES: tuple[tuple[str, type], ...] = (
    ("", ScenarioKeys),
    ("world", GeneratedWorldKeys),
    ("rates", RatesKeys),
    ("robot", RobotKeys),
    ("robot.variation", VariationKeys),
    ("lidar", LidarKeys),
    ("lidar.landmark_noise", LandmarkNoiseKeys),
    ("lidar.landmark_noise.schedule", NoiseStepKeys),
    ("lidar.pole_detector", PoleDetectorKeys),
    ("estimators", EstimatorsKeys),
    ("estimators.process_noise", ProcessNoiseKeys),
    ("estimators.sigma_points", SigmaPointsKeys),
    ("estimators.kinematics", KinematicsKeys),
    ("estimators.watchdog", WatchdogKeys),
    ("planner", PlannerKeys),
    ("controller", ControllerKeys),
    ("sensors", SensorKeys),
)

WORLD_TABLES: tuple[tuple[str, type], ...] = (
    ("", WorldKeys),
    ("bounds", BoundsKeys),
    ("floor", FloorKeys),
    ("map", MapKeys),
    ("walls", WallKeys),
    ("boxes", BoxKeys),
    ("cylinders", CylinderKeys),
    ("furniture", FurnitureKeys),
    ("landmarks", LandmarkKeys),
    ("zones", ZoneKeys),
    ("people", PersonKeys),
)
