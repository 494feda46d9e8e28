"""A ROS 2 bag read back as the sensor stream a replay feeds the estimators (``testbed
replay``; :mod:`testbed.loop.replay`).

From the bag it takes the wheel encoders (``sensor_msgs/JointState``: the wheel joints'
angles, whose differences times the radii are the distances rolled; or ``nav_msgs/Odometry``:
the wheel distances that make each step of its pose), the lidar (``sensor_msgs/LaserScan``),
the pole observations where the bag has them (the ``/observations`` point cloud a run's bag
carries, exactly as the estimators got them; otherwise, or with ``detect``, the poles are found
in each scan by the scan detector) and the ground truth (``PoseStamped``,
``PoseWithCovarianceStamped`` or ``Odometry``). Messages are taken in the order the bag logged
them; those logged at one time arrive together, the encoders first, as a control tick's
readings do. Stamps that fall on one of the scenario's control ticks (to a microsecond) are
read as that tick's time, so that a run's bag replays on the run's own clock.

A bag that cannot be read, or whose messages are not what a replay needs (a topic missing
or of another type, no messages, time going backwards, values not finite or out of all
reason) is one :class:`~testbed.core.errors.TestbedError` naming the bag, the topic and the
problem, before anything is written.
"""

from __future__ import annotations

import contextlib
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Scenario
from testbed.core.errors import TestbedError, printable
from testbed.core.files import MEGABYTE, file_kind
from testbed.loop.replay import Arrival, has_odometry
from testbed.models import (
    RANGE_BEARING,
    UNIDENTIFIED,
    LaserScan,
    wrap_angle,
)
from testbed.outputs.bag import POINT_DATATYPES
from testbed.sensors import detection
from testbed.sensors.base import Reading
from testbed.sensors.lidar import (
    Observations,
    Scan,
    ScanRecord,
    detection_settings,
    landmark_measurement,
    lidar_noise,
    lidar_to_base,
    scan_ray_poses,
)
from testbed.sim.robot import LEFT_WHEEL, RIGHT_WHEEL, RobotGeometry

Array = NDArray[np.float64]

ENCODER_TYPES = ("sensor_msgs/msg/JointState", "nav_msgs/msg/Odometry")
SCAN_TYPES = ("sensor_msgs/msg/LaserScan",)
OBSERVATION_TYPES = ("sensor_msgs/msg/PointCloud2",)
TRUTH_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
               "nav_msgs/msg/Odometry")
MAX_RAYS = 100_000  # rays in one scan: a 2-D lidar has a few thousand
MAX_OBSERVATIONS = 10_000  # observations of one scan
MAX_MESSAGES = 50_000_000  # on the topics replayed: some 70 hours at 50 Hz, in memory
MAX_STEP_M = 100.0  # [m] a wheel's distance in one encoder reading, beyond any robot's
MAX_COORDINATE_M = 1e6  # [m] a position beyond this is no indoor robot's
TICK_TOLERANCE_S = 1e-6  # [s] a stamp this near a control tick is that tick


@dataclass(frozen=True)
class BagTopics:
    """Which of a bag's topics a replay reads (``testbed replay`` options), and how."""

    encoders: str = "/joint_states"  # JointState or Odometry
    scan: str = "/scan"
    observations: str = "/observations"  # used where the bag has it, unless ``detect``
    truth: str = "/truth"
    wheel_joints: tuple[str, str] = (LEFT_WHEEL, RIGHT_WHEEL)  # in a JointState
    detect: bool = False  # find the poles in the scans even where the bag has observations


@dataclass(frozen=True)
class BagFacts:
    """What a bag's metadata says of the run it holds (a run's bag: ``custom_data``)."""

    scenario: str | None
    seed: int | None


class _MessageError(Exception):
    """A message that is not what a replay needs: the topic and what is wrong."""

    def __init__(self, topic: str, problem: str) -> None:
        super().__init__(problem)
        self.topic = topic
        self.problem = problem


METADATA_LIMIT = 16 * MEGABYTE  # a bag's metadata.yaml: a few kilobytes


