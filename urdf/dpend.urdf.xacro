<?xml version="1.0"?>
<!--
  The dpend_ros double pendulum for robot_state_publisher, read from joint_states as the
  sim publishes it: both angles absolute, from the downward vertical, CCW positive.

  A serial chain would read joint2 as relative to rod 1. So between rod 1 and rod 2 a joint
  mimics joint1 with multiplier -1: it turns the elbow frame level again, and joint2's
  angle is then measured from the vertical, as phi2 is.

  The pendulum swings in the x-z plane of the root link (world, the sim's default
  fixed_frame), z up, joint axes along -y: the bob at angle phi hangs at
  (l sin phi, 0, -l cos phi), which is physics.positions' (x, y) as (x, z), the same as
  the markers topic. Each rod carries its link's inertial, as the physics has it: the mass
  at r from its joint, with the inertia about the joint I less m r^2 about the centre of
  mass (the parallel-axis theorem). r = 0 and I = 0 mean what the sim's parameters of the
  same names mean: the point mass at the rod's end, r = l and I = m r^2. A URDF cannot
  hold an inertia about the centre of mass below 0 (the identified design C.0 model 3.0
  has I2 < m2 r2^2); it is then the tiny one below, and only the URDF differs.

  xacro urdf/dpend.urdf.xacro m1:=1.0 m2:=1.0 l1:=1.0 l2:=1.0 r1:=0 r2:=0 I1:=0 I2:=0
        joint1_name:=joint1 joint2_name:=joint2 root_link:=world
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="dpend">
  <xacro:arg name="m1" default="1.0"/>
  <xacro:arg name="m2" default="1.0"/>
  <xacro:arg name="l1" default="1.0"/>
  <xacro:arg name="l2" default="1.0"/>
  <xacro:arg name="r1" default="0.0"/>
  <xacro:arg name="r2" default="0.0"/>
  <xacro:arg name="I1" default="0.0"/>
  <xacro:arg name="I2" default="0.0"/>
  <xacro:arg name="joint1_name" default="joint1"/>
  <xacro:arg name="joint2_name" default="joint2"/>
  <xacro:arg name="root_link" default="world"/>

  <xacro:property name="m1" value="$(arg m1)"/>
  <xacro:property name="m2" value="$(arg m2)"/>
  <xacro:property name="l1" value="$(arg l1)"/>
  <xacro:property name="l2" value="$(arg l2)"/>
  <!-- As dpend_ros.markers draws them: a diameter of 0.12 m at 1 kg, volume as the mass. -->
  <xacro:property name="bob_radius_per_kg" value="0.06"/>
  <xacro:property name="rod_radius" value="0.0125"/>
  <!-- A point mass: a tiny inertia, so that tools that refuse a zero one accept it. -->
  <xacro:property name="tiny_inertia" value="1e-9"/>

  <xacro:macro name="rod" params="name length mass com inertia">
    <xacro:property name="r" value="${length if com == 0 else com}"/>
    <xacro:property name="about_com"
                    value="${tiny_inertia if inertia == 0 else max(inertia - mass * r * r, tiny_inertia)}"/>
    <link name="${name}">
      <inertial>
        <origin xyz="0 0 ${-r}"/>
        <mass value="${mass}"/>
        <inertia ixx="${about_com}" iyy="${about_com}" izz="${about_com}"
                 ixy="0" ixz="0" iyz="0"/>
      </inertial>
      <visual>
        <origin xyz="0 0 ${-length / 2}"/>
        <geometry><cylinder radius="${rod_radius}" length="${length}"/></geometry>
        <material name="rod"><color rgba="0.2 0.2 0.25 1"/></material>
      </visual>
    </link>
  </xacro:macro>

  <!-- The bob at the rod's end, as the markers draw it; the mass is the rod link's. -->
  <xacro:macro name="bob" params="name parent length mass rgba">
    <joint name="${name}_joint" type="fixed">
      <parent link="${parent}"/>
      <child link="${name}"/>
      <origin xyz="0 0 ${-length}"/>
    </joint>
    <link name="${name}">
      <visual>
        <geometry><sphere radius="${bob_radius_per_kg * mass ** (1.0 / 3.0)}"/></geometry>
        <material name="${name}"><color rgba="${rgba}"/></material>
      </visual>
    </link>
  </xacro:macro>

  <link name="$(arg root_link)"/>

  <joint name="$(arg joint1_name)" type="continuous">
    <parent link="$(arg root_link)"/>
    <child link="rod1"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <xacro:rod name="rod1" length="${l1}" mass="${m1}" com="$(arg r1)" inertia="$(arg I1)"/>
  <xacro:bob name="bob1" parent="rod1" length="${l1}" mass="${m1}" rgba="0.12 0.47 0.71 1"/>

  <!-- Undo rod 1's rotation, so that joint2 reads the absolute phi2. -->
  <joint name="$(arg joint2_name)_level" type="continuous">
    <parent link="bob1"/>
    <child link="elbow"/>
    <axis xyz="0 -1 0"/>
    <mimic joint="$(arg joint1_name)" multiplier="-1" offset="0"/>
  </joint>
  <link name="elbow"/>

  <joint name="$(arg joint2_name)" type="continuous">
    <parent link="elbow"/>
    <child link="rod2"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <xacro:rod name="rod2" length="${l2}" mass="${m2}" com="$(arg r2)" inertia="$(arg I2)"/>
  <xacro:bob name="bob2" parent="rod2" length="${l2}" mass="${m2}" rgba="0.84 0.15 0.16 1"/>
</robot>
