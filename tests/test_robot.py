"""The robot as PyBullet sees it: geometry, inertias, stability and walls."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from testbed.config import resources
from testbed.config.types import NOMINAL_ROBOT, RobotDeviation
from testbed.sim.physics import pybullet
from testbed.sim.simulation import Simulation
from testbed.sim.variation import varied_urdf


def test_wheel_base_measured_from_joint_frames_is_five_centimetres(make_scenario):
    p = pybullet()
    with Simulation(make_scenario(extra='[robot]\nvariation = "none"\n')) as sim:
        robot = sim.robot
        frames = [np.array(p.getLinkState(robot.body, link, computeForwardKinematics=True,
                                          physicsClientId=sim.client)[4])
                  for link in robot.wheels]
        assert np.linalg.norm(frames[0] - frames[1]) == pytest.approx(0.05, abs=1e-7)  # float32
        assert robot.nominal.wheel_base == pytest.approx(0.05, abs=1e-7)
        assert robot.nominal.wheel_radius == pytest.approx(0.015, abs=1e-12)
        assert robot.nominal.lidar_offset[0] == pytest.approx(0.022, abs=1e-7)
        assert robot.actual == robot.nominal


def test_each_run_builds_its_own_robot_and_the_nominal_one_stays(make_scenario):
    """The per-run copy of the URDF carries the drawn deviations; the nominal geometry is the
    URDF's own whatever the seed."""
    p = pybullet()
    scenario = make_scenario()
    built = []
    for seed in (0, 1):
        with Simulation(scenario, seed) as sim:
            robot, deviation = sim.robot, sim.robot.deviation
            frames = [np.array(p.getLinkState(robot.body, link, computeForwardKinematics=True,
                                              physicsClientId=sim.client)[4])
                      for link in robot.wheels]
            assert robot.nominal.wheel_base == pytest.approx(0.05, abs=1e-7)
            assert robot.nominal.wheel_radii == pytest.approx((0.015, 0.015), abs=1e-12)
            assert robot.nominal.mass == pytest.approx(0.26, abs=1e-9)
            assert np.linalg.norm(frames[0] - frames[1]) == pytest.approx(
                0.05 * deviation.wheel_base, abs=1e-7)
            assert robot.actual.wheel_radii == pytest.approx(
                tuple(0.015 * f for f in deviation.wheel_radius), abs=1e-9)
            assert robot.actual.mass == pytest.approx(0.26 * deviation.mass, abs=1e-9)
            assert robot.actual.com_offset[1] == pytest.approx(deviation.com_offset[1],
                                                               abs=1e-7)
            built.append(robot.actual)
    assert built[0] != built[1]


def _solid_inertia(kind: str, mass: float, geometry: ET.Element, rpy: str) -> np.ndarray:
    """Diagonal inertia [kg m^2] of a uniform solid, in the link frame."""
    if kind == "box":
        x, y, z = (float(v) for v in geometry.get("size").split())
        return mass / 12 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    if kind == "sphere":
        r = float(geometry.get("radius"))
        return np.full(3, 0.4 * mass * r * r)
    r, h = float(geometry.get("radius")), float(geometry.get("length"))
    across, along = mass * (3 * r * r + h * h) / 12, mass * r * r / 2
    roll = float(rpy.split()[0])
    # a cylinder's axis is its z; rolled by 90 degrees about x it lies along y
    return (np.array([across, along, across]) if abs(abs(roll) - math.pi / 2) < 1e-6
            else np.array([across, across, along]))


def test_urdf_inertias_are_those_of_the_link_geometry():
    urdf = ET.parse(resources.data_dir("urdf") / "diffbot.urdf").getroot()
    checked = 0
    for link in urdf.iter("link"):
        inertial = link.find("inertial")
        visual = link.find("visual")
        shape = visual.find("geometry")[0]
        mass = float(inertial.find("mass").get("value"))
        tensor = inertial.find("inertia")
        listed = np.array([float(tensor.get(k)) for k in ("ixx", "iyy", "izz")])
        expected = _solid_inertia(shape.tag, mass, shape, visual.find("origin").get("rpy"))
        np.testing.assert_allclose(listed, expected, rtol=1e-4, err_msg=link.get("name"))
        assert all(float(tensor.get(k)) == 0 for k in ("ixy", "ixz", "iyz"))
        checked += 1
    assert checked == 6