def check_bag_source(path: Path) -> None:
    """Refuse, before anything is read, what no replay can open: nothing there, a folder
    without a bag's ``metadata.yaml``, or anything in it (or a bare ``.mcap`` given) that is
    not a regular file (a named pipe would hang the reader); one line each."""
    try:
        if not path.exists():
            raise TestbedError(f"{path}: no such bag (name the bag's folder, or its .mcap file)")
        if path.is_dir():
            metadata = path / "metadata.yaml"
            if not metadata.exists():
                raise TestbedError(f"{path}: is not a ROS 2 bag: it has no metadata.yaml")
            for entry in sorted(path.iterdir()):
                kind = file_kind(entry.stat().st_mode)
                if kind is not None:
                    raise TestbedError(f"{entry}: is {kind}, not a bag's file")
            if not metadata.is_file() or metadata.stat().st_size > METADATA_LIMIT:
                raise TestbedError(f"{metadata}: is not a bag's metadata (a file of at most "
                                   f"{METADATA_LIMIT // MEGABYTE} MB)")
            return
        kind = file_kind(path.stat().st_mode)
        if kind is not None:
            raise TestbedError(f"{path}: is {kind}, not a bag")
        if path.suffix != ".mcap":
            raise TestbedError(f"{path}: is not a ROS 2 bag: name its folder, or its .mcap file")
    except OSError as err:
        raise TestbedError(f"{path}: cannot read it: {err.strerror or err}") from None


def read_bag_facts(folder: Path) -> BagFacts:
    """The scenario and seed a run's bag names in its metadata (None where it names none)."""
    with _OpenBag(folder) as reader:
        custom = getattr(reader.storage.metadata, "custom", None) or {}
    seed = custom.get("testbed.seed")
    return BagFacts(custom.get("testbed.scenario"),
                    int(seed) if isinstance(seed, str) and seed.isdigit() else None)


