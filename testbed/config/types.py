"""Configuration types: what a world and a scenario say, as frozen objects.

This module sits at the bottom of the package's import graph: it imports nothing else of the
package, and every component imports its configuration from here. Loading and checking files
is :mod:`testbed.worlds.loading`'s and :mod:`testbed.scenario.loading`'s job.

Components chosen by name (estimators, planners, controllers) keep their own parameters in a
frozen dataclass whose fields are declared with :func:`param`; the scenario loader reads a
TOML table into it, checking each key's type and range. Our own components do so exactly as a
plug-in's do (``docs/guides/plugins.md``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

# -- component parameters -------------------------------------------------------------------

PLUGIN_TIME_LIMIT_S = 60.0  # [s] a call of a plug-in's code, at most, unless a scenario says


def param(default: Any = dataclasses.MISSING, *, doc: str = "", positive: bool = False,
          minimum: float | None = None, maximum: float | None = None,
          choices: tuple[str, ...] | None = None, key: str | None = None) -> Any:
    """A field of a table's dataclass (a component's parameters, or one table of a world or
    scenario file: :mod:`testbed.config.keys`), as a file sets it.

    ``default`` is what the key takes when the file leaves it out (no default: the key is
    required); ``positive``, ``minimum``, ``maximum`` and ``choices`` are checked when the
    file is loaded, with a one-line error naming the file and the key; ``doc`` is what the
    key means, in the reference the docs are generated from; ``key`` is the file's name for
    the field where it cannot be the field's own (``from``). The field's type annotation says
    what the key holds: ``float``, ``int``, ``bool``, ``str``, a tuple of them
    (``tuple[float, float]`` for exactly two numbers, ``tuple[float, ...]`` for any number),
    ``tuple[tuple[float, float], ...]`` for a list of points, another such dataclass for a
    sub-table and a tuple of one for an array of tables (``[[key]]``); ``X | None`` with the
    default None for a key whose absence means something the loader decides (its doc says
    what). A dataclass may check more in ``__post_init__`` by raising
    ``ValueError("key: what is wrong")``.
    """
    metadata = {"doc": doc, "positive": positive, "minimum": minimum, "maximum": maximum,
                "choices": choices, "key": key}
    return dataclasses.field(default=default, metadata=metadata)


@dataclass(frozen=True)
class ComponentSpec:
    """One estimator, planner or controller of a scenario: its name, the factory that builds it
    (found through :mod:`testbed.config.registry`) and its parameters, already checked."""

    name: str  # what the results call it
    factory: Callable[..., Any]  # called with (setup) or (setup, params)
    params: Any  # an instance of the factory's parameter dataclass, or None
    source: str  # where the factory came from, for messages: "testbed", a module path, ...
    time_limit_s: float = PLUGIN_TIME_LIMIT_S  # [s] a call of a plug-in's code, at most
    # (the scenario's plugin_timeout_s; testbed.core.guard); the testbed's own are not timed


# -- worlds -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Wall:
    """A straight wall: a box centred on the segment ``start``-``end`` [m], ``thickness`` wide,
    reaching ``thickness / 2`` past each end so that walls meeting at a point close the corner."""

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float

    @property
    def center(self) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.start, self.end
        return (x0 + x1) / 2, (y0 + y1) / 2

    @property
    def half_extents(self) -> tuple[float, float]:
        """Half its length (ends included) and half its thickness [m]."""
        (x0, y0), (x1, y1) = self.start, self.end
        length = math.hypot(x1 - x0, y1 - y0)
        return length / 2 + self.thickness / 2, self.thickness / 2

    @property
    def yaw(self) -> float:
        """Direction of the wall [rad]."""
        (x0, y0), (x1, y1) = self.start, self.end
        return math.atan2(y1 - y0, x1 - x0)


@dataclass(frozen=True)
class Box:
    """A box obstacle standing on the floor: centre [m], size along its own x, y [m], yaw [rad]."""

    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float

    @property
    def half_extents(self) -> tuple[float, float]:
        return self.size[0] / 2, self.size[1] / 2


@dataclass(frozen=True)
class Cylinder:
    """A round obstacle (a pillar): centre [m], radius [m]."""

    center: tuple[float, float]
    radius: float
    height: float


FURNITURE_KINDS = ("chair", "table")
# each kind's leg spacing (x, y) [m], leg radius [m] and seat or top height [m] by default
FURNITURE_DEFAULTS: dict[str, tuple[tuple[float, float], float, float]] = {
    "chair": ((0.42, 0.42), 0.012, 0.45), "table": ((1.2, 0.7), 0.02, 0.74)}
FURNITURE_TOP_M = 0.03  # [m] the thickness of a chair's seat or a table's top


@dataclass(frozen=True)
class Furniture:
    """A chair or a table: four round legs at the corners of a ``size`` rectangle (between the
    legs' centres) turned by ``yaw``, and a seat or top at ``height``, above the robot and its
    lidar. The legs are obstacles like any cylinder (the world's :attr:`World.cylinders`
    hold them); the top is drawn, and is in no one's way."""

    kind: str  # one of FURNITURE_KINDS
    center: tuple[float, float]  # [m]
    yaw: float  # [rad]
    size: tuple[float, float]  # [m] between the legs' centres, along its x and y
    leg_radius: float  # [m]
    height: float  # [m] of the seat or top

    def legs(self) -> tuple[Cylinder, ...]:
        """Its four legs, as cylinders up to the top."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        legs = []
        for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            dx, dy = sx * self.size[0] / 2, sy * self.size[1] / 2
            legs.append(Cylinder((self.center[0] + c * dx - s * dy,
                                  self.center[1] + s * dx + c * dy), self.leg_radius,
                                 self.height))
        return tuple(legs)


@dataclass(frozen=True)
class Person:
    """Someone walking through the world (:mod:`testbed.sim.people`): two legs and a body,
    moved along ``waypoints`` at ``speed``, there and back (or round, with ``loop``), resting
    ``pause_s`` at each end. Each run draws the walking speed (``speed_variation``, relative
    standard deviation) and when the walk begins (``start_s`` plus up to ``start_jitter_s``)
    from the run's people stream."""

    name: str
    waypoints: tuple[tuple[float, float], ...]  # [m] at least two
    speed: float  # [m/s]
    speed_variation: float = 0.1  # relative standard deviation of a run's walking speed
    start_s: float = 0.0  # [s] standing at the first waypoint until then
    start_jitter_s: float = 0.0  # [s] and a run's draw of up to this much longer
    pause_s: float = 1.0  # [s] standing at each end of the walk
    loop: bool = False  # from the last waypoint on to the first, not back along the way
    leg_radius: float = 0.03  # [m] at the lidar's height (an ankle)
    height: float = 1.7  # [m]
    hip_half_width: float = 0.09  # [m] a leg's centre from the path's centre line

    @property
    def half_width(self) -> float:
        """[m] from the path's centre line to the outside of a leg."""
        return self.hip_half_width + self.leg_radius


@dataclass(frozen=True)
class Landmark:
    """A pole at a known place with a unique id: the lidar sees it, and so do the filters."""

    id: int
    position: tuple[float, float]
    radius: float
    height: float


@dataclass(frozen=True)
class FrictionZone:
    """A rectangle of floor with its own friction coefficient (a wet or polished patch)."""

    name: str
    min: tuple[float, float]
    max: tuple[float, float]
    friction: float

    def contains(self, x: float, y: float) -> bool:
        return self.min[0] <= x <= self.max[0] and self.min[1] <= y <= self.max[1]


@dataclass(frozen=True)
class World:
    """A validated world: bounds, floor, obstacles, landmarks and friction zones. Its 2-D
    footprint is :func:`testbed.worlds.footprint.world_footprint`."""

    name: str
    description: str
    path: Path
    bounds_min: tuple[float, float]
    bounds_max: tuple[float, float]
    floor_friction: float
    walls: tuple[Wall, ...]
    boxes: tuple[Box, ...]
    cylinders: tuple[Cylinder, ...]
    landmarks: tuple[Landmark, ...]
    zones: tuple[FrictionZone, ...]
    source_map: Path | None = None  # the map_server YAML it was imported from, if any
    furniture: tuple[Furniture, ...] = ()  # chairs and tables (their legs among the cylinders)
    people: tuple[Person, ...] = ()  # who walks through it (a scenario may add more)

    def friction_at(self, x: float, y: float) -> float:
        """The floor's friction coefficient at a point."""
        for zone in self.zones:
            if zone.contains(x, y):
                return zone.friction
        return self.floor_friction

    def landmark_positions(self) -> NDArray[np.float64]:
        """Landmark centres, shape (n, 2) [m], in the order of :attr:`landmarks`."""
        return np.array([m.position for m in self.landmarks], dtype=float).reshape(-1, 2)


# generated worlds (testbed.worlds.generate): the kinds, and how large a side may be
GENERATED_KINDS = ("rooms", "maze", "warehouse")
GENERATED_SIZE = {"rooms": (8.0, 6.0), "maze": (6.0, 6.0), "warehouse": (10.0, 6.0)}  # [m]
MIN_GENERATED_SIZE, MAX_GENERATED_SIZE = 3.0, 30.0  # [m] a side: 30 x 30 m of rooms is about
# 1800 poles


# -- simulation and sensors -------------------------------------------------------------------

GRAVITY = 9.81  # [m/s^2] the simulation's, and the one the controller's traction limit takes

DEFAULT_PHYSICS_HZ = 250  # chosen by benchmarks/convergence.py (docs/model/robot.md)
DEFAULT_SOLVER_ITERATIONS = 100  # likewise


@dataclass(frozen=True)
class Rates:
    physics_hz: int  # physics steps per second
    control_hz: int  # encoder reads, estimator predicts and motor commands per second
    lidar_hz: int  # lidar scans per second
    solver_iterations: int
    cone_friction: bool = False  # PyBullet's cone friction (off, and why: docs/model/robot.md)

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return self.physics_hz // self.control_hz

    @property
    def ticks_per_scan(self) -> int:
        """Control ticks per lidar scan."""
        return self.control_hz // self.lidar_hz


@dataclass(frozen=True)
class RobotVariation:
    """How much one built robot differs from the nominal one: standard deviations of the
    deviations drawn for every run (``[robot.variation]``). Relative ones are fractions."""

    wheel_radius: float = 0.003  # the wheels' radius, relative, common to the pair (a batch)
    wheel_mismatch: float = 0.0002  # and each wheel's own, relative: the pair is matched
    wheel_base: float = 0.01  # the effective wheel base (the wheel joints' spacing), relative
    tyre_friction: float = 0.05  # each tyre's friction coefficient, relative
    mass: float = 0.05  # every link's mass and inertia together, relative
    com_offset: float = 0.002  # [m] the chassis' centre of mass, along x and along y
    motor_gain: float = 0.02  # each motor's speed per commanded speed, relative
    tyre_stiffness: float = 0.03  # each tyre's slip stiffness, relative (rubber, wear)


NO_VARIATION = RobotVariation(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotDeviation:
    """How the robot of one run differs from the nominal one: factors on the nominal values
    (1 is nominal) and the centre-of-mass offset."""

    wheel_radius: tuple[float, float]  # left, right
    wheel_base: float
    tyre_friction: tuple[float, float]
    mass: float
    com_offset: tuple[float, float]  # [m] x, y in the base frame
    motor_gain: tuple[float, float]
    tyre_stiffness: tuple[float, float] = (1.0, 1.0)

    @property
    def nominal(self) -> bool:
        return self == NOMINAL_ROBOT


NOMINAL_ROBOT = RobotDeviation((1.0, 1.0), 1.0, (1.0, 1.0), 1.0, (0.0, 0.0), (1.0, 1.0),
                               (1.0, 1.0))


@dataclass(frozen=True)
class Tyre:
    """A tyre's slip stiffness, per unit of its load (so that a heavier load stiffens it as a
    longer contact patch does): the brush model's (testbed.sim.tyre). Chosen, not measured:
    docs/model/tyre.md says why."""

    longitudinal: float = 10.0  # [N/N per unit slip ratio] C_kappa / N
    cornering: float = 8.0  # [N/N per rad] C_alpha / N
    rolling_floor_m_s: float = 0.02  # [m/s] the rolling speed the slip is taken over, at least
    # (standing still, any slip velocity is "large": the floor keeps the force defined)

    def scaled(self, factor: float) -> Tyre:
        """This tyre with both stiffnesses times ``factor`` (one built tyre's)."""
        return dataclasses.replace(self, longitudinal=self.longitudinal * factor,
                                   cornering=self.cornering * factor)


@dataclass(frozen=True)
class RobotConfig:
    urdf: Path
    wheel_friction: float = 1.0  # tyre friction coefficient; PyBullet multiplies it by the floor's
    max_wheel_speed: float = 1.5  # [m/s] rim speed the motor controller commands at most
    motor_time_constant: float = 0.03  # [s] first-order lag of each motor's speed
    stall_torque: float = 0.056  # [N m] at the wheel, at zero speed (docs/model/robot.md)
    no_load_speed: float = 1000 * 2 * math.pi / 60  # [rad/s] of the wheel: torque falls to 0
    encoder_ticks_per_rev: float = 12 * 29.86  # counts per wheel revolution; 0: ideal
    assumed_floor_friction: float = 0.8  # what the robot takes the floor's friction to be,
    # everywhere: it cannot see the floor, and nothing on its side reads the world's
    settle_s: float = 0.1  # [s] the robot rests on its wheels this long before the clock starts
    variation: RobotVariation = RobotVariation()
    tyre: Tyre = Tyre()  # the tyres' slip stiffness (testbed.sim.tyre)
    caster_rolling_resistance: float = 0.02  # the ball casters' resistance per unit load


@dataclass(frozen=True)
class NoiseStep:
    """From ``from_s`` on (sim time [s]) the lidar's added noise has these standard deviations."""

    from_s: float
    range_sigma: float  # [m]
    bearing_sigma: float  # [rad]


DETECTORS = ("oracle", "scan")  # how the lidar's observations are made (testbed.sensors.lidar)


@dataclass(frozen=True)
class PoleDetectorConfig:
    """What the scan detector (:mod:`testbed.sensors.detection`) takes for a landmark pole
    (``[lidar.pole_detector]``; why these defaults: its ``DetectorConfig``)."""

    radius: float | None = None  # [m] the poles' radius it looks for; None: the map's poles'
    radius_tolerance: float = 0.2  # a fitted radius may differ from it by this share of it
    jump: float = 0.05  # [m] a range step between neighbouring rays beyond this splits the scan
    min_points: int = 2  # rays a pole's segment has at least
    max_residual: float = 0.02  # [m] RMS distance of the segment's points from the fitted circle


@dataclass(frozen=True)
class LidarConfig:
    fov: float  # [rad] full field of view, centred on the robot's heading
    max_range: float  # [m]
    rays: int
    landmark_noise: tuple[NoiseStep, ...]  # added to each landmark observation; sorted by
    # from_s, the first from 0 (the paper's model of the sensor)
    ray_range_sigma: float = 0.01  # [m] Gaussian noise on each ray's range (LDROBOT LD19)
    ray_dropout: float = 0.01  # probability that a ray returns nothing
    min_hits: int = 2  # rays that must hit a pole for it to be reported
    scan_time: float = 0.0  # [s] the rays are taken over this time, first to last; 0: at once
    latency: float = 0.0  # [s] observations reach the estimators this long after the scan
    detector: str = "oracle"  # one of DETECTORS: "oracle" groups the rays by the body they hit
    pole_detector: PoleDetectorConfig = PoleDetectorConfig()  # the "scan" detector's settings

    def landmark_noise_at(self, t: float) -> NoiseStep:
        """The per-landmark noise in force at sim time ``t`` [s]."""
        current = self.landmark_noise[0]
        for step in self.landmark_noise:
            if step.from_s <= t:
                current = step
        return current


# -- estimators -------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProcessNoiseConfig:
    model: str  # "speed_turn" (the paper's sigma_v, sigma_gamma) or "wheel"
    sigma_v: float  # [m/s]
    sigma_gamma: float  # [rad] per control tick
    wheel_k: float  # [sqrt(m)]
    wheel_floor: float  # [m]
    wheel_c: float = 0.0  # slip per unit change of a wheel's increment (acceleration)
    wheel_common: float = 0.0  # sd of an error common to both wheels, per unit of increment
    per_friction: bool = False  # the slip terms grow with 1/mu of the floor under the estimate


# a scenario without a calibration: the paper's speed_turn model at our old guesses
DEFAULT_PROCESS_NOISE = ProcessNoiseConfig("speed_turn", sigma_v=0.05,
                                           sigma_gamma=math.radians(0.05), wheel_k=0.002,
                                           wheel_floor=1e-5)


@dataclass(frozen=True)
class Kinematics:
    """The odometry's geometry as the estimators know it. ``None`` stands for the nominal
    robot's value (its URDF, measured when it is loaded); a calibration measures them."""

    wheel_radius_l: float | None = None  # [m] the encoders turn wheel angles into distances
    wheel_radius_r: float | None = None  # [m] with these
    wheel_base: float | None = None  # [m] the motion model's L

    def radii(self, nominal_radius: float) -> tuple[float, float]:
        return (self.wheel_radius_l or nominal_radius, self.wheel_radius_r or nominal_radius)

    def base(self, nominal_base: float) -> float:
        return self.wheel_base or nominal_base


NOMINAL_KINEMATICS = Kinematics()


@dataclass(frozen=True)
class Calibration:
    """What ``testbed calibrate`` measured of a robot in a world (a calibration file's
    ``[lidar]``, ``[kinematics]`` and ``[process_noise]``): the estimators' R, odometry and Q."""

    path: Path
    range_sigma: float  # [m] standard deviation of a landmark's range, its bias taken off
    bearing_sigma: float  # [rad]
    range_bias: float  # [m] mean error of a landmark's range (observed minus true)
    bearing_bias: float  # [rad]
    kinematics: Kinematics  # every field set
    process_noise: ProcessNoiseConfig


@dataclass(frozen=True)
class SigmaPointsConfig:
    """Van der Merwe's scaled sigma points, shared by every unscented filter of a run."""

    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0


@dataclass(frozen=True)
class WatchdogConfig:
    """``[estimators.watchdog]``: how each estimator's consistency is watched, and what the
    in-loop one does when it is lost (:mod:`testbed.loop.watchdog`)."""

    window_scans: int = 10  # the last this many scans that saw a landmark are judged together
    probability: float = 0.9999  # the window's summed NIS beyond this chi-square quantile, or
    gated_share: float = 0.6  # more than this share of its observations gated out: diverged
    min_gated: int = 3  # (gated: at least this many)
    lost_scans: int = 4  # over the last this many of them, the NIS of every observation
    lost_nis: float = 100.0  # against the estimate beyond this per degree of freedom: lost
    relocalise: bool = True  # the in-loop estimator, once lost, is set again from the landmarks
    fix_observations: int = 6  # from at least this many observations (of two landmarks or more)
    spin: float = math.radians(60.0)  # [rad/s] the robot turns on the spot to look for them,
    look_every: float = math.radians(45.0)  # [rad] by this much at a time,
    look_s: float = 0.6  # [s] standing still this long after each turn to look,
    resume_sigma_m: float = 0.01  # and drives on once the estimate's position and heading
    resume_sigma: float = math.radians(2.0)  # standard deviations are within these [m, rad]


DEFAULT_INITIAL_SIGMA = (0.01, 0.01, 1.0)  # [m, m, deg] the start estimate's sd, unless told
ASSOCIATIONS = ("known", "nearest", "jcbb")  # how detections are paired with the map's poles
JCBB_MAX_NODES = 2000  # JCBB's bound on its search, in hypotheses visited


DEFAULT_MAP_RESOLUTION = 0.01  # [m] a world file's occupancy grid: a fifth of the robot's
# wheel base, the lidar rays' 1 cm noise


@dataclass(frozen=True)
class EstimatorsConfig:
    """What every estimator of a run shares, and which ones run."""

    run: tuple[ComponentSpec, ...]  # in this order
    in_loop: str  # the one whose estimate drives the controller
    initial_sigma: tuple[float, float, float]  # [m, m, rad]
    range_sigma: float  # [m] the R the filters are told the lidar has (adaptive ones start there)
    bearing_sigma: float  # [rad]
    gate_probability: float | None  # chi-square gate on each landmark's innovation
    process_noise: ProcessNoiseConfig
    sigma_points: SigmaPointsConfig
    initial: str = "draw"  # "draw": start at a draw from N(start, P0); "truth": at the start
    kinematics: Kinematics = NOMINAL_KINEMATICS
    range_bias: float = 0.0  # [m] the lidar's range bias, taken off each range before the filters
    bearing_bias: float = 0.0  # [rad] and its bearing bias
    calibration: Path | None = None  # the calibration file these came from, if any
    watchdog: WatchdogConfig = WatchdogConfig()
    association: tuple[tuple[str, str], ...] = ()  # (estimator, one of ASSOCIATIONS); else known
    jcbb_max_nodes: int = JCBB_MAX_NODES  # JCBB's bound on its search
    map_resolution: float = DEFAULT_MAP_RESOLUTION  # [m] a world file's occupancy grid's cells

    def association_of(self, name: str) -> str:
        """How the estimator ``name`` pairs the lidar's detections with the map's poles."""
        return dict(self.association).get(name, "known")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.run)


def check_r_factors(low: float, high: float) -> None:
    """An adaptive filter's bounds on R, as multiples of its initial R, in order."""
    if low > high:
        raise ValueError(f"r_min_factor: must not exceed r_max_factor ({high:g}), not {low:g}")


FUZZY_INPUT_SETS = ("S", "MS", "ZE", "MB", "B")
FUZZY_OUTPUT_SETS = ("RL", "R", "M", "I", "IL")
Corners = tuple[float, float, float, float]


@dataclass(frozen=True)
class FuzzyParams:
    """The FAUKF's adaptation of R (``[estimators.faukf]``; the method: ``docs/model/index.md``).

    Defaults: ZE covers DOM's 95% band for a well-matched filter at W = 20 (about 0.6-1.5);
    the output universe keeps one update's change of R within a factor (1 +/- 0.6^3) =
    0.78..1.22. Each set is given by its corners a, b, c, d (a triangle repeats its peak).
    """

    window: int = param(20, minimum=1, maximum=100_000, doc="landmark innovations in the window")
    dom: str = param("trace", choices=("trace", "nis", "per_axis"),
                     doc="degree of match: the paper's tr(C_A)/tr(C_T), the mean NIS / 2, or "
                         "one per measurement component, each scaling its own variance")
    defuzzify: str = param("centroid", choices=("centroid", "weighted_average"),
                           doc="the output: the centroid, or the paper's eq. 37 (the output "
                               "sets' peaks weighted by their rules' strengths)")
    input_range: tuple[float, float] = param((0.0, 4.0), minimum=0.0, maximum=1e6,
                                             doc="DOM universe")
    S: Corners = param((0.0, 0.0, 0.3, 0.6), minimum=-1e6, maximum=1e6,
                     doc="the DOM set small: its corners a, b, c, d")
    MS: Corners = param((0.3, 0.6, 0.6, 1.0), minimum=-1e6, maximum=1e6,
                     doc="the DOM set medium small: its corners a, b, c, d")
    ZE: Corners = param((0.6, 1.0, 1.0, 1.6), minimum=-1e6, maximum=1e6,
                     doc="the DOM set about one (zero error): its corners a, b, c, d")
    MB: Corners = param((1.0, 1.6, 1.6, 2.5), minimum=-1e6, maximum=1e6,
                     doc="the DOM set medium big: its corners a, b, c, d")
    B: Corners = param((1.6, 2.5, 4.0, 4.0), minimum=-1e6, maximum=1e6,
                     doc="the DOM set big: its corners a, b, c, d")
    output_range: tuple[float, float] = param((-0.6, 0.6), minimum=-10.0, maximum=10.0,
                                              doc="alpha universe (R's factor 1 + alpha^3)")
    output_points: int = param(241, minimum=3, maximum=100_001,
                               doc="samples of the alpha universe")
    RL: Corners = param((-0.6, -0.6, -0.6, -0.3), minimum=-10.0, maximum=10.0,
                     doc="the alpha set large decrease: its corners a, b, c, d")
    R: Corners = param((-0.6, -0.3, -0.3, 0.0), minimum=-10.0, maximum=10.0,
                     doc="the alpha set decrease: its corners a, b, c, d")
    M: Corners = param((-0.3, 0.0, 0.0, 0.3), minimum=-10.0, maximum=10.0,
                     doc="the alpha set maintain: its corners a, b, c, d")
    I: Corners = param((0.0, 0.3, 0.3, 0.6), minimum=-10.0, maximum=10.0,  # noqa: E741 (the paper's name)
                     doc="the alpha set increase: its corners a, b, c, d")
    IL: Corners = param((0.3, 0.6, 0.6, 0.6), minimum=-10.0, maximum=10.0,
                     doc="the alpha set large increase: its corners a, b, c, d")
    r_min_factor: float = param(0.01, positive=True, maximum=1e6,
                                doc="R's diagonal stays at least this multiple of the initial R")
    r_max_factor: float = param(100.0, positive=True, maximum=1e6,
                                doc="and at most this multiple")

    def __post_init__(self) -> None:
        check_r_factors(self.r_min_factor, self.r_max_factor)
        for key in ("input_range", "output_range"):
            lo, hi = getattr(self, key)
            if not hi > lo:
                raise ValueError(f"{key}: must run from low to high, not {[lo, hi]}")
        for key in (*FUZZY_INPUT_SETS, *FUZZY_OUTPUT_SETS):
            a, b, c, d = getattr(self, key)
            if not a <= b <= c <= d:
                raise ValueError(f"{key}: corners must be ordered a <= b <= c <= d, "
                                 f"not {[a, b, c, d]}")

    @property
    def input_sets(self) -> tuple[Corners, ...]:
        return tuple(getattr(self, key) for key in FUZZY_INPUT_SETS)

    @property
    def output_sets(self) -> tuple[Corners, ...]:
        return tuple(getattr(self, key) for key in FUZZY_OUTPUT_SETS)


@dataclass(frozen=True)
class SageHusaParams:
    """The AUKF's covariance matching of R's diagonal (``[estimators.aukf]``; the method:
    ``docs/model/index.md``)."""

    fading: float = param(0.97, positive=True, maximum=0.9999, doc="b, the fading factor")
    burn_in: int = param(20, minimum=0, maximum=1_000_000,
                         doc="landmark innovations before R first changes")
    r_min_factor: float = param(0.25, positive=True, maximum=1e6,
                                doc="R's diagonal stays at least this multiple of the initial R")
    r_max_factor: float = param(100.0, positive=True, maximum=1e6,
                                doc="and at most this multiple")

    def __post_init__(self) -> None:
        check_r_factors(self.r_min_factor, self.r_max_factor)


AMCL_LASER_MODELS = ("likelihood_field", "likelihood_field_prob")
AMCL_INITIAL = ("draw", "global")


@dataclass(frozen=True)
class AmclParams:
    """AMCL's settings (``[estimators.amcl]``; the method: ``docs/model/filters.md``), by
    Nav2's names. The defaults are Nav2's (``nav2_amcl``, Humble and Jazzy) except where the
    testbed's 0.05 m robot and its 0.5 m lidar need others: each such default says so."""

    alpha1: float = param(0.02, minimum=0.0, maximum=100.0,
                          doc="rotation noise from rotation, a variance factor (Nav2: 0.2; "
                              "ours a tenth, for an odometry good to a fraction of a percent "
                              "that a 0.5 m lidar must often carry alone)")
    alpha2: float = param(0.02, minimum=0.0, maximum=100.0,
                          doc="rotation noise from translation [rad^2/m^2] (Nav2: 0.2)")
    alpha3: float = param(0.02, minimum=0.0, maximum=100.0,
                          doc="translation noise from translation (Nav2: 0.2)")
    alpha4: float = param(0.02, minimum=0.0, maximum=100.0,
                          doc="translation noise from rotation [m^2/rad^2] (Nav2: 0.2)")
    laser_model_type: str = param("likelihood_field_prob", choices=AMCL_LASER_MODELS,
                                  doc="likelihood_field_prob: each particle weighted by the "
                                      "product of its beams' likelihoods; "
                                      "likelihood_field (Nav2's default): by 1 + the sum of "
                                      "their cubes, too flat for a 0.5 m lidar to hold the "
                                      "robot (docs/model/filters.md)")
    z_hit: float = param(0.95, minimum=0.0, maximum=1.0,
                         doc="weight of the hit term (Nav2: 0.5; ours keeps Nav2's balance "
                             "with z_rand / range for a 0.5 m lidar instead of a 12 m one)")
    z_rand: float = param(0.05, minimum=0.0, maximum=1.0,
                          doc="weight of the random term, divided by the range (Nav2: 0.5)")
    sigma_hit: float = param(0.02, positive=True, maximum=100.0,
                             doc="[m] the hit term's standard deviation (Nav2: 0.2; ours "
                                 "twice the rays' 1 cm noise)")
    laser_likelihood_max_dist: float = param(0.2, positive=True, maximum=100.0,
                                             doc="[m] the likelihood field's cap (Nav2: 2.0; "
                                                 "ours keeps Nav2's 10 sigma_hit)")
    laser_max_range: float = param(100.0, maximum=1e6,
                                   doc="[m] beams at or beyond min(this, the lidar's range) "
                                       "are skipped; <= 0: the lidar's (Nav2's)")
    laser_min_range: float = param(-1.0, maximum=1e6,
                                   doc="[m] beams at or below this read as max range; <= 0: "
                                       "none (Nav2's)")
    max_beams: int = param(60, minimum=2, maximum=100_000,
                           doc="evenly spaced beams of each scan weighed (Nav2's)")
    min_particles: int = param(500, minimum=1, maximum=1_000_000, doc="Nav2's")
    max_particles: int = param(2000, minimum=1, maximum=1_000_000, doc="Nav2's")
    pf_err: float = param(0.05, positive=True, maximum=1.0,
                          doc="KLD sampling's bound on the error (Nav2's)")
    pf_z: float = param(0.99, positive=True, maximum=10.0,
                        doc="KLD sampling's normal quantile, used as the value it is, as "
                            "Nav2 uses it (Nav2's)")
    kld_bin_m: float = param(0.05, positive=True, maximum=100.0,
                             doc="[m] KLD sampling's histogram bin in x and y (Nav2's is "
                                 "fixed at 0.5; ours a tenth, for a 0.05 m robot)")
    kld_bin_deg: float = param(10.0, positive=True, maximum=360.0,
                               doc="[deg] and in heading (Nav2's, fixed)")
    update_min_d: float = param(0.02, minimum=0.0, maximum=1e6,
                                doc="[m] a scan is weighed once the odometry moved this far "
                                    "along x or y (Nav2: 0.25; ours under half the 0.05 m "
                                    "wheel base, for a 0.5 m lidar)")
    update_min_a: float = param(0.2, minimum=0.0, maximum=100.0,
                                doc="[rad] or turned this much (Nav2's)")
    resample_interval: int = param(1, minimum=1, maximum=1_000_000,
                                   doc="weighed scans between resamplings (Nav2's)")
    recovery_alpha_slow: float = param(0.0, minimum=0.0, maximum=1.0,
                                       doc="the slow average's rate of the weights; 0 (and "
                                           "recovery_alpha_fast 0): no random particles "
                                           "(Nav2's)")
    recovery_alpha_fast: float = param(0.0, minimum=0.0, maximum=1.0,
                                       doc="the fast average's rate (Nav2's; ROS 1's docs "
                                           "suggest 0.001 and 0.1)")
    initial: str = param("draw", choices=AMCL_INITIAL,
                         doc="draw: max_particles from N(x0, P0), the start every estimator "
                             "has; global: spread uniformly over the map's free cells")

    def __post_init__(self) -> None:
        if self.min_particles > self.max_particles:
            raise ValueError(f"min_particles: must not exceed max_particles "
                             f"({self.max_particles}), not {self.min_particles}")
        if self.z_hit + self.z_rand <= 0.0:
            raise ValueError("z_hit: z_hit and z_rand must not both be 0")


# -- planning, replanning and control ---------------------------------------------------------


@dataclass(frozen=True)
class PlanningConfig:
    """The planner of a scenario and the configuration space it plans in."""

    spec: ComponentSpec  # the planner
    margin: float = 0.08  # [m] safety margin beyond the robot's radius
    resolution: float = 0.01  # [m] grid of the configuration space's clearance


@dataclass(frozen=True)
class OmplParams:
    """Our OMPL planners' settings (the rest of ``[planner]``)."""

    iterations: int = param(8000, minimum=1, maximum=1_000_000,
                            doc="counting budget (reproducible)")
    informed: bool = param(False, doc="RRT*: once a path is found, sample only where a "
                                      "shorter one could lie (OMPL's informed sampling)")
    k_nearest: bool = param(True, doc="RRT* and Informed RRT*: rewire the k nearest vertices; "
                                      "false: those within the rewiring radius")
    time_s: float = param(0.0, minimum=0.0, maximum=600.0,
                          doc="> 0: a wall-clock budget instead (not reproducible)")
    simplify: bool = param(True, doc="OMPL's PathSimplifier.simplifyMax after planning")
    taut: bool = param(True, doc="then pull the path taut in the configuration space "
                                 "(testbed.planning.base.pull_taut)")
    range_m: float = param(1.0, minimum=0.0, maximum=1e3,
                           doc="longest tree edge [m]; 0: OMPL's default")
    # OMPL's default, a fifth of the space's extent, is 1.9 m in the office, where edges that
    # long mostly hit something and RRT* then missed the doors in a few runs of 4000 iterations


@dataclass(frozen=True)
class ReplanConfig:
    stray: float = 0.25  # [m] replan when the estimate is this far from the route
    stall_s: float = 6.0  # [s] or when the robot has come no closer to the goal for this long
    progress: float = 0.05  # [m] "closer" means closer by at least this much
    max_replans: int = 5
    stop_for_unmapped: bool = False  # stop for what the scan sees in the way, off the map
    lookahead: float = 0.4  # [m] how far along the route ahead it looks
    blocked_s: float = 3.0  # [s] blocked this long, it plans around what blocks it


@dataclass(frozen=True)
class FollowerParams:
    """The route follower's settings (``[controller]``)."""

    speed_m_s: float = param(1.0, positive=True, maximum=10.0, doc="cruise speed [m/s]")
    max_turn_rate_deg_s: float = param(79.5, positive=True, maximum=3600.0,
                                       doc="the paper's 1.59 degrees per 50 Hz tick")
    max_accel_m_s2: float = param(0.8, positive=True, maximum=100.0,
                                  doc="forward acceleration and braking limit [m/s^2]: braking "
                                      "harder than about 0.9 rocks the robot onto its front "
                                      "caster")
    traction_share: float = param(0.5, positive=True, maximum=1.0,
                                  doc="and at most this share of friction times g, with the "
                                      "floor's friction the robot assumes "
                                      "(robot.assumed_floor_friction)")
    max_turn_accel_deg_s2: float = param(720.0, positive=True, maximum=1e5,
                                         doc="the turn rate's change limit [deg/s^2]")
    heading_gain: float = param(4.0, positive=True, maximum=1e3,
                                doc="turn rate [rad/s] per radian of heading error")
    turn_in_place_deg: float = param(45.0, positive=True, maximum=180.0,
                                     doc="heading error above which it stops and turns")
    turn_exit_share: float = param(0.25, positive=True, maximum=1.0,
                                   doc="it turns on the spot until the error is this share "
                                       "of turn_in_place_deg")
    turn_on_spot_speed_m_s: float = param(0.05, minimum=0.0, maximum=10.0,
                                          doc="below this forward speed a turn on the spot "
                                              "may begin")
    waypoint_tolerance_m: float = param(0.05, positive=True, maximum=100.0,
                                        doc="an intermediate waypoint counts as passed this "
                                            "close")
    pass_radius_factor: float = param(4.0, minimum=1.0, maximum=1e3,
                                      doc="a waypoint already behind counts as passed within "
                                          "this many waypoint tolerances")
    lookahead_m: float = param(0.25, positive=True, maximum=100.0,
                               doc="it steers for a point this far ahead along the route")
    corner_swing_m: float = param(0.02, positive=True, maximum=100.0,
                                  doc="how far it may swing wide of the route after a corner")
    arrival_share: float = param(0.5, positive=True, maximum=1.0,
                                 doc="it stops this share of the goal tolerance away: braking "
                                     "takes the rest")
    min_accel_share: float = param(0.2, positive=True, maximum=1.0,
                                   doc="share of max_accel_m_s2 left at the largest turn rate")


@dataclass(frozen=True)
class ControllerConfig:
    spec: ComponentSpec  # the controller
    goal_tolerance: float = 0.05  # [m] the robot has arrived when its estimate is this close


# -- faults -----------------------------------------------------------------------------------

FAULT_KINDS = ("lidar_blackout", "spurious_landmarks", "lidar_bias", "encoder_freeze",
               "wheel_stall", "kidnap")
WHEELS = ("left", "right")


COMPARISONS = ("==", "!=", "<=", ">=", "<", ">")


@dataclass(frozen=True)
class Expectation:
    """One line of a scenario's ``[expect]``: a results field (a dotted path; ``*`` for every
    estimator) and what it must be."""

    field: str  # "estimators.*.diverged", "goal_rate"
    op: str  # one of COMPARISONS
    bound: bool | float
    scope: tuple[str, ...]  # "run" (each run's results), "sweep" (a sweep's summary), or both


@dataclass(frozen=True)
class Fault:
    """One of a scenario's ``[[faults]]``: what goes wrong from ``from_s`` until ``to_s``
    (sim time [s]). A kidnap happens at one instant: ``from_s == to_s``, its ``at_s``."""

    kind: str  # one of FAULT_KINDS
    from_s: float
    to_s: float
    wheel: int = -1  # encoder_freeze, wheel_stall: 0 the left wheel, 1 the right
    rate_hz: float = 0.0  # spurious_landmarks: false returns per second
    range_bias: float = 0.0  # lidar_bias [m]
    bearing_bias: float = 0.0  # lidar_bias [rad]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # kidnap: dx, dy [m] in the world
    # frame, dheading [rad]

    def active(self, t: float) -> bool:
        """Whether the fault is in force at sim time ``t`` [s] (a kidnap never is: it is an
        event)."""
        return self.from_s <= t < self.to_s

    @property
    def label(self) -> str:
        """The kind, and the wheel for a wheel's fault: ``encoder_freeze (left)``."""
        return f"{self.kind} ({WHEELS[self.wheel]})" if self.wheel >= 0 else self.kind


# -- the scenario -----------------------------------------------------------------------------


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
    planner: PlanningConfig
    replan: ReplanConfig
    reference: dict[str, dict[str, float]]  # published numbers to print beside ours
    reference_source: str
    faults: tuple[Fault, ...] = ()  # in the file's order
    expect: tuple[Expectation, ...] = ()  # what its results must show (testbed.evaluation.expect)
    sensors: tuple[ComponentSpec, ...] = ()  # [[sensors]]: beside the robot's own encoders and
    # lidar, in the file's order
    extends: tuple[Path, ...] = ()  # the scenario files it extends, nearest first

    @property
    def route(self) -> tuple[tuple[float, float], ...]:
        """The waypoints followed by the goal."""
        return (*self.waypoints, self.goal)

    def assumed_friction_at(self, x: float, y: float) -> float:
        """The tyre-floor friction coefficient at a point [m] as the robot assumes it: the
        floor's it is configured with (``[robot] assumed_floor_friction``), the same
        everywhere, times its nominal tyres'. The world's floors are the simulator's truth,
        which nothing on the robot's side reads."""
        return self.robot.wheel_friction * self.robot.assumed_floor_friction
