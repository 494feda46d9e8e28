"""The results of a run and of a sweep, as typed objects: what the results JSON holds.

:class:`RunSummary` is built once, by the run's trace (:mod:`testbed.loop.trace`), and read
by the terminal report, the recording, the sweep and the tests through its fields;
``to_json()`` gives the results document (``docs/reference/results.md``) and ``from_json()``
reads one back.
:class:`SweepSummary` is the same for a sweep's ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar


class ResultsFormatError(ValueError):
    """A results document that is not one the testbed wrote."""


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


def _read(kind: type, data: Any, where: str) -> Any:
    """A dataclass ``kind`` from its JSON form. ``kind.nested`` names the fields that hold
    another such dataclass (False), a table of them by name (True) or a list of them
    (``"list"``)."""
    if not isinstance(data, dict):
        raise ResultsFormatError(f"{where}: must be a table, not {type(data).__name__}")
    nested: dict[str, Any] = getattr(kind, "nested", {})
    values: dict[str, Any] = {}
    for f in dataclasses.fields(kind):
        if f.name not in data:
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
                continue
            raise ResultsFormatError(f"{where}: has no field {f.name!r}")
        value = data[f.name]
        inner = nested.get(f.name)
        if inner is not None and value is None and f.default is None:  # an optional table
            values[f.name] = None
            continue
        if inner is None:
            value = _leaf(value, _hints(kind)[f.name], f"{where}.{f.name}")
        else:
            reader, table = inner
            if table == "list":
                if not isinstance(value, list):
                    raise ResultsFormatError(f"{where}.{f.name}: must be a list, not "
                                             f"{type(value).__name__}")
                value = [_read(reader, v, f"{where}.{f.name}[{i}]") for i, v in enumerate(value)]
            elif table:
                if not isinstance(value, dict):
                    raise ResultsFormatError(f"{where}.{f.name}: must be a table, not "
                                             f"{type(value).__name__}")
                value = {k: _read(reader, v, f"{where}.{f.name}.{k}") for k, v in value.items()}
            else:
                value = _read(reader, value, f"{where}.{f.name}")
        values[f.name] = value
    return kind(**values)


@functools.cache
def _hints(kind: type) -> dict[str, Any]:
    return typing.get_type_hints(kind)


def _leaf(value: Any, hint: Any, where: str) -> Any:
    """A value of a results document checked against its field's type; null in a number's
    place (what the writer puts for a number that is not finite) reads as NaN."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        if value is None:
            return None
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    origin = typing.get_origin(hint)
    if hint is float:
        if value is None:
            return math.nan
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint in (bool, str):
        ok = isinstance(value, hint)
    elif origin is list:
        if isinstance(value, list):
            return [_leaf(v, typing.get_args(hint)[0], f"{where}[{i}]")
                    for i, v in enumerate(value)]
        ok = False
    elif origin is dict:
        if isinstance(value, dict):
            return {k: _leaf(v, typing.get_args(hint)[1], f"{where}.{k}")
                    for k, v in value.items()}
        ok = False
    else:
        ok = True
    if not ok:
        raise ResultsFormatError(f"{where}: must be {_TYPE_NAMES.get(hint, hint)}, not "
                                 f"{type(value).__name__}")
    return value


_TYPE_NAMES = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


@dataclass(frozen=True)
class DiagnosticSummary:
    """One diagnostic of an estimator over a run: its last value and its mean over the updates
    that reported it."""

    final: float
    mean: float


@dataclass(frozen=True)
class AssociationSummary:
    """How an estimator paired the lidar's detections with the map over a run (or a sweep's
    runs together), judged against the truth the simulator knows: a detection of a pole
    paired with that pole is ``correct``, with another ``wrong``, with none ``missed``; a
    false detection paired with a pole is ``false_accepted``."""

    method: str  # known, nearest or jcbb ([estimators] association)
    correct: int
    wrong: int
    missed: int
    false_accepted: int
    capped: int = 0  # scans whose search stopped at its bound (jcbb_max_nodes)


