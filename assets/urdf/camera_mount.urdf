<?xml version="1.0"?>
<!--
  Camera mount: a pole with a pan-tilt head carrying an Intel RealSense D435
  (90 x 25 x 25 mm). Static (massless, load with a fixed base).

  Load the root frame `camera_mount` upright (z up) at the camera position; the
  pole hangs 2.5 m below it (the floor hides what lies lower). Aim the camera with
  the joints: `camera_pan` about z (yaw), then `camera_tilt` about the panned y
  axis (positive tilts the view down). `camera_link` follows the ROS convention
  (x forward along the optical axis, y left, z up); `camera_optical_frame` the
  optical one (z forward, x right, y down).
-->
<robot name="camera_mount">
  <material name="steel"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1.0"/></material>
  <link name="camera_mount">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -1.27" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="2.46"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 -1.27" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="2.46"/></geometry>
    </collision>
  </link>
  <joint name="camera_pan" type="revolute">
    <parent link="camera_mount"/>
    <child link="camera_pan_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" velocity="1" effort="1"/>
  </joint>
  <link name="camera_pan_link">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="camera_tilt" type="revolute">
    <parent link="camera_pan_link"/>
    <child link="camera_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963" upper="1.5707963" velocity="1" effort="1"/>
  </joint>
  <link name="camera_link">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.025 0.09 0.025"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.025 0.09 0.025"/></geometry>
    </collision>
  </link>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="camera_optical_frame">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