class _OpenBag:
    """The bag open for reading, its failures one line naming it."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def __enter__(self) -> Any:
        from rosbags.rosbag2 import Reader

        try:
            self.reader = Reader(self.folder)
            self.reader.open()
        except Exception as err:  # rosbags raises many kinds for a bag it cannot read
            raise TestbedError(f"{self.folder}: cannot read it as a ROS 2 bag: "
                               f"{_why(err)}") from None
        return self.reader

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(Exception):  # a bag that failed part way: nothing to add
            self.reader.close()


def _why(err: BaseException) -> str:
    return printable(str(err) or type(err).__name__, 300)


class BagStream:
    """A bag's sensor stream for one scenario's replay: :meth:`arrivals` in the order the
    bag logged them, and the ground truth (:attr:`truth_times`, :attr:`truth`) read first."""

    def __init__(self, folder: Path, scenario: Scenario, geometry: RobotGeometry,
                 topics: BagTopics = BagTopics()) -> None:
        self.folder = folder
        self.scenario = scenario
        self.topics = topics
        config = scenario.estimators
        self.radii = np.array(config.kinematics.radii(geometry.wheel_radius), dtype=float)
        self.wheel_base = config.kinematics.base(geometry.wheel_base)
        self.mount = np.array([*geometry.lidar_offset[:2], 0.0])
        self.lidar_offset = geometry.lidar_offset
        self.dt = 1.0 / scenario.rates.control_hz
        self.R = lidar_noise(scenario)
        self.bias = np.array((config.range_bias, config.bearing_bias), dtype=float)
        self.positions = {m.id: m.position for m in scenario.world.landmarks}
        self.detector = detection_settings(
            scenario.lidar, np.array([m.radius for m in scenario.world.landmarks], dtype=float))
        self.noise = {RANGE_BEARING.name: self.R}
        lidar = scenario.lidar
        self.angles = np.linspace(-lidar.fov / 2, lidar.fov / 2, lidar.rays)  # as a run's
        with _OpenBag(folder) as reader:
            self.kinds = self._check_topics(reader)
            self.truth_times, self.truth = self._read(reader, self._truth_of)
        self._truth_heading = np.unwrap(self.truth[:, 2])  # for placing the scans' rays
        self.named = topics.observations in self.kinds  # observations as the run named them
        if not self.named and scenario.lidar.detector == "oracle":
            why = ("--detect asks" if topics.detect else
                   f"the bag has no {topics.observations}, so")
            raise TestbedError(
                f"{folder}: {why} for the poles to be found in the scans, which names none, "
                f"and {scenario.path}'s estimators pair them by the names an oracle gives "
                '(lidar.detector = "oracle"): replay with a scenario whose lidar.detector is '
                '"scan"')

    # the topics ------------------------------------------------------------------------

    def _check_topics(self, reader: Any) -> dict[str, str]:
        """Each topic the replay reads, with its message type; one line for one that is
        missing, of another type, empty or out of all reason in length."""
        found = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        topics = self.topics
        wanted = [("--encoders", topics.encoders, ENCODER_TYPES, True),
                  ("--scan", topics.scan, SCAN_TYPES, True),
                  ("--truth", topics.truth, TRUTH_TYPES, True),
                  ("--observations", topics.observations, OBSERVATION_TYPES, False)]
        kinds: dict[str, str] = {}
        there = ", ".join(sorted(found)) or "none"
        for flag, topic, types, needed in wanted:
            if topic not in found:
                if needed:
                    raise TestbedError(f"{self.folder}: has no topic {topic}; name the one that "
                                       f"holds it with {flag} TOPIC (topics there: "
                                       f"{printable(there, 300)})")
                continue
            if found[topic] not in types:
                raise TestbedError(f"{self.folder}: {topic}: is {found[topic]}, not "
                                   f"{' or '.join(types)}")
            if counts[topic] == 0:
                raise TestbedError(f"{self.folder}: {topic}: has no messages")
            if counts[topic] > MAX_MESSAGES:
                raise TestbedError(f"{self.folder}: {topic}: has {counts[topic]} messages, "
                                   f"more than a replay takes ({MAX_MESSAGES})")
            kinds[topic] = found[topic]
        if topics.detect or topics.observations not in kinds:
            kinds.pop(topics.observations, None)
        return kinds

    def _read(self, reader: Any, convert: Any) -> tuple[Array, Array]:
        """The ground truth: stamps (n,) [s] and poses (n, 3), in time order."""
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        topic = self.topics.truth
        connections = [c for c in reader.connections if c.topic == topic]
        times: list[float] = []
        poses: list[Array] = []
        try:
            for connection, _, raw in reader.messages(connections=connections):
                t, pose = convert(store.deserialize_cdr(raw, connection.msgtype))
                if times and t < times[-1]:
                    raise _MessageError(topic, f"time goes back at message {len(times) + 1} "
                                   f"({t:.9g} s after {times[-1]:.9g} s)")
                times.append(t)
                poses.append(pose)
        except _MessageError as problem:
            raise TestbedError(f"{self.folder}: {problem.topic}: {problem.problem}") from None
        except Exception as err:
            raise TestbedError(f"{self.folder}: {topic}: cannot read its messages: "
                               f"{_why(err)}") from None
        if not times:
            raise TestbedError(f"{self.folder}: {topic}: has no messages")
        return np.array(times), np.array(poses).reshape(-1, 3)

    def _truth_of(self, message: Any) -> tuple[float, Array]:
        pose = message.pose.pose if hasattr(message.pose, "pose") else message.pose
        return self._stamp(message, self.topics.truth), self._planar(pose, self.topics.truth)

    # the stream --------------------------------------------------------------------------

    def arrivals(self) -> Iterator[Arrival]:
        """The encoders' and the lidar's readings, grouped by the time the bag logged them;
        a TestbedError naming the topic for a message a replay cannot take."""
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        with _OpenBag(self.folder) as reader:
            connections = [c for c in reader.connections if c.topic in self.kinds
                           and c.topic != self.topics.truth]
            state = _StreamState()
            group: list[Reading] = []
            logged = None
            topic = ""
            try:
                for connection, log_ns, raw in reader.messages(connections=connections):
                    topic = connection.topic
                    if logged is not None and log_ns < logged:
                        raise _MessageError(topic, f"the bag's log time goes back at {log_ns} ns")
                    if logged is not None and (log_ns != logged or (
                            topic == self.topics.encoders and has_odometry(group))):
                        if group:
                            yield Arrival(self._tick(logged * 1e-9), _ordered(group))
                        group = []
                    logged = log_ns
                    message = store.deserialize_cdr(raw, connection.msgtype)
                    group += self._readings(topic, connection.msgtype, message, state)
                if group and logged is not None:
                    yield Arrival(self._tick(logged * 1e-9), _ordered(group))
            except _MessageError as problem:
                raise TestbedError(f"{self.folder}: {problem.topic}: "
                                   f"{problem.problem}") from None
            except TestbedError:
                raise
            except Exception as err:
                raise TestbedError(f"{self.folder}: {topic or 'its messages'}: cannot read "
                                   f"them: {_why(err)}") from None
            if state.encoder_messages == 0:
                raise TestbedError(f"{self.folder}: {self.topics.encoders}: has no messages")

    def _readings(self, topic: str, kind: str, message: Any,
                  state: _StreamState) -> list[Reading]:
        topics = self.topics
        if topic == topics.encoders:
            return [self._encoders(kind, message, state)]
        if topic == topics.scan:
            scan = self._scan(message, state)
            if topics.observations not in self.kinds:
                return [self._lidar(scan, self._detected(scan))]
            return self._paired(state, scan.t, scan=scan)
        return self._paired(state, self._stamp(message, topic),
                            observations=self._observations(message))

    def _paired(self, state: _StreamState, t: float, scan: LaserScan | None = None,
                observations: Observations | None = None) -> list[Reading]:
        """A scan and its observations (the same stamp) as one lidar reading, once both
        have come."""
        scans, seen = state.waiting_scans, state.waiting_observations
        if scan is not None:
            if t in seen:
                return [self._lidar(scan, seen.pop(t))]
            scans[t] = scan
        elif observations is not None:
            if t in scans:
                return [self._lidar(scans.pop(t), observations)]
            seen[t] = observations
        if len(scans) + len(seen) > 100:  # one side stopped coming: it never will
            raise _MessageError(self.topics.observations, f"no observations in the bag for the "
                           f"scans stamped from {min([*scans, *seen]):.9g} s (or none of its "
                           "scans for them); replay with --detect to find the poles in the scans")
        return []

    # one message each --------------------------------------------------------------------

    def _stamp(self, message: Any, topic: str) -> float:
        stamp = message.header.stamp
        return self._tick(stamp.sec + stamp.nanosec * 1e-9, topic)

    def _tick(self, t: float, topic: str = "") -> float:
        """``t`` [s], or the control tick it falls on: that tick's time as a run has it."""
        if not math.isfinite(t):
            raise _MessageError(topic, f"a stamp is not finite ({t})")
        k = round(t / self.dt)
        return k * self.dt if abs(t - k * self.dt) <= TICK_TOLERANCE_S else t

    def _planar(self, pose: Any, topic: str) -> Array:
        """A geometry_msgs/Pose as x, y, heading, the heading from its quaternion."""
        p, q = pose.position, pose.orientation
        values = np.array([p.x, p.y, q.x, q.y, q.z, q.w], dtype=float)
        if not np.isfinite(values).all() or max(abs(p.x), abs(p.y)) > MAX_COORDINATE_M:
            raise _MessageError(topic, f"a pose is not finite or is out of all reason "
                           f"({p.x:.6g}, {p.y:.6g} m)")
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        return np.array([p.x, p.y, yaw])

    def _encoders(self, kind: str, message: Any, state: _StreamState) -> Reading:
        """The wheel distances since the last encoder message (none at the first), and
        the joints' angles as counted."""
        topic = self.topics.encoders
        t = self._stamp(message, topic)
        if state.encoder_times and t < state.encoder_times[-1]:
            raise _MessageError(topic, f"time goes back at message {state.encoder_messages + 1} "
                           f"({t:.9g} s after {state.encoder_times[-1]:.9g} s)")
        if kind == "nav_msgs/msg/Odometry":
            pose = self._planar(message.pose.pose, topic)
            if state.last_pose is None:
                ds = np.zeros(2)
                angles = np.zeros(2)
            else:
                ds = _wheel_distances(state.last_pose, pose, self.wheel_base)
                angles = state.angles[-1] + ds / self.radii
            state.last_pose = pose
        else:
            names = list(message.name)
            missing = [j for j in self.topics.wheel_joints if j not in names]
            if missing:
                raise _MessageError(
                    topic, f"has no joint named {printable(missing[0], 80)} (it has: "
                    f"{printable(', '.join(names), 200) or 'none'}); name the wheels' joints "
                    "with --wheel-joints LEFT,RIGHT")
            position = np.asarray(message.position, dtype=float)
            if len(position) != len(names):
                raise _MessageError(topic, f"has {len(names)} joint names and {len(position)} "
                               "positions")
            angles = position[[names.index(j) for j in self.topics.wheel_joints]]
            if not np.isfinite(angles).all():
                raise _MessageError(topic, f"a wheel joint's position is not finite "
                                    f"({angles[0]:.6g}, {angles[1]:.6g})")
            ds = (np.zeros(2) if not state.angles else
                  np.array([(angles[0] - state.angles[-1][0]) * self.radii[0],
                            (angles[1] - state.angles[-1][1]) * self.radii[1]]))
        if not np.all(np.abs(ds) <= MAX_STEP_M):
            raise _MessageError(topic, f"a wheel rolled {float(np.max(np.abs(ds))):.6g} m in one "
                           f"reading, at {t:.9g} s: out of all reason")
        state.encoder_messages += 1
        state.encoder_times.append(t)
        state.angles.append(np.asarray(angles, dtype=float))
        return Reading("encoders", t, odometry=ds, raw=np.asarray(angles, dtype=float))

    def _scan(self, message: Any, state: _StreamState) -> LaserScan:
        """A LaserScan as the robot's software has it (:class:`~testbed.models.LaserScan`):
        what did not return (not finite, or outside the range limits) reads range_max."""
        topic = self.topics.scan
        t = self._stamp(message, topic)
        ranges = np.asarray(message.ranges, dtype=float)
        n = len(ranges)
        if not 1 <= n <= MAX_RAYS:
            raise _MessageError(topic, f"a scan has {n} rays; a replay takes 1 to {MAX_RAYS}")
        limits = [message.angle_min, message.angle_increment, message.range_min,
                  message.range_max, message.time_increment]
        if not all(math.isfinite(v) for v in limits) or message.range_max <= 0:
            raise _MessageError(topic, f"a scan's angles or range limits are not finite, or its "
                           f"range_max is not positive ({', '.join(f'{v:.6g}' for v in limits)})")
        lidar = self.scenario.lidar
        range_max = (lidar.max_range if math.isclose(message.range_max, lidar.max_range,
                                                     rel_tol=1e-6) else float(message.range_max))
        # compared as sent: a float32 range at the float32 range_max returned
        returned = (np.isfinite(ranges) & (ranges >= message.range_min)
                    & (ranges <= message.range_max))
        ranges = np.where(returned, ranges, range_max)
        ours = self.angles
        if n == lidar.rays and abs(message.angle_min - ours[0]) < 1e-6 and abs(
                message.angle_max - ours[-1]) < 1e-6:
            angles = ours  # the scenario's lidar: its angles as the run has them
        else:
            angles = message.angle_min + message.angle_increment * np.arange(n)
        if message.time_increment > 0 and n > 1 and len(state.angles) > 1:
            took = message.time_increment * (n - 1)  # [s] first ray to last
            if math.isclose(took, lidar.scan_time, rel_tol=1e-5):
                took = lidar.scan_time  # the scenario's lidar: its rays' times as a run's
            ray_times = t + took * np.linspace(0.0, 1.0, n)
            times = np.array(state.encoder_times, dtype=float)
            wheels = np.array(state.angles)
            keep = (times >= t - 1e-9) & (times <= ray_times[-1] + self.dt)
            poses = (scan_ray_poses(ray_times, times[keep], wheels[keep], (
                self.radii[0], self.radii[1], self.wheel_base), self.mount)
                if np.count_nonzero(keep) > 1 else np.tile(self.mount, (n, 1)))
        else:
            poses = np.tile(self.mount, (n, 1))
        return LaserScan(t, angles, ranges, returned, range_max, poses)

    def _observations(self, message: Any) -> Observations:
        """The /observations point cloud a run's bag carries: id, range, bearing per point."""
        topic = self.topics.observations
        count = int(message.width) * int(message.height)
        if not 0 <= count <= MAX_OBSERVATIONS:
            raise _MessageError(topic, f"a cloud has {count} points; a replay takes at most "
                           f"{MAX_OBSERVATIONS}")
        kinds = {datatype: kind[1:] for kind, datatype in POINT_DATATYPES.items()}
        fields = {f.name: (int(f.offset), kinds.get(int(f.datatype))) for f in message.fields}
        wanted = (("id", "i4", 4), ("range", "f8", 8), ("bearing", "f8", 8))
        for name, kind, _ in wanted:
            if fields.get(name, (0, None))[1] != kind:
                raise _MessageError(topic, f"its points have no field {name} of type {kind}")
        step = int(message.point_step)
        data = np.asarray(message.data, dtype=np.uint8)
        if step <= 0 or len(data) != count * step or any(
                not 0 <= fields[name][0] <= step - size for name, _, size in wanted):
            raise _MessageError(topic, f"its data ({len(data)} bytes) is not {count} points of "
                                f"{step} bytes with the fields in them")
        order = ">" if message.is_bigendian else "<"
        spec: Any = {"names": [name for name, _, _ in wanted],
                     "formats": [order + kind for _, kind, _ in wanted],
                     "offsets": [fields[name][0] for name, _, _ in wanted], "itemsize": step}
        layout = np.dtype(spec)
        points = np.frombuffer(data.tobytes(), dtype=layout, count=count)
        ranges = points["range"].astype(np.float64)
        bearings = points["bearing"].astype(np.float64)
        if not (np.isfinite(ranges).all() and np.isfinite(bearings).all()) or np.any(
                np.abs(ranges) > MAX_COORDINATE_M):
            raise _MessageError(topic, "an observation's range or bearing is not finite or is out "
                           "of all reason")
        ids = points["id"].astype(np.int64)
        if self.scenario.lidar.detector == "oracle" and np.any(ids == UNIDENTIFIED):
            raise _MessageError(topic, f"its observations name no pole ({UNIDENTIFIED}), and "
                                f"{self.scenario.path}'s estimators pair them by the names an "
                                'oracle gives (lidar.detector = "oracle"): replay with a '
                                'scenario whose lidar.detector is "scan"')
        return Observations(ids, ranges, bearings)

    def _detected(self, scan: LaserScan) -> Observations:
        """The scan detector's observations of a scan (:mod:`testbed.sensors.detection`)."""
        found = detection.detect_poles(scan.angles, scan.ranges, scan.returned, self.detector,
                                       scan.range_max)
        ranges, bearings = lidar_to_base(self.lidar_offset, found.ranges, found.bearings)
        return Observations(np.full(len(found), UNIDENTIFIED, dtype=np.int64), ranges, bearings)

    def _lidar(self, scan: LaserScan, observed: Observations) -> Reading:
        """The lidar's reading of a scan: its observations as a range-bearing measurement of
        the landmarks they name, less the bias a calibration measured, as a run makes it."""
        measurement = landmark_measurement(observed, self.positions, self.bias, self.R, scan.t)
        return Reading("lidar", scan.t, measurement=measurement,
                       raw=ScanRecord(scan.t, self._world_scan(scan), observed,
                                      truth_known=False), scan=scan)

    def _world_scan(self, scan: LaserScan) -> Scan:
        """The scan's rays placed in the world from the true pose at its stamp, for the
        recording (nothing on the robot's side reads it)."""
        n = len(scan.angles)
        truth = np.array([np.interp(scan.t, self.truth_times, self.truth[:, i])
                          for i in range(2)])
        heading = float(np.interp(scan.t, self.truth_times, self._truth_heading))
        c, s = math.cos(heading), math.sin(heading)
        x = truth[0] + c * scan.poses[:, 0] - s * scan.poses[:, 1]
        y = truth[1] + s * scan.poses[:, 0] + c * scan.poses[:, 1]
        z = np.full(n, self.lidar_offset[2])
        return Scan(np.column_stack([x, y, z]), wrap_angle(heading + scan.poses[:, 2]),
                    scan.angles, scan.ranges, scan.returned, np.full(n, -1, dtype=np.int64))


