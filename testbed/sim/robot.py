"""The differential-drive robot in PyBullet: wheel motors, wheel joints and the true pose (the
encoders that read the wheel joints are :mod:`testbed.sensors.encoders`).

The robot's geometry (wheel radius, wheel base, lidar mount) is read back from PyBullet after
loading the URDF, so the URDF is the one place it is written down. Each run drives a copy of it
with that run's deviations built in (:mod:`testbed.sim.variation`): :attr:`Robot.nominal` is the
drawing, which the estimators, the controller and the encoders' software use;
:attr:`Robot.actual` is the robot PyBullet drives.

The motors: each wheel's speed follows the commanded one through a first-order lag
(``robot.motor_time_constant_s``), within the torque a DC gearmotor gives at that speed,
falling along a straight line from ``stall_torque_nm`` at rest to nothing at
``no_load_speed_rpm``. PyBullet's velocity motor tracks the lagged set speed each physics step
with that torque limit; the lag is integrated exactly, so it does not depend on the time
step.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from testbed.config.types import NOMINAL_ROBOT, RobotConfig, RobotDeviation, World
from testbed.core.errors import TestbedError
from testbed.core.geometry import yaw_from_quaternion
from testbed.sim.physics import pybullet, quiet_output
from testbed.sim.variation import varied_urdf

LEFT_WHEEL = "left_wheel_joint"
RIGHT_WHEEL = "right_wheel_joint"
LIDAR = "lidar_joint"
CASTERS = ("front_caster_joint", "rear_caster_joint")
ROBOT_COLLISION_GROUP = 4  # the robot's links; the lidar's rays skip this group
RAYS_SKIP_ROBOT = 0xFFFF ^ ROBOT_COLLISION_GROUP  # collision filter mask of the lidar's rays


@dataclass(frozen=True)
class RobotGeometry:
    """What PyBullet reports of the loaded robot."""

    wheel_radius: float  # [m] mean radius of the wheels' collision spheres
    wheel_radii: tuple[float, float]  # [m] left, right
    wheel_base: float  # [m] distance between the two wheel joint frames
    lidar_offset: tuple[float, float, float]  # [m] lidar frame in the base frame
    radius: float  # [m] radius of the smallest disc about the base origin covering the robot
    mass: float  # [kg] of every link together
    com_offset: tuple[float, float]  # [m] the chassis' centre of mass in the base frame, x, y


def tilt_angle(up: float) -> float:
    """Angle [rad] between a body's up axis and the world's, from the z component ``up`` of
    the body's up axis (the cosine of that angle)."""
    return math.acos(min(max(up, -1.0), 1.0))