@dataclass(frozen=True)
class PerceptionSummary:
    """What the lidar's detector found over a run (or a sweep's runs together), judged
    against the truth: detections of a landmark pole (``true_detections``) and of anything
    else (``false_detections``: a chair's leg, a box's corner, a fault's false return), and
    the poles wholly in view of a scan that it did not report (``missed``)."""

    detector: str  # oracle or scan ([lidar] detector)
    detections: int
    true_detections: int
    missed: int
    false_detections: int


@dataclass(frozen=True)
class EstimatorSummary:
    rmse_x: float  # [m]
    rmse_y: float  # [m]
    rmse_theta: float  # [rad]
    rmse_pos: float  # [m]
    mae_x: float  # [m]
    mae_y: float  # [m]
    mae_theta: float  # [rad]
    final_error_m: float  # [m] position error at the end
    cpu_s: float  # [s] process time spent in this estimator
    nees_mean: float  # the position's NEES averaged over the run (2 if consistent)
    nees3_mean: float  # the full pose's (3 if consistent)
    updates: int  # measurement items used
    rejected: int  # and turned away by the gate
    diagnostics: dict[str, DiagnosticSummary] = field(default_factory=dict)
    diverged: bool = False  # its watchdog judged it inconsistent (testbed.loop.watchdog)
    diverged_at_s: float | None = None  # [s] the first time
    rpe_trans_m: float | None = None  # [m] RMSE of the relative pose error over 1 m, as evo's
    rpe_rot_rad: float | None = None  # [rad]  (metrics.rpe_rmse; None: under 1 m)
    nis_mean: float | None = None  # its innovations' NIS per degree of freedom (1 if consistent)
    nis_in_bounds: float | None = None  # share of them inside their chi-square 95% interval
    association: AssociationSummary | None = None  # None: it paired the detections itself

    nested: ClassVar[dict[str, tuple[type, bool]]] = {"diagnostics": (DiagnosticSummary, True),
                                                      "association": (AssociationSummary,
                                                                      False)}


@dataclass(frozen=True)
class LidarSummary:
    scans: int
    observations: int  # landmark observations, all scans together
    scans_with_landmark: int
    longest_blind_s: float  # [s] the longest stretch without an observation


@dataclass(frozen=True)
class RobotProperties:
    """One robot as built: what the results JSON's ``robot.nominal`` and ``robot.actual``
    hold."""

    wheel_radius_l_m: float
    wheel_radius_r_m: float
    wheel_base_m: float
    tyre_friction_l: float  # the tyre's coefficient (the tyre model multiplies it by the floor's)
    tyre_friction_r: float
    mass_kg: float
    com_x_m: float  # the chassis' centre of mass in the base frame
    com_y_m: float
    motor_gain_l: float  # wheel speed per commanded speed
    motor_gain_r: float
    tyre_stiffness_l: float  # longitudinal slip stiffness per unit load (the cornering in step)
    tyre_stiffness_r: float


@dataclass(frozen=True)
class RobotSummary:
    """The robot's drawing, which the estimators and the controller know, and the robot this
    run drove (drawn from the run's seed, ``[robot.variation]``)."""

    nominal: RobotProperties
    actual: RobotProperties

    nested: ClassVar[dict[str, tuple[type, bool]]] = {"nominal": (RobotProperties, False),
                                                      "actual": (RobotProperties, False)}


@dataclass(frozen=True)
class FaultSummary:
    """One of the scenario's faults as the run met it, and how long each estimator took to
    recover from it (:func:`testbed.evaluation.metrics.recovery_time`: seconds from its end
    until the position error is back within twice its RMSE over the 3 s before, or 2 cm, for
    1 s, seen before the next fault begins; None: never). ``error_before_m`` is that RMSE [m]:
    an estimator already lost before the fault is back within twice it at once, and
    "recovers" in 0 s from nothing."""

    kind: str
    wheel: str | None  # encoder_freeze, wheel_stall: "left" or "right"
    from_s: float  # [s]
    to_s: float  # [s] (a kidnap's equals from_s)
    recovery_s: dict[str, float | None]
    error_before_m: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class RelocalisationSummary:
    """The in-loop estimator judged lost, and set again from the landmarks."""

    lost_at_s: float
    fixed_at_s: float
    jump_m: float  # [m] how far the fix moved the estimate