def test_pybullet_holds_the_urdf_s_inertias_and_the_dynamics_the_robot_sets(make_scenario):
    """Read back from PyBullet: each link's inertia is the URDF's (not one made from its
    collision shape: a wheel's sphere gave 1.85e-6 kg m^2 about its axle, not 2.25e-6), no
    link is damped, and every setting of the wheels' and casters' contacts holds (one
    changeDynamics call with maxJointVelocity used to drop the others)."""
    p = pybullet()
    urdf = ET.parse(resources.data_dir("urdf") / "diffbot.urdf").getroot()
    listed = {link.get("name"): [float(link.find("inertial/inertia").get(k))
                                 for k in ("ixx", "iyy", "izz")] for link in urdf.iter("link")}
    with Simulation(make_scenario(extra='[robot]\nvariation = "none"\n')) as sim:
        body, c = sim.robot.body, sim.client
        names = {p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j
                 for j in range(p.getNumJoints(body, physicsClientId=c))}
        names["base_link"] = -1
        assert sorted(names) == sorted(listed)
        for name, link in names.items():
            info = p.getDynamicsInfo(body, link, physicsClientId=c)
            np.testing.assert_allclose(info[2], listed[name], rtol=1e-5, err_msg=name)
            assert info[5] == 0.0 and info[6] == 0.0 and info[7] == 0.0, name  # restitution,
            # rolling and spinning friction
        for link in sim.robot.wheels:
            assert p.getJointInfo(body, link, physicsClientId=c)[6] == 0.0  # joint damping
        for name in ("front_caster", "rear_caster"):
            assert p.getDynamicsInfo(body, names[name], physicsClientId=c)[1] == 0.0


def test_a_wheel_whose_motor_gives_no_torque_rolls_freely(make_scenario):
    """A stalled motor (the wheel_stall fault) leaves its wheel to roll: spun up in the air
    and let go, it keeps its speed (PyBullet's default damping braked it from 66.7 to 52.4
    rad/s in 0.1 s)."""
    p = pybullet()
    with Simulation(make_scenario(extra='[robot]\nvariation = "none"\n')) as sim:
        robot, c = sim.robot, sim.client
        robot.set_down(1.0, 1.0, 0.0)
        position, orientation = p.getBasePositionAndOrientation(robot.body, physicsClientId=c)
        p.resetBasePositionAndOrientation(robot.body, [position[0], position[1], 1.0],
                                          orientation, physicsClientId=c)  # in the air
        hold = p.createConstraint(robot.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                  [position[0], position[1], 1.0], physicsClientId=c)
        left = robot.wheels[0]
        p.resetJointState(robot.body, left, 0.0, targetVelocity=66.7, physicsClientId=c)
        robot.stalled = (True, False)
        robot.command(0.0, 0.0)
        sim.step(round(0.1 * sim.scenario.rates.physics_hz))
        speed = p.getJointState(robot.body, left, physicsClientId=c)[1]
        p.removeConstraint(hold, physicsClientId=c)
    assert speed == pytest.approx(66.7, rel=1e-3)


def _drive(sim: Simulation, v_left: float, v_right: float, seconds: float) -> tuple[float, float]:
    """Command rim speeds for a while; returns the largest tilt [rad] and height excursion [m]."""
    robot = sim.robot
    rest_z = robot.pose_3d()[0][2]
    tilt, lift = 0.0, 0.0
    robot.command(v_left, v_right)
    for _ in range(round(seconds * sim.scenario.rates.physics_hz)):
        sim.step()
        tilt = max(tilt, robot.tilt())
        lift = max(lift, abs(robot.pose_3d()[0][2] - rest_z))
    return tilt, lift


