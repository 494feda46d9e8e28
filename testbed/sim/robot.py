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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from testbed.config.types import NOMINAL_ROBOT, RobotConfig, RobotDeviation, World
from testbed.core.errors import TestbedError
from testbed.core.geometry import yaw_from_quaternion
from testbed.sim.physics import pybullet, quiet_output
from testbed.sim.tyre import implicit_tread_forces
from testbed.sim.variation import varied_urdf

LEFT_WHEEL = "left_wheel_joint"
RIGHT_WHEEL = "right_wheel_joint"
LIDAR = "lidar_joint"
CASTERS = ("front_caster_joint", "rear_caster_joint")
CASTER_CREEP_M_S = 0.005  # [m/s] below this a caster's rolling resistance fades to nothing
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
    tread_width: float = 0.0  # [m] the tyres' width: their visual cylinders' length (the
    # collision sphere touches the floor at a point; the tyre model spreads its contact)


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
        axle_inertia = p.getDynamicsInfo(self.body, self.wheels[0], physicsClientId=client)[2][1]
        half = 0.5 * self.actual.mass  # each wheel carries about half the robot
        self._contact_inverse_mass = (1.0 / half + self.actual.wheel_radius ** 2 / axle_inertia,
                                      1.0 / half)
        # The base's reported position is its centre of mass; the pose we mean is the base frame.
        self._com_offset = tuple(p.getDynamicsInfo(self.body, -1, physicsClientId=client)[3])
        self.place(start)
        self._set_dynamics(joints)
        self._wheel_friction = [math.nan, math.nan]
        self._tyres = [config.tyre.scaled(self.deviation.tyre_stiffness[i]) for i in (0, 1)]
        # where the tread meets the floor, across it: the two-point Gauss rule of a tread of
        # even pressure, which gives its scrub moment exactly while no point slides; one point
        # if the tyre has no width
        offset = 0.5 * self.actual.tread_width / math.sqrt(3.0)
        self._tread = (-offset, offset) if offset > 0.0 else (0.0,)
        self._last_slip = [[(0.0, 0.0)] * len(self._tread) for _ in (0, 1)]  # [m/s] each
        self._last_force = [[(0.0, 0.0)] * len(self._tread) for _ in (0, 1)]  # point's [N]
        self._tyre_started = [False, False]
        self.update_floor_friction()
        lag = config.motor_time_constant
        self._lag_share = 1.0 if lag == 0 else -math.expm1(-time_step / lag)
        self._wheel_list = list(self.wheels)
        self._casters = [joints[name] for name in CASTERS]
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
                # the URDF's inertias, not ones PyBullet makes from the collision shapes (a
                # wheel's sphere gave 1.85e-6 kg m^2 about its axle, not its 2.25e-6)
                body = p.loadURDF(str(urdf), [0, 0, 10.0], flags=p.URDF_USE_INERTIA_FROM_FILE,
                                  physicsClientId=c)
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
        treads = [shape[3][0] for shape in p.getVisualShapeData(self.body, physicsClientId=c)
                  if shape[1] in self.wheels and shape[2] == p.GEOM_CYLINDER]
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
                             com_offset=(float(com[0]), float(com[1])),
                             tread_width=float(min(treads)) if len(treads) == 2 else 0.0)

    def _set_dynamics(self, joints: dict[str, int]) -> None:
        """The contact and damping settings the model needs. Each ``changeDynamics`` call sets
        one group: given ``maxJointVelocity``, PyBullet ignores every other argument of the
        same call. PyBullet damps every link's motion by default (0.04 linear and angular),
        which braked a freely rolling wheel from 66.7 to 52.4 rad/s in 0.1 s: off, since the
        model's losses are the motors' and the contacts' own."""
        p = pybullet()
        c = self.client
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0, physicsClientId=c)
        for link in self.wheels:  # the tyres' force is the tyre model's (apply_tyre_forces)
            p.changeDynamics(self.body, link, lateralFriction=0.0, spinningFriction=0.0,
                             rollingFriction=0.0, restitution=0.0, physicsClientId=c)
            p.changeDynamics(self.body, link, maxJointVelocity=1000.0, physicsClientId=c)
        # The ball casters roll in every direction: PyBullet's friction off, their rolling
        # resistance is a force of ours (apply_tyre_forces). Given as PyBullet's Coulomb
        # friction instead, the sliding casters turned the nominal robot 1.2 degrees left on a
        # 6 m straight with both wheels spinning alike.
        for name in CASTERS:
            p.changeDynamics(self.body, joints[name], lateralFriction=0.0,
                             spinningFriction=0.0, rollingFriction=0.0, restitution=0.0,
                             physicsClientId=c)
        p.changeDynamics(self.body, -1, lateralFriction=0.3, restitution=0.0,
                         physicsClientId=c)
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            p.setCollisionFilterGroupMask(self.body, link, ROBOT_COLLISION_GROUP, 0xFFFF,
                                          physicsClientId=c)

    def update_floor_friction(self) -> None:
        """Note each tyre's friction with the floor beneath it, for the tyre model (PyBullet's
        own friction at the tyres is off: :meth:`apply_tyre_forces` gives their force)."""
        if not self.world.zones and not math.isnan(self._wheel_friction[0]):
            return
        p = pybullet()
        states = p.getLinkStates(self.body, list(self.wheels), physicsClientId=self.client)
        for i, state in enumerate(states):
            self._wheel_friction[i] = (self.config.wheel_friction
                                       * self.deviation.tyre_friction[i]
                                       * self.world.friction_at(state[0][0], state[0][1]))

    def apply_tyre_forces(self, floor: int, dt: float) -> None:
        """The brush tyre's force on each wheel for the coming step (:mod:`testbed.sim.tyre`):
        from the wheel's load (the normal force of its contact points with the floor, summed),
        the slip velocity of its tyre along and across the wheel, and the floor's friction
        beneath it, solved implicitly with the step. A tyre of width (its visual cylinder's
        length in the URDF) meets the floor at two points across its tread, each with half the
        load, so that turning scrubs it."""
        p = pybullet()
        c = self.client
        # computeForwardKinematics: without it the links' velocities are those the last step
        # began with, one step stale, which biased the slip by O(dt) (5% at 250 Hz)
        states = p.getLinkStates(self.body, self._wheel_list + self._casters,
                                 computeLinkVelocity=1, computeForwardKinematics=1,
                                 physicsClientId=c)
        # the robot's contacts with the floor, by link: one query for the wheels and casters
        touching: dict[int, list[Any]] = {}
        for contact in p.getContactPoints(bodyA=self.body, bodyB=floor, physicsClientId=c):
            touching.setdefault(contact[3], []).append(contact)
        wl, wc = self._contact_inverse_mass
        wheels = len(self._wheel_list)
        for i, (link, state) in enumerate(zip(self._wheel_list, states[:wheels], strict=True)):
            contacts = touching.get(link, [])
            load = sum(contact[9] for contact in contacts)
            (cx, cy, cz) = state[0]
            radius = self.actual.wheel_radii[i]
            # the contacts are the last step's: after the robot is lifted or set down
            # elsewhere (a kidnap) they lie where it was, and give no force
            if load <= 0.0 or any(math.dist(contact[5], (cx, cy, cz)) > 2.0 * radius
                                  for contact in contacts):
                self._tyre_started[i] = False
                continue
            share = 1.0 / load
            px = sum(contact[6][0] * contact[9] for contact in contacts) * share
            py = sum(contact[6][1] * contact[9] for contact in contacts) * share
            pz = sum(contact[6][2] * contact[9] for contact in contacts) * share
            orientation = state[1]
            (vx, vy, _), (wx, wy, wz) = state[6], state[7]
            m = p.getMatrixFromQuaternion(orientation)
            ax, ay = m[1], m[4]  # the wheel's axle (its y axis), on the floor
            norm = math.hypot(ax, ay) or 1.0
            ax, ay = ax / norm, ay / norm
            fx, fy = ay, -ax  # forward: the axle turned a quarter clockwise
            rolling = vx * fx + vy * fy
            # the velocity of the tyre's point beneath the axle at its own radius (R straight
            # down): the wheel's centre's plus its spin's. Not the contact point's, which lies
            # above it by the contact's penetration, a depth that grows with the step
            ux, uy = vx - wy * radius, vy + wx * radius
            point_load = load / len(self._tread)
            # the whole tread's force at the last step: the points share one wheel
            f0x = sum(force[0] for force in self._last_force[i])
            f0y = sum(force[1] for force in self._last_force[i])
            slips, drifts = [], []
            for k, offset in enumerate(self._tread):  # along the axle from the tread's middle
                # the spin about the vertical moves a point off the middle across the wheel
                kx, ky = ux - wz * ay * offset, uy + wz * ax * offset
                slip = (kx * fx + ky * fy, kx * ax + ky * ay)
                # the slip's change over the last step less what the tyre's own force made of
                # it: what the motor and the rest do, taken to go on over this step. A wheel
                # whose motor gives no torque has nothing but the tyre to turn it: no drift
                # along it (extrapolated from a motor that let go, it spun the wheel up)
                (sx0, sy0) = self._last_slip[i][k]
                if not self._tyre_started[i]:
                    drifts.append((0.0, 0.0))
                else:
                    drifts.append((0.0 if self.stalled[i] else (slip[0] - sx0) - dt * wl * f0x,
                                   (slip[1] - sy0) - dt * wc * f0y))
                slips.append(slip)
            found = implicit_tread_forces(slips, drifts, rolling, self._wheel_friction[i],
                                          point_load, self._contact_inverse_mass, dt,
                                          self._tyres[i])
            for k, (offset, (along, across)) in enumerate(zip(self._tread, found,
                                                              strict=True)):
                self._last_slip[i][k], self._last_force[i][k] = slips[k], (along, across)
                p.applyExternalForce(self.body, link,
                                     [along * fx + across * ax, along * fy + across * ay, 0.0],
                                     [px + offset * ax, py + offset * ay, pz], p.WORLD_FRAME,
                                     physicsClientId=c)
            self._tyre_started[i] = True
        self._resist_casters(states[wheels:], touching)

    def _resist_casters(self, states: Sequence[Any], touching: dict[int, list[Any]]) -> None:
        """Each ball caster's rolling resistance: ``caster_rolling_resistance`` times its load,
        against its contact's motion along the floor, eased in below ``CASTER_CREEP_M_S`` so
        that a caster at rest feels none (explicit, and far too weak to need more: its force per
        speed is a thousandth of the tyres'). ``states`` are the casters' link states with their
        velocities, ``touching`` the robot's contacts with the floor by link."""
        p = pybullet()
        c = self.client
        resistance = self.config.caster_rolling_resistance
        if resistance == 0.0:
            return
        for link, state in zip(self._casters, states, strict=True):
            contacts = touching.get(link, [])
            load = sum(contact[9] for contact in contacts)
            if load <= 0.0:
                continue
            vx, vy = state[6][0], state[6][1]  # where the robot carries the ball along the floor
            speed = math.hypot(vx, vy)
            if speed == 0.0:
                continue
            scale = -resistance * load / max(speed, CASTER_CREEP_M_S)
            point = contacts[0][6]
            p.applyExternalForce(self.body, link, [scale * vx, scale * vy, 0.0],
                                 [point[0], point[1], point[2]], p.WORLD_FRAME,
                                 physicsClientId=c)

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
        return not self.touched().isdisjoint(bodies)

    def touched(self) -> frozenset[int]:
        """The bodies some part of the robot touches now."""
        p = pybullet()
        contacts = p.getContactPoints(bodyA=self.body, physicsClientId=self.client)
        return frozenset(contact[2] for contact in contacts)