@dataclass(frozen=True)
class RunSummary:
    """The headline numbers of one run; ``to_json()`` is the results JSON."""

    scenario: str
    world: str
    seed: int
    sim_s: float  # [s] simulated
    wall_s: float  # [s] wall-clock time of the run
    physics_steps: int
    distance_m: float  # [m] driven (true)
    goal_reached: bool  # stopped at the goal by its estimate and truly within the tolerance
    goal_distance_m: float  # [m] true distance from the goal at the end
    collisions: int  # times the robot came into contact with a wall, obstacle or pole (not a
    # person: people_collisions)
    max_tilt_deg: float
    estimator_in_loop: str
    lidar: LidarSummary
    estimators: dict[str, EstimatorSummary]
    time_to_goal_s: float | None  # [s] when it stopped at the goal; None if it did not
    planner: str | None  # None for a fixed route
    path_length_m: float  # [m] the first plan (simplified), or the fixed route
    path_length_raw_m: float | None  # [m] the first plan before simplification
    planning_s: float  # [s] wall time of all plans
    replans: int
    min_clearance_m: float  # [m] smallest distance from the true pose to an obstacle
    robot: RobotSummary
    calibration: str = "none"  # the calibration file the estimators were told by (its name)
    faults: list[FaultSummary] = field(default_factory=list)
    relocalisations: list[RelocalisationSummary] = field(default_factory=list)
    optimal_path_m: float | None = None  # [m] the shortest path for the robot (visibility graph)
    spl: float | None = None  # success weighted by path length: optimal / max(driven, optimal)
    path_jerk: float = 0.0  # [m^2/s^5] integrated squared jerk of the true path
    path_curvature: float = 0.0  # [1/m] mean absolute curvature of the true path
    perception: PerceptionSummary | None = None  # the lidar's detector against the truth
    people_collisions: int = 0  # times the robot came into contact with a person

    nested: ClassVar[dict[str, tuple[type, bool | str]]] = {
        "perception": (PerceptionSummary, False),
        "lidar": (LidarSummary, False), "estimators": (EstimatorSummary, True),
        "robot": (RobotSummary, False), "faults": (FaultSummary, "list"),
        "relocalisations": (RelocalisationSummary, "list")}

    def to_json(self) -> dict[str, Any]:
        """The results document: plain dicts, lists, numbers and strings, in field order."""
        data: dict[str, Any] = _plain(self)
        return data

    @classmethod
    def from_json(cls, data: Any) -> RunSummary:
        """Read a results document back; ResultsFormatError if it is not one."""
        summary: RunSummary = _read(cls, data, "results")
        return summary


@dataclass(frozen=True)
class ReplaySummary:
    """The headline numbers of a replay (``testbed replay``): a recorded sensor stream (a ROS 2
    bag) run again through a scenario's estimators, judged against the ground truth the
    recording holds. ``to_json()`` is its results JSON: what a run's holds of the estimators
    and the lidar; of the robot's drive, only what the truth shows."""

    source: str  # the bag replayed
    scenario: str  # the scenario whose estimators and map replayed it (its name)
    world: str  # its world (the map)
    seed: int  # the seed of the estimators' start and streams
    sim_s: float  # [s] recorded, first encoder reading to last
    wall_s: float  # [s] wall-clock time of the replay
    distance_m: float  # [m] driven (true)
    estimator_in_loop: str  # the one watched and relocalised, as in the run
    lidar: LidarSummary
    estimators: dict[str, EstimatorSummary]
    calibration: str = "none"
    truth: str = ""  # the topic the ground truth came from
    faults: list[FaultSummary] = field(default_factory=list)  # the scenario's, as replayed
    relocalisations: list[RelocalisationSummary] = field(default_factory=list)

    nested: ClassVar[dict[str, tuple[type, bool | str]]] = {
        "lidar": (LidarSummary, False), "estimators": (EstimatorSummary, True),
        "faults": (FaultSummary, "list"), "relocalisations": (RelocalisationSummary, "list")}

    def to_json(self) -> dict[str, Any]:
        """The replay's results document: plain dicts, lists, numbers and strings."""
        data: dict[str, Any] = _plain(self)
        return data

    @classmethod
    def from_json(cls, data: Any) -> ReplaySummary:
        """Read a replay's results document back; ResultsFormatError if it is not one."""
        summary: ReplaySummary = _read(cls, data, "replay results")
        return summary