def test_robot_stays_upright_at_full_speed_and_full_turn_rate(make_scenario):
    scenario = make_scenario()
    max_turn_rate = math.radians(scenario.controller.spec.params.max_turn_rate_deg_s)
    turn = max_turn_rate * 0.05 / 2  # rim speed difference at full turn
    top = scenario.robot.max_wheel_speed
    with Simulation(scenario) as sim:
        worst_tilt, worst_lift = 0.0, 0.0
        for left, right, seconds in [(1.0 - turn, 1.0 + turn, 3.0),  # 1 m/s at full turn rate
                                     (-top, top, 1.5),  # spinning on the spot at top speed
                                     (top, -top, 1.0),  # and reversing the spin at once
                                     (1.0, 1.0, 1.0), (0.0, 0.0, 0.5)]:  # full speed, full stop
            tilt, lift = _drive(sim, left, right, seconds)
            worst_tilt, worst_lift = max(worst_tilt, tilt), max(worst_lift, lift)
    # nothing damps the links but their contacts: reversing a top-speed spin at once rocks it
    # onto a caster and back (6.4 degrees, 1.3 mm measured); it stays on its wheels
    assert math.degrees(worst_tilt) < 10.0
    assert worst_lift < 0.002


def test_robot_does_not_pass_through_a_wall_at_full_speed(make_scenario):
    world = """
        [bounds]
        min = [-1.0, -1.0]
        max = [2.0, 1.0]
        [[walls]]
        from = [1.0, -1.0]
        to = [1.0, 1.0]
        thickness = 0.05
        [[landmarks]]
        id = 1
        position = [0.0, 0.8]
        """
    p = pybullet()
    with Simulation(make_scenario(world=world, goal=(0.5, 0.0))) as sim:
        face = 1.0 - 0.025
        deepest = -1.0
        touched = False
        hz = sim.scenario.rates.physics_hz
        for k in range(2 * hz):
            speed = min(1.0, 3.0 * k / hz)  # up to full speed at 3 m/s^2, as the follower would
            sim.robot.command(speed, speed)
            sim.step()
            front = max(p.getAABB(sim.robot.body, link, physicsClientId=sim.client)[1][0]
                        for link in range(-1, p.getNumJoints(sim.robot.body,
                                                             physicsClientId=sim.client)))
            deepest = max(deepest, front - face)
            touched = touched or sim.robot.touching(sim.scene.solid)
        assert touched
        assert sim.robot.pose()[0] < face
        assert deepest < 0.005  # AABBs carry a small margin; no real penetration
        assert math.degrees(sim.robot.tilt()) < 5.0


def test_the_varied_copy_keeps_mesh_files_reachable_and_names_what_it_cannot_vary(tmp_path):
    source = resources.data_dir("urdf") / "diffbot.urdf"
    text = source.read_text(encoding="utf-8").replace(
        '<geometry><box size="0.060 0.040 0.020"/></geometry>\n      <material',
        '<geometry><mesh filename="meshes/chassis.stl"/></geometry>\n      <material', 1)
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text, encoding="utf-8")
    deviation = RobotDeviation((1.01, 0.99), 1.02, (1.0, 1.0), 1.1, (0.001, -0.002), (1.0, 1.0))
    root = ET.fromstring(varied_urdf(urdf, deviation, ("left_wheel_joint", "right_wheel_joint")))
    mesh = next(root.iter("mesh"))
    assert mesh.get("filename") == str((tmp_path / "meshes" / "chassis.stl").resolve())
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert joints["left_wheel_joint"].find("origin").get("xyz").split()[1] == repr(0.025 * 1.02)
    links = {link.get("name"): link for link in root.iter("link")}
    sphere = links["right_wheel"].find("collision").find("geometry").find("sphere")
    assert float(sphere.get("radius")) == pytest.approx(0.015 * 0.99)
    chassis = links["base_link"].find("inertial")
    assert float(chassis.find("mass").get("value")) == pytest.approx(0.22)
    assert [float(v) for v in chassis.find("origin").get("xyz").split()] == pytest.approx(
        [-0.002, -0.002, 0.0])
    with pytest.raises(ValueError, match="no joint 'missing_joint'"):
        varied_urdf(urdf, NOMINAL_ROBOT, ("left_wheel_joint", "missing_joint"))