def planar_pose(position: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """``[x, y, theta]`` of a 3-D pose from :meth:`Robot.pose_3d`."""
    return np.array([position[0], position[1], yaw_from_quaternion(orientation)])


class Robot:
    """One robot on one PyBullet client; it owns its motors and its encoders."""

    def __init__(self, client: int, config: RobotConfig, world: World,
                 start: tuple[float, float, float], time_step: float,
                 deviation: RobotDeviation = NOMINAL_ROBOT) -> None:
        p = pybullet()
        self.client = client
        self.config = config
        self.world = world
        self.deviation = deviation
        joints = self._load(config.urdf)
        self.nominal = self._measure_geometry(joints)
        if not deviation.nominal:  # the nominal robot measured, now build this run's one
            p.removeBody(self.body, physicsClientId=client)
            try:
                text = varied_urdf(config.urdf, deviation, (LEFT_WHEEL, RIGHT_WHEEL))
            except (ValueError, OSError, SyntaxError) as err:
                raise TestbedError(f"{config.urdf}: cannot vary this robot: {err}") from None
            with tempfile.TemporaryDirectory(prefix="testbed-robot-") as folder:
                copy = Path(folder) / config.urdf.name
                copy.write_text(text, encoding="utf-8")
                joints = self._load(copy)
        self.actual = self._measure_geometry(joints)
        # The base's reported position is its centre of mass; the pose we mean is the base frame.
        self._com_offset = tuple(p.getDynamicsInfo(self.body, -1, physicsClientId=client)[3])
        self.place(start)
        self._set_dynamics(joints)
        self._wheel_friction = [math.nan, math.nan]
        self.update_floor_friction()
        lag = config.motor_time_constant
        self._lag_share = 1.0 if lag == 0 else -math.expm1(-time_step / lag)
        self._wheel_list = list(self.wheels)
        self._target = [0.0, 0.0]  # [rad/s] commanded wheel speeds, motor gains applied
        self._set_speed = [0.0, 0.0]  # [rad/s] the lagged set speeds the motors track
        self.stalled = (False, False)  # a motor that gives no torque (a wheel_stall fault)
        self.drive_motors()

    def _load(self, urdf: Path) -> dict[str, int]:
        """Load ``urdf`` far from everything as :attr:`body` (with its wheels and lidar link);
        returns its joints by name."""
        p = pybullet()
        c = self.client
        try:
            with quiet_output():  # PyBullet prints its URDF parser's complaints itself
                body = p.loadURDF(str(urdf), [0, 0, 10.0], physicsClientId=c)
        except p.error:
            raise TestbedError(f"{self.config.urdf}: PyBullet cannot load this URDF") from None
        joints = {p.getJointInfo(body, j, physicsClientId=c)[1].decode(): j
                  for j in range(p.getNumJoints(body, physicsClientId=c))}
        missing = [n for n in (LEFT_WHEEL, RIGHT_WHEEL, LIDAR, *CASTERS) if n not in joints]
        if missing:
            raise TestbedError(f"{self.config.urdf}: the robot needs the joints "
                               f"{', '.join(missing)}")
        self.body = body
        self.wheels = (joints[LEFT_WHEEL], joints[RIGHT_WHEEL])
        self.lidar_link = joints[LIDAR]
        return joints

    def place(self, pose: tuple[float, float, float]) -> None:
        """Put the robot at rest on the floor with its base frame at ``pose`` [m, m, rad]."""
        p = pybullet()
        # PyBullet places the base's centre of mass; put the base frame on the pose.
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy, oz = self._com_offset
        p.resetBasePositionAndOrientation(
            self.body, [pose[0] + c * ox - s * oy, pose[1] + s * ox + c * oy,
                        self.actual.wheel_radius + oz],
            p.getQuaternionFromEuler([0, 0, pose[2]]), physicsClientId=self.client)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def _measure_geometry(self, joints: dict[str, int]) -> RobotGeometry:
        p = pybullet()
        c = self.client
        base_pos, base_orn = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        inv_pos, inv_orn = p.invertTransform(base_pos, base_orn)
        com = p.getDynamicsInfo(self.body, -1, physicsClientId=c)[3]

        def in_base(link: int) -> np.ndarray:
            world_pos = p.getLinkState(self.body, link, computeForwardKinematics=True,
                                       physicsClientId=c)[4]
            local, _ = p.multiplyTransforms(inv_pos, inv_orn, world_pos, [0, 0, 0, 1])
            return np.array(local) + np.array(com)  # base COM frame -> base link frame

        left, right = in_base(self.wheels[0]), in_base(self.wheels[1])
        radii = []
        for wheel in self.wheels:
            shape = p.getCollisionShapeData(self.body, wheel, physicsClientId=c)[0]
            if shape[2] != p.GEOM_SPHERE:
                raise TestbedError(f"{self.config.urdf}: wheel collision shapes must be spheres")
            radii.append(float(shape[3][0]))
        aabb_extent = 0.0
        mass = 0.0
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            mass += float(p.getDynamicsInfo(self.body, link, physicsClientId=c)[0])
            lo, hi = p.getAABB(self.body, link, physicsClientId=c)
            for corner in (lo, hi, (lo[0], hi[1], 0), (hi[0], lo[1], 0)):
                local, _ = p.multiplyTransforms(inv_pos, inv_orn, corner, [0, 0, 0, 1])
                aabb_extent = max(aabb_extent, math.hypot(local[0] + com[0], local[1] + com[1]))
        lidar = in_base(self.lidar_link)
        return RobotGeometry(wheel_radius=(radii[0] + radii[1]) / 2,
                             wheel_radii=(radii[0], radii[1]),
                             wheel_base=float(np.linalg.norm(left - right)),
                             lidar_offset=(float(lidar[0]), float(lidar[1]), float(lidar[2])),
                             radius=aabb_extent, mass=mass,
                             com_offset=(float(com[0]), float(com[1])))

    def _set_dynamics(self, joints: dict[str, int]) -> None:
        """The contact settings the model needs. ``maxJointVelocity`` has a call of its own:
        given it, PyBullet ignores every other argument of the same call."""
        p = pybullet()
        c = self.client
        for link in self.wheels:
            p.changeDynamics(self.body, link, spinningFriction=0.0, rollingFriction=0.0,
                             restitution=0.0, physicsClientId=c)
            p.changeDynamics(self.body, link, maxJointVelocity=1000.0, physicsClientId=c)
        for name in CASTERS:  # ball casters roll freely in every direction
            p.changeDynamics(self.body, joints[name], lateralFriction=0.0,
                             spinningFriction=0.0, rollingFriction=0.0, restitution=0.0,
                             physicsClientId=c)
        p.changeDynamics(self.body, -1, lateralFriction=0.3, restitution=0.0,
                         physicsClientId=c)
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            p.setCollisionFilterGroupMask(self.body, link, ROBOT_COLLISION_GROUP, 0xFFFF,
                                          physicsClientId=c)

    def update_floor_friction(self) -> None:
        """Give each tyre the friction of the floor beneath it (the floor plane's is 1.0)."""
        if not self.world.zones and not math.isnan(self._wheel_friction[0]):
            return
        p = pybullet()
        states = p.getLinkStates(self.body, list(self.wheels), physicsClientId=self.client)
        for i, (link, state) in enumerate(zip(self.wheels, states, strict=True)):
            mu = (self.config.wheel_friction * self.deviation.tyre_friction[i]
                  * self.world.friction_at(state[0][0], state[0][1]))
            if mu != self._wheel_friction[i]:
                p.changeDynamics(self.body, link, lateralFriction=mu, physicsClientId=self.client)
                self._wheel_friction[i] = mu

    def command(self, v_left: float, v_right: float) -> tuple[float, float]:
        """Set the wheels' rim speeds [m/s] (clipped to ``max_wheel_speed_m_s``), as the motor
        controller knows the wheels (nominal radius); each motor turns its wheel at its own
        gain times that. Returns the speeds commanded after clipping."""
        limit = self.config.max_wheel_speed
        v = (min(max(float(v_left), -limit), limit), min(max(float(v_right), -limit), limit))
        radius, gain = self.nominal.wheel_radius, self.deviation.motor_gain
        self._target = [v[0] / radius * gain[0], v[1] / radius * gain[1]]
        return v

    def drive_motors(self) -> None:
        """One physics step of the motors: the set speeds move towards the commanded ones by
        the first-order lag, never beyond the no-load speed, and each motor may give the
        torque of its torque-speed line at the wheel's speed now. Plain floats: this runs at
        every physics step."""
        p = pybullet()
        stall, no_load, share = self.config.stall_torque, self.config.no_load_speed, \
            self._lag_share
        (target_l, target_r), (set_l, set_r) = self._target, self._set_speed
        set_l = min(max(set_l + share * (target_l - set_l), -no_load), no_load)
        set_r = min(max(set_r + share * (target_r - set_r), -no_load), no_load)
        self._set_speed = [set_l, set_r]
        left, right = p.getJointStates(self.body, self._wheel_list, physicsClientId=self.client)
        forces = [stall * min(max(1.0 - abs(left[1]) / no_load, 0.0), 1.0),
                  stall * min(max(1.0 - abs(right[1]) / no_load, 0.0), 1.0)]
        if self.stalled[0] or self.stalled[1]:  # a stalled motor: its wheel rolls freely
            forces = [0.0 if stalled else force
                      for stalled, force in zip(self.stalled, forces, strict=True)]
        p.setJointMotorControlArray(self.body, self._wheel_list, p.VELOCITY_CONTROL,
                                    targetVelocities=self._set_speed, forces=forces,
                                    physicsClientId=self.client)

    def wheel_angles(self) -> np.ndarray:
        """The two wheel joint angles [rad], as PyBullet reports them."""
        p = pybullet()
        left, right = p.getJointStates(self.body, self._wheel_list, physicsClientId=self.client)
        return np.array([left[0], right[0]])

    def wheel_speeds(self) -> np.ndarray:
        """True rim speeds [m/s] of the two wheels (actual radii)."""
        p = pybullet()
        left, right = p.getJointStates(self.body, self._wheel_list, physicsClientId=self.client)
        radius_l, radius_r = self.actual.wheel_radii
        return np.array([left[1] * radius_l, right[1] * radius_r])

    def pose(self) -> np.ndarray:
        """True pose ``[x, y, theta]`` of the base frame (the axle centre) [m, m, rad]."""
        return planar_pose(*self.pose_3d())

    def base_state(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float],
                                  float]:
        """The base frame's true position [m] and orientation quaternion (x, y, z, w), and the
        cosine of the robot's tilt (the z component of its up axis), in plain floats: the
        monitor reads them every control tick."""
        p = pybullet()
        position, orientation = p.getBasePositionAndOrientation(self.body,
                                                                physicsClientId=self.client)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = p.getMatrixFromQuaternion(orientation)
        ox, oy, oz = self._com_offset
        x, y, z = position
        return ((x - (r00 * ox + r01 * oy + r02 * oz), y - (r10 * ox + r11 * oy + r12 * oz),
                 z - (r20 * ox + r21 * oy + r22 * oz)), orientation, r22)

    def pose_3d(self) -> tuple[np.ndarray, np.ndarray]:
        """True base-frame position (3,) [m] and orientation quaternion (x, y, z, w)."""
        position, orientation, _ = self.base_state()
        return np.array(position), np.array(orientation)

    def tilt(self) -> float:
        """Angle [rad] between the robot's up axis and the world's."""
        return tilt_angle(self.base_state()[2])

    def set_down(self, x: float, y: float, heading: float) -> None:
        """Lift the robot and set it down level with its base frame (the axle centre) at
        ``x, y`` [m] facing ``heading`` [rad], at rest; the wheel joints keep their angles."""
        p = pybullet()
        position, _ = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        c, s = math.cos(heading), math.sin(heading)
        ox, oy, _ = self._com_offset
        centre = (x + c * ox - s * oy, y + s * ox + c * oy, position[2])
        p.resetBasePositionAndOrientation(self.body, centre,
                                          p.getQuaternionFromEuler([0.0, 0.0, heading]),
                                          physicsClientId=self.client)
        p.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                            physicsClientId=self.client)

    def touching(self, bodies: frozenset[int]) -> bool:
        """Whether any part of the robot touches any of ``bodies``."""
        p = pybullet()
        contacts = p.getContactPoints(bodyA=self.body, physicsClientId=self.client)
        return any(contact[2] in bodies for contact in contacts)