@dataclass(frozen=True)
class Comparison:
    """Two estimators' position RMSE over the same seeds, paired."""

    ours: str  # the in-loop estimator
    other: str
    win_rate: float  # share of seeds on which the first has the lower rmse_pos
    p_value: float  # Wilcoxon signed-rank test of the paired differences (two-sided)


@dataclass(frozen=True)
class SweepEstimatorSummary:
    rmse_pos_mean: float
    rmse_pos_std: float
    mae_x_mean: float
    mae_x_std: float
    mae_y_mean: float
    mae_y_std: float
    mae_theta_mean: float
    mae_theta_std: float
    cpu_s_mean: float
    cpu_s_std: float
    anees: float  # the position NEES averaged over the runs at each step, then over the steps
    anees_low: float  # its two-sided 95% chi-square interval for N runs
    anees_high: float
    anees_in_bounds: float  # share of the steps inside the interval
    anees_consistent: bool  # at least CONSISTENT_SHARE of them
    anees3: float  # the same for the full pose
    anees3_low: float
    anees3_high: float
    anees3_in_bounds: float
    anees3_consistent: bool
    diagnostics: dict[str, float] = field(default_factory=dict)  # mean over runs of each run's
    rpe_trans_m_mean: float | None = None  # [m] over the runs that drove 1 m
    rpe_rot_rad_mean: float | None = None  # [rad]
    nis_mean: float | None = None  # the runs' NIS per degree of freedom, averaged
    nis_in_bounds: float | None = None  # the runs' shares inside the 95% interval, averaged
    association: AssociationSummary | None = None  # the runs' pairings together

    nested: ClassVar[dict[str, tuple[type, bool]]] = {"association": (AssociationSummary,
                                                                      False)}


@dataclass(frozen=True)
class FailedRun:
    seed: int
    error: str


@dataclass(frozen=True)
class SweepSummary:
    """A sweep's ``summary.json``."""

    runs: int  # runs that finished
    failed: list[FailedRun]
    seeds: list[int]
    scenario: str | None = None
    estimators: dict[str, SweepEstimatorSummary] = field(default_factory=dict)
    comparisons: dict[str, Comparison] = field(default_factory=dict)  # "a_vs_b"
    goal_rate: float | None = None
    collisions: int = 0
    people_collisions: int = 0
    time_to_goal_mean_s: float | None = None
    optimal_path_m: float | None = None  # [m] the runs' mean (one world: all the same)
    spl_mean: float | None = None
    path_jerk_mean: float | None = None  # [m^2/s^5]
    path_curvature_mean: float | None = None  # [1/m]
    min_clearance_m: float | None = None  # [m] the least over the runs
    perception: PerceptionSummary | None = None  # the runs' detections together

    nested: ClassVar[dict[str, tuple[type, bool | str]]] = {
        "perception": (PerceptionSummary, False),
        "failed": (FailedRun, "list"), "estimators": (SweepEstimatorSummary, True),
        "comparisons": (Comparison, True)}

    def to_json(self) -> dict[str, Any]:
        data: dict[str, Any] = _plain(self)
        return data
