<?xml version="1.0"?>
<!--
  Work table of the cell, in the robot base frame (load at the origin with a fixed
  base; static). Top 1.6 x 1.2 x 0.04 m with its upper surface at z = 0, spanning
  x in [-0.3, 1.3] and y in [-0.6, 0.6]; four 0.05 m square legs down to the floor
  at z = -0.75.
-->
<robot name="table">
  <material name="wood"><color rgba="0.76 0.64 0.48 1.0"/></material>
  <material name="steel"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <link name="table">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="1.6 1.2 0.04"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0.5 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="1.6 1.2 0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.25 -0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="-0.25 -0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.25 0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="-0.25 0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="1.25 -0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="1.25 -0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="1.25 0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="1.25 0.55 -0.395" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
  </link>
</robot>
