<?xml version="1.0"?>
<!--
  Task object: a 5 cm cube of 0.1 kg, frame at its centre. The cell loads it with a
  fixed base (static); the mass is there for payload calculations only.
-->
<robot name="object">
  <material name="blue"><color rgba="0.1 0.3 0.8 1.0"/></material>
  <link name="object">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.166667e-05" ixy="0" ixz="0" iyy="4.166667e-05" iyz="0" izz="4.166667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
    </collision>
  </link>
</robot>
