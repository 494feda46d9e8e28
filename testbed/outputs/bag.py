"""A run as a ROS 2 bag: rosbag2 with MCAP storage, which ``ros2 bag play``, Foxglove, evo and
Rerun read, written with ``rosbags`` (the optional extra ``ros``), no ROS installation needed.

Frames follow REP 105: ``map -> odom -> base_link`` from the in-loop estimator (``odom ->
base_link`` is the wheel odometry, ``map -> odom`` what the estimator adds to it), the true
pose as ``map -> base_link_truth``, and the robot's own frames from its URDF: ``lidar_link``
(static) and the two wheels, turned by the angles their encoders count. Axes and units follow
REP 103. Stamps are the simulation's time from 0, which ``/clock`` carries for
``use_sim_time``. Every topic, its message type and what it holds are in :data:`TOPICS`, from
which the docs' page "ROS 2 bag topics" is generated; how to use the bag is the guide "Use it
with ROS 2" (``docs/guides/ros2.md``).
"""

from __future__ import annotations

import heapq
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from testbed.config.registry import DEAD_RECKONING
from testbed.core.errors import TestbedError
from testbed.loop.trace import RunResult
from testbed.models import UNIDENTIFIED, wrap_angle
from testbed.sim.robot import LEFT_WHEEL, LIDAR, RIGHT_WHEEL
from testbed.worlds.grid import world_grid

Array = NDArray[np.float64]
BAG_VERSION: Literal[8] = 8  # rosbag2's metadata version: Humble reads it, Jazzy too
LATCHED = ("/tf_static", "/map")  # offered transient local, depth 1, as ROS latches them
DEPTH = 10  # the queue every other topic offers (reliable, volatile)

# topic -> (message type, what it holds), in the order the guide lists them
TOPICS: dict[str, tuple[str, str]] = {
    "/clock": ("rosgraph_msgs/msg/Clock", "the simulation's time, each control tick"),
    "/tf": ("tf2_msgs/msg/TFMessage", "map -> odom -> base_link (the in-loop estimator), map -> "
            "base_link_truth, base_link -> each wheel, each control tick"),
    "/tf_static": ("tf2_msgs/msg/TFMessage", "base_link -> lidar_link, latched"),
    "/odom": ("nav_msgs/msg/Odometry", "the wheel odometry in odom, its covariance, and the speed "
              "the encoders measured, each control tick"),
    "/joint_states": ("sensor_msgs/msg/JointState", "the wheel joints' angles as the encoders "
                      "count them, and their speeds, each control tick"),
    "/scan": ("sensor_msgs/msg/LaserScan", "the rays as measured (inf where nothing returned), "
              "stamped with the scan's first ray, logged when the estimators got it"),
    "/landmarks": ("visualization_msgs/msg/MarkerArray", "the landmark observations the "
                   "estimators got from each scan, as cylinders in base_link, ns their id"),
    "/observations": ("sensor_msgs/msg/PointCloud2", "the same observations, exactly: per "
                      "point x, y, z (float32, base_link, for display), id (int32, -1: named "
                      "by none), range [m] and bearing [rad] (float64) from base_link"),
    "/map": ("nav_msgs/msg/OccupancyGrid", "the map the estimators weigh scans against (the "
             "world rasterised, or the ROS map it came from), latched"),
    "/plan": ("nav_msgs/msg/Path", "the first plan and each replan, in map"),
    "/cmd_vel": ("geometry_msgs/msg/Twist", "the speed and turn rate commanded, each tick"),
    "/estimates/NAME": ("geometry_msgs/msg/PoseWithCovarianceStamped", "each estimator's pose "
                        "and covariance in map, each control tick"),
    "/truth": ("geometry_msgs/msg/PoseStamped", "the true pose in map, each control tick"),
}


def ros_available() -> bool:
    """Whether the optional ``rosbags`` package is installed."""
    try:
        import rosbags  # noqa: F401
    except ImportError:
        return False
    return True