@dataclass
class _StreamState:
    """What reading a bag's stream carries from message to message."""

    encoder_messages: int = 0
    last_pose: Array | None = None  # the last Odometry pose
    # scans and observations by stamp, each waiting for the other
    waiting_scans: dict[float, LaserScan] = field(default_factory=dict)
    waiting_observations: dict[float, Observations] = field(default_factory=dict)
    # the recent encoder readings' times [s], and the wheel joints' angles [rad] at each
    encoder_times: deque[float] = field(default_factory=lambda: deque(maxlen=RECENT))
    angles: deque[Array] = field(default_factory=lambda: deque(maxlen=RECENT))


RECENT = 256  # encoder readings kept for placing a scan's rays (5 s at 50 Hz)


def _ordered(group: list[Reading]) -> list[Reading]:
    """A tick's readings in the order a run reads its sensors: the encoders, then the lidar."""
    return sorted(group, key=lambda r: r.odometry is None)


def _wheel_distances(before: Array, after: Array, wheel_base: float) -> Array:
    """The left and right wheel distances [m] of a differential drive going from the pose
    ``before`` to ``after`` on an arc: the distance along it and the turn."""
    turn = float(wrap_angle(after[2] - before[2]))
    dx, dy = after[0] - before[0], after[1] - before[1]
    c, s = math.cos(before[2]), math.sin(before[2])
    along, across = c * dx + s * dy, -s * dx + c * dy
    chord = math.hypot(along, across)
    distance = math.copysign(chord, along) if abs(turn) < 1e-9 else math.copysign(
        chord * (turn / 2) / math.sin(turn / 2), along)
    return np.array([distance - turn * wheel_base / 2, distance + turn * wheel_base / 2])
