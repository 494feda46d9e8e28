<?xml version="1.0"?>
<!--
  diffbot: the testbed's small differential-drive robot.

  Frames: base_link sits on the axle, midway between the two wheel centres, x forward,
  y left, z up; the axle is 0.015 m above the floor (the wheel radius).

  Dimensions [m] and masses [kg]; every inertia is that of a solid body of uniform density
  with the link's visual geometry (tests/test_robot.py recomputes each one from this file):
    chassis      box 0.060 x 0.040 x 0.020, centre 0.003 m behind the axle   0.200
    wheels (2)   cylinder radius 0.015, width 0.008, centres y = +/-0.025    0.020 each
                 (wheel base 0.050; the collision shape is a sphere of the wheel's radius,
                 a rounded tyre that touches the floor at one stable point)
    casters (2)  sphere radius 0.005, x = +/-0.024, touching the floor,       0.005 each
                 frictionless (a ball caster that rolls freely in every direction)
    lidar        cylinder radius 0.008, height 0.010, centre x = 0.022,      0.010
                 z = 0.030 above the axle (rays cast 0.045 m above the floor)
-->
<robot name="diffbot">
  <material name="chassis_blue"><color rgba="0.20 0.40 0.80 1.0"/></material>
  <material name="tyre_black"><color rgba="0.10 0.10 0.10 1.0"/></material>
  <material name="caster_grey"><color rgba="0.60 0.60 0.60 1.0"/></material>
  <material name="lidar_red"><color rgba="0.85 0.20 0.15 1.0"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="-0.003 0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="3.33333e-05" ixy="0" ixz="0" iyy="6.66667e-05" iyz="0" izz="8.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="-0.003 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.060 0.040 0.020"/></geometry>
      <material name="chassis_blue"/>
    </visual>
    <collision>
      <origin xyz="-0.003 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.060 0.040 0.020"/></geometry>
    </collision>
  </link>

  <link name="left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1.23167e-06" ixy="0" ixz="0" iyy="2.25e-06" iyz="0" izz="1.23167e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.015" length="0.008"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.025 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1.23167e-06" ixy="0" ixz="0" iyy="2.25e-06" iyz="0" izz="1.23167e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.015" length="0.008"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.025 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="front_caster">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="5e-08" ixy="0" ixz="0" iyy="5e-08" iyz="0" izz="5e-08"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="caster_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
  </link>
  <joint name="front_caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="front_caster"/>
    <origin xyz="0.024 0 -0.009" rpy="0 0 0"/>
  </joint>

  <link name="rear_caster">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="5e-08" ixy="0" ixz="0" iyy="5e-08" iyz="0" izz="5e-08"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="caster_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
  </link>
  <joint name="rear_caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rear_caster"/>
    <origin xyz="-0.024 0 -0.010" rpy="0 0 0"/>
  </joint>

  <link name="lidar_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="2.43333e-07" ixy="0" ixz="0" iyy="2.43333e-07" iyz="0" izz="3.2e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.010"/></geometry>
      <material name="lidar_red"/>
    </visual>
  </link>
  <joint name="lidar_joint" type="fixed">
    <parent link="base_link"/>
    <child link="lidar_link"/>
    <origin xyz="0.022 0 0.030" rpy="0 0 0"/>
  </joint>
</robot>
