"""The differential-drive robot in PyBullet: wheel motors, wheel joints and the true pose (the
encoders that read the wheel joints are :mod:`testbed.sensors.encoders`).

The robot's geometry (wheel radius, wheel base, lidar mount) is read back from PyBullet after
loading the URDF, so the URDF is the one place it is written down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.config import RobotConfig, World
from testbed.errors import TestbedError
from testbed.geometry import yaw_from_quaternion
from testbed.physics import pybullet, quiet_output

LEFT_WHEEL = "left_wheel_joint"
RIGHT_WHEEL = "right_wheel_joint"
LIDAR = "lidar_joint"
CASTERS = ("front_caster_joint", "rear_caster_joint")


@dataclass(frozen=True)
class RobotGeometry:
    """What PyBullet reports of the loaded robot."""

    wheel_radius: float  # [m] radius of the wheels' collision spheres
    wheel_base: float  # [m] distance between the two wheel joint frames
    lidar_offset: tuple[float, float, float]  # [m] lidar frame in the base frame
    radius: float  # [m] radius of the smallest disc about the base origin covering the robot


def planar_pose(position: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """``[x, y, theta]`` of a 3-D pose from :meth:`Robot.pose_3d`."""
    return np.array([position[0], position[1], yaw_from_quaternion(orientation)])


class Robot:
    """One robot on one PyBullet client; it owns its motors and its encoders."""

    def __init__(self, client: int, config: RobotConfig, world: World,
                 start: tuple[float, float, float]) -> None:
        p = pybullet()
        self.client = client
        self.config = config
        self.world = world
        # Load far from everything, read the geometry, then place it on the floor at the start.
        try:
            with quiet_output():  # PyBullet prints its URDF parser's complaints itself
                self.body = p.loadURDF(str(config.urdf), [0, 0, 10.0], physicsClientId=client)
        except p.error:
            raise TestbedError(f"{config.urdf}: PyBullet cannot load this URDF") from None
        joints = {p.getJointInfo(self.body, j, physicsClientId=client)[1].decode(): j
                  for j in range(p.getNumJoints(self.body, physicsClientId=client))}
        missing = [n for n in (LEFT_WHEEL, RIGHT_WHEEL, LIDAR, *CASTERS) if n not in joints]
        if missing:
            raise TestbedError(f"{config.urdf}: the robot needs the joints {', '.join(missing)}")
        self.wheels = (joints[LEFT_WHEEL], joints[RIGHT_WHEEL])
        self.lidar_link = joints[LIDAR]
        self.geometry = self._measure_geometry(joints)
        # The base's reported position is its centre of mass; the pose we mean is the base frame.
        self._com_offset = np.array(p.getDynamicsInfo(self.body, -1, physicsClientId=client)[3])
        self.place(start)
        self._set_dynamics(joints)
        self._wheel_friction = [math.nan, math.nan]
        self.update_floor_friction()

    def place(self, pose: tuple[float, float, float]) -> None:
        """Put the robot at rest on the floor with its base frame at ``pose`` [m, m, rad]."""
        p = pybullet()
        # PyBullet places the base's centre of mass; put the base frame on the pose.
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy, oz = self._com_offset
        p.resetBasePositionAndOrientation(
            self.body, [pose[0] + c * ox - s * oy, pose[1] + s * ox + c * oy,
                        self.geometry.wheel_radius + oz],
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
        shape = p.getCollisionShapeData(self.body, self.wheels[0], physicsClientId=c)[0]
        if shape[2] != p.GEOM_SPHERE:
            raise TestbedError(f"{self.config.urdf}: wheel collision shapes must be spheres")
        aabb_extent = 0.0
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            lo, hi = p.getAABB(self.body, link, physicsClientId=c)
            for corner in (lo, hi, (lo[0], hi[1], 0), (hi[0], lo[1], 0)):
                local, _ = p.multiplyTransforms(inv_pos, inv_orn, corner, [0, 0, 0, 1])
                aabb_extent = max(aabb_extent, math.hypot(local[0] + com[0], local[1] + com[1]))
        lidar = in_base(self.lidar_link)
        return RobotGeometry(wheel_radius=float(shape[3][0]),
                             wheel_base=float(np.linalg.norm(left - right)),
                             lidar_offset=(float(lidar[0]), float(lidar[1]), float(lidar[2])),
                             radius=aabb_extent)

    def _set_dynamics(self, joints: dict[str, int]) -> None:
        p = pybullet()
        c = self.client
        for link in self.wheels:
            p.changeDynamics(self.body, link, spinningFriction=0.0, rollingFriction=0.0,
                             restitution=0.0, maxJointVelocity=1000.0, physicsClientId=c)
        for name in CASTERS:  # ball casters roll freely in every direction
            p.changeDynamics(self.body, joints[name], lateralFriction=0.0,
                             spinningFriction=0.0, rollingFriction=0.0, restitution=0.0,
                             physicsClientId=c)
        p.changeDynamics(self.body, -1, lateralFriction=0.3, restitution=0.0,
                         physicsClientId=c)
        p.setJointMotorControlArray(self.body, list(self.wheels), p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0, 0.0], forces=[0.0, 0.0],
                                    physicsClientId=c)

    def update_floor_friction(self) -> None:
        """Give each tyre the friction of the floor beneath it (the floor plane's is 1.0)."""
        if not self.world.zones and not math.isnan(self._wheel_friction[0]):
            return
        p = pybullet()
        states = p.getLinkStates(self.body, list(self.wheels), physicsClientId=self.client)
        for i, (link, state) in enumerate(zip(self.wheels, states, strict=True)):
            mu = self.config.wheel_friction * self.world.friction_at(state[0][0], state[0][1])
            if mu != self._wheel_friction[i]:
                p.changeDynamics(self.body, link, lateralFriction=mu, physicsClientId=self.client)
                self._wheel_friction[i] = mu

    def command(self, v_left: float, v_right: float) -> tuple[float, float]:
        """Drive the wheels at rim speeds [m/s] (clipped to the motors' limit); returns the
        speeds commanded after clipping."""
        p = pybullet()
        limit = self.config.max_wheel_speed
        v = (float(np.clip(v_left, -limit, limit)), float(np.clip(v_right, -limit, limit)))
        r = self.geometry.wheel_radius
        torque = self.config.max_wheel_torque
        p.setJointMotorControlArray(self.body, list(self.wheels), p.VELOCITY_CONTROL,
                                    targetVelocities=[v[0] / r, v[1] / r],
                                    forces=[torque, torque], physicsClientId=self.client)
        return v

    def wheel_angles(self) -> np.ndarray:
        """The two wheel joint angles [rad], as PyBullet reports them."""
        p = pybullet()
        states = p.getJointStates(self.body, list(self.wheels), physicsClientId=self.client)
        return np.array([states[0][0], states[1][0]])

    def wheel_speeds(self) -> np.ndarray:
        """Measured rim speeds [m/s] of the two wheels."""
        p = pybullet()
        states = p.getJointStates(self.body, list(self.wheels), physicsClientId=self.client)
        return np.array([states[0][1], states[1][1]]) * self.geometry.wheel_radius

    def pose(self) -> np.ndarray:
        """True pose ``[x, y, theta]`` of the base frame (the axle centre) [m, m, rad]."""
        return planar_pose(*self.pose_3d())

    def pose_3d(self) -> tuple[np.ndarray, np.ndarray]:
        """True base-frame position (3,) [m] and orientation quaternion (x, y, z, w)."""
        p = pybullet()
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.array(pos) - rot @ self._com_offset, np.array(orn)

    def tilt(self) -> float:
        """Angle [rad] between the robot's up axis and the world's."""
        p = pybullet()
        _, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return float(math.acos(np.clip(rot[2, 2], -1.0, 1.0)))

    def touching(self, bodies: frozenset[int]) -> bool:
        """Whether any part of the robot touches any of ``bodies``."""
        p = pybullet()
        contacts = p.getContactPoints(bodyA=self.body, physicsClientId=self.client)
        return any(contact[2] in bodies for contact in contacts)