def check_bag_target(target: Path) -> None:
    """Refuse, before a run, a bag folder that is there already (a bag is never overwritten)
    or a missing ``rosbags``: one line each."""
    if not ros_available():
        raise TestbedError("--bag: writing ROS 2 bags needs the rosbags package: "
                           "pip install 'testbed[ros]'")
    if os.path.lexists(target):
        raise TestbedError(f"--bag {target}: is there already; name a folder that is not "
                           "(a bag is never written over)")
    parent = target.absolute().parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise TestbedError(f"--bag {target}: cannot make it: {parent} is not a folder this "
                           "user can write in")


def write_bag(result: RunResult, target: Path) -> None:
    """Write the run as a rosbag2 folder ``target`` (MCAP storage, metadata version 8). It is
    written under its own name in a new hidden folder beside ``target`` and moved into place
    when whole, so a failure leaves nothing at ``target``, and nothing there before is
    touched."""
    check_bag_target(target)
    beside = Path(tempfile.mkdtemp(prefix=".bag-part-", dir=target.absolute().parent))
    try:
        _write(result, beside / target.name)
        os.rename(beside / target.name, target)
    finally:
        shutil.rmtree(beside, ignore_errors=True)


def _ns(t: float) -> int:
    return round(t * 1e9)


def delivery_time(began: float, scan_time: float, latency: float, control_hz: float) -> float:
    """The control tick [s] at which a scan begun at ``began`` reached the estimators, as the
    lidar delivers it: the first tick at which its last ray is in (``scan_time`` after it
    began) and at or after ``began + latency``."""
    finished = math.ceil((began + scan_time - 1e-9) * control_hz)
    due = math.ceil((began + latency - 1e-9) * control_hz)
    return max(finished, due) * (1.0 / control_hz)


CUSTOM_KEYS = ("testbed.scenario", "testbed.seed", "testbed.in_loop")


def bag_facts(result: RunResult) -> dict[str, str]:
    """What the bag's metadata (``custom_data``) says of the run it holds, for a replay: the
    scenario's name, the seed and the estimator in the loop."""
    return dict(zip(CUSTOM_KEYS, (result.scenario.name, str(result.seed),
                                  result.summary.estimator_in_loop), strict=True))


def _urdf_origins(urdf: Path) -> dict[str, tuple[float, float, float]]:
    """Each joint's origin (x, y, z) [m] in its parent's frame, from the URDF."""
    origins = {}
    for joint in ET.parse(urdf).getroot().iter("joint"):
        origin = joint.find("origin")
        xyz = (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
        origins[joint.get("name", "")] = (float(xyz[0]), float(xyz[1]), float(xyz[2]))
    return origins


def _relative(outer: Array, inner: Array) -> Array:
    """The planar pose (k, 3) that composed after ``inner`` gives ``outer``: outer * inner^-1."""
    dtheta = outer[:, 2] - inner[:, 2]
    c, s = np.cos(dtheta), np.sin(dtheta)
    x = outer[:, 0] - (c * inner[:, 0] - s * inner[:, 1])
    y = outer[:, 1] - (s * inner[:, 0] + c * inner[:, 1])
    return np.stack([x, y, wrap_angle(dtheta)], axis=1)


def _covariance_6(planar: Array) -> Array:
    """A (3, 3) x, y, heading covariance as ROS's (36,) over x, y, z, roll, pitch, yaw."""
    full = np.zeros((6, 6))
    index = [0, 1, 5]
    full[np.ix_(index, index)] = planar
    return full.ravel()


def _write(result: RunResult, folder: Path) -> None:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    m = store.types

    def qos(latched: bool) -> Qos:
        never = QosTime(0, 0)
        return Qos(QosHistory.KEEP_LAST, 1 if latched else DEPTH, QosReliability.RELIABLE,
                   QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
                   never, never, QosLiveliness.AUTOMATIC, never, False)

    def stamp(t: float) -> Any:
        ns = _ns(t)
        return m["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(t: float, frame: str) -> Any:
        return m["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)

    def vector(x: float, y: float, z: float) -> Any:
        return m["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def yaw(theta: float) -> Any:
        return m["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2),
                                                  w=math.cos(theta / 2))

    def pose(x: float, y: float, theta: float, z: float = 0.0) -> Any:
        return m["geometry_msgs/msg/Pose"](
            position=m["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=yaw(float(theta)))

    def transform(t: float, parent: str, child: str, x: float, y: float, z: float,
                  rotation: Any) -> Any:
        return m["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=m["geometry_msgs/msg/Transform"](translation=vector(x, y, z),
                                                        rotation=rotation))

    def twist(left: float, right: float) -> Any:
        """The body's speed and turn rate from the wheels' rim speeds [m/s]."""
        return m["geometry_msgs/msg/Twist"](linear=vector((left + right) / 2, 0.0, 0.0),
                                            angular=vector(0.0, 0.0, (right - left) / wheel_base))

    def about_y(angle: float) -> Any:
        return m["geometry_msgs/msg/Quaternion"](x=0.0, y=math.sin(angle / 2), z=0.0,
                                                  w=math.cos(angle / 2))

    times = result.times
    nominal = result.summary.robot.nominal
    wheel_base = nominal.wheel_base_m
    body = result.estimates[result.summary.estimator_in_loop]
    odom = result.estimates.get(DEAD_RECKONING, np.zeros_like(body))  # none: odom is map
    odom_covariance = result.covariances.get(DEAD_RECKONING, np.zeros((len(times), 3, 3)))
    map_to_odom = _relative(body, odom)
    # [rad] each wheel joint's angle as its encoder counts it (the difference of two is what
    # the estimators were given, times the radius)
    counted = np.array([r.raw for r in result.readings.get("encoders", [])],
                       dtype=np.float64).reshape(-1, 2)
    steps = np.diff(np.concatenate([[0.0], times]))
    steps[0] = steps[1] if len(steps) > 1 else 1.0
    speeds = result.encoders / steps[:, None]  # [m/s] each wheel, over the tick before
    turning = np.diff(counted, axis=0, prepend=counted[:1]) / steps[:, None]  # [rad/s]
    origins = _urdf_origins(result.scenario.robot.urdf)
    lidar_origin = origins.get(LIDAR, (0.0, 0.0, 0.0))
    truth_3d = result.truth_3d

    def once() -> Iterator[tuple[int, str, Any]]:
        yield 0, "/tf_static", m["tf2_msgs/msg/TFMessage"](transforms=[
            transform(0.0, "base_link", "lidar_link", *lidar_origin, yaw(0.0))])
        grid = world_grid(result.scenario.world, result.scenario.estimators.map_resolution)
        height, width = grid.cells.shape  # row 0 at the bottom, as ROS has it
        yield 0, "/map", m["nav_msgs/msg/OccupancyGrid"](
            header=header(0.0, "map"),
            info=m["nav_msgs/msg/MapMetaData"](map_load_time=stamp(0.0),
                                               resolution=grid.resolution, width=width,
                                               height=height, origin=pose(*grid.origin, 0.0)),
            data=np.ascontiguousarray(grid.cells, dtype=np.int8).ravel())

    def plans() -> Iterator[tuple[int, str, Any]]:
        for record in result.plans:
            yield _ns(record.t), "/plan", m["nav_msgs/msg/Path"](
                header=header(record.t, "map"),
                poses=[m["geometry_msgs/msg/PoseStamped"](header=header(record.t, "map"),
                                                          pose=pose(x, y, 0.0))
                       for x, y in record.plan.path])

    def ticks() -> Iterator[tuple[int, str, Any]]:
        for k, tick in enumerate(times):
            t, ns = float(tick), _ns(float(tick))
            yield ns, "/clock", m["rosgraph_msgs/msg/Clock"](clock=stamp(t))
            angles = counted[k]
            frames = [transform(t, "odom", "base_link", odom[k, 0], odom[k, 1], 0.0,
                                yaw(odom[k, 2])),
                      transform(t, "map", "odom", map_to_odom[k, 0], map_to_odom[k, 1], 0.0,
                                yaw(map_to_odom[k, 2])),
                      transform(t, "map", "base_link_truth", truth_3d[k, 0], truth_3d[k, 1],
                                truth_3d[k, 2], m["geometry_msgs/msg/Quaternion"](
                                    x=float(truth_3d[k, 3]), y=float(truth_3d[k, 4]),
                                    z=float(truth_3d[k, 5]), w=float(truth_3d[k, 6])))]
            for joint, angle in zip((LEFT_WHEEL, RIGHT_WHEEL), angles, strict=True):
                x, y, z = origins.get(joint, (0.0, 0.0, 0.0))
                frames.append(transform(t, "base_link", joint.removesuffix("_joint"), x, y, z,
                                        about_y(float(angle))))
            yield ns, "/tf", m["tf2_msgs/msg/TFMessage"](transforms=frames)
            yield ns, "/odom", m["nav_msgs/msg/Odometry"](
                header=header(t, "odom"), child_frame_id="base_link",
                pose=m["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose(*odom[k]), covariance=_covariance_6(odom_covariance[k])),
                twist=m["geometry_msgs/msg/TwistWithCovariance"](twist=twist(*speeds[k]),
                                                                 covariance=np.zeros(36)))
            yield ns, "/joint_states", m["sensor_msgs/msg/JointState"](
                header=header(t, ""), name=[LEFT_WHEEL, RIGHT_WHEEL],
                position=np.asarray(angles, dtype=np.float64),
                velocity=np.asarray(turning[k], dtype=np.float64), effort=np.zeros(0))
            yield ns, "/cmd_vel", twist(*result.wheel_commands[k])
            for name, estimate in result.estimates.items():
                yield ns, f"/estimates/{name}", m["geometry_msgs/msg/PoseWithCovarianceStamped"](
                    header=header(t, "map"),
                    pose=m["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose(*estimate[k]),
                        covariance=_covariance_6(result.covariances[name][k])))
            yield ns, "/truth", m["geometry_msgs/msg/PoseStamped"](
                header=header(t, "map"), pose=pose(*result.truth[k]))

    def scans() -> Iterator[tuple[int, str, Any]]:
        lidar, hz = result.scenario.lidar, result.scenario.rates.control_hz
        for reading in result.readings.get("lidar", []):
            delivered = _ns(delivery_time(reading.t, lidar.scan_time, lidar.latency, hz))
            for topic, message in _lidar_messages(reading, lidar.scan_time, m, header, pose,
                                                  vector):
                yield delivered, topic, message

    # each source comes in time order, and merging them keeps it: a long run's messages are
    # made and written one at a time, never held all at once
    merged = heapq.merge(once(), plans(), ticks(), scans(), key=lambda item: item[0])
    writer = Writer(folder, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    for key, value in bag_facts(result).items():
        writer.set_custom_data(key, value)
    with writer:
        connections: dict[str, Any] = {}
        for ns, topic, message in merged:
            if topic not in connections:
                kind = TOPICS["/estimates/NAME" if topic.startswith("/estimates/") else topic][0]
                connections[topic] = writer.add_connection(
                    topic, kind, typestore=store, offered_qos_profiles=[qos(topic in LATCHED)])
            connection = connections[topic]
            writer.write(connection, ns, store.serialize_cdr(message, connection.msgtype))


def _lidar_messages(reading: Any, scan_time: float, m: dict[str, Any], header: Any, pose: Any,
                    vector: Any) -> Iterator[tuple[str, Any]]:
    """A lidar reading's /scan and /landmarks messages."""
    scan = reading.scan
    if scan is not None and len(scan.angles):
        angles = np.asarray(scan.angles, dtype=float)
        increment = float(np.mean(np.diff(angles))) if len(angles) > 1 else 0.0
        ranges = np.where(scan.returned, scan.ranges, np.inf).astype(np.float32)
        yield "/scan", m["sensor_msgs/msg/LaserScan"](
            header=header(scan.t, "lidar_link"), angle_min=float(angles[0]),
            angle_max=float(angles[-1]), angle_increment=increment,
            time_increment=scan_time / max(len(angles) - 1, 1), scan_time=scan_time,
            range_min=0.0, range_max=float(scan.range_max), ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32))
    measurement = reading.raw
    observations = getattr(measurement, "observations", None)
    if observations is None:
        return
    markers = [_marker(m, header(reading.t, "base_link"), "", 0, 3, pose(0.0, 0.0, 0.0),
                       vector(0.0, 0.0, 0.0))]  # DELETEALL: the last scan's go
    for i, (ident, r, bearing) in enumerate(zip(observations.ids, observations.ranges,
                                                observations.bearings, strict=True)):
        name = "unidentified" if ident == UNIDENTIFIED else f"landmark {int(ident)}"
        markers.append(_marker(m, header(reading.t, "base_link"), name, i,
                               0, pose(r * math.cos(bearing), r * math.sin(bearing), 0.0),
                               vector(0.05, 0.05, 0.2)))
    yield "/landmarks", m["visualization_msgs/msg/MarkerArray"](markers=markers)
    yield "/observations", _observation_cloud(m, header(reading.t, "base_link"), observations)


POINT_DATATYPES = {"<i4": 5, "<f4": 7, "<f8": 8}  # sensor_msgs/PointField's datatype constants
OBSERVATION_FIELDS = (("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("id", "<i4"), ("range", "<f8"),
                      ("bearing", "<f8"))  # one /observations point, packed in this order
OBSERVATION_POINT = np.dtype(list(OBSERVATION_FIELDS))


def _observation_cloud(m: dict[str, Any], head: Any, observations: Any) -> Any:
    """A scan's observations as a sensor_msgs/PointCloud2 of :data:`OBSERVATION_POINT`."""
    points = np.zeros(len(observations.ids), dtype=OBSERVATION_POINT)
    points["range"], points["bearing"] = observations.ranges, observations.bearings
    points["x"] = observations.ranges * np.cos(observations.bearings)
    points["y"] = observations.ranges * np.sin(observations.bearings)
    points["id"] = observations.ids
    fields, offset = [], 0
    for name, kind in OBSERVATION_FIELDS:
        fields.append(m["sensor_msgs/msg/PointField"](name=name, offset=offset,
                                                      datatype=POINT_DATATYPES[kind], count=1))
        offset += np.dtype(kind).itemsize
    return m["sensor_msgs/msg/PointCloud2"](
        header=head, height=1, width=len(points), fields=fields, is_bigendian=False,
        point_step=OBSERVATION_POINT.itemsize, row_step=OBSERVATION_POINT.itemsize * len(points),
        data=np.frombuffer(points.tobytes(), dtype=np.uint8), is_dense=True)


def _marker(m: dict[str, Any], head: Any, ns: str, ident: int, action: int, where: Any,
            scale: Any) -> Any:
    """A cylinder marker (every field of visualization_msgs/Marker, as Humble has them)."""
    nothing = np.zeros(0, dtype=np.uint8)
    return m["visualization_msgs/msg/Marker"](
        header=head, ns=ns, id=ident, type=3, action=action, pose=where, scale=scale,
        color=m["std_msgs/msg/ColorRGBA"](r=0.1, g=0.8, b=0.2, a=1.0),
        lifetime=m["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource="",
        texture=m["sensor_msgs/msg/CompressedImage"](header=head, format="", data=nothing),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=m["visualization_msgs/msg/MeshFile"](filename="", data=nothing),
        mesh_use_embedded_materials=False)
