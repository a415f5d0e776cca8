<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 7 R800, simplified model for hri_env (written from the published
  specification in FACTS.md section 3; not a vendor URDF).

  Frames: every link frame sits at its joint origin and is aligned with the base
  frame at q = 0; joint axes z, y, z, -y, z, y, z. Joint origins along z from the
  base: 0.1475, 0.34, 0.5475, 0.74, 0.9475, 1.14, 1.231; flange at 1.266 m.
  Limits: position +-170/120/170/120/170/120/175 deg, velocity 98/98/100/130/140/180/180
  deg/s, effort 176/176/110/110/110/40/40 Nm (effort unverified).

  Geometry: one capsule per link, written as a cylinder plus two end spheres of the
  same radius (urdfdom, and so pinocchio, does not parse <capsule>). The capsule axis
  is the link frame's z axis. hri_env.robot.model reads these elements back as
  capsules, so the collision geometry is defined here only. The base capsule's lower
  cap lies inside the table top.

  Inertials: the published link masses (sum 23.9 kg); inertia tensors of a solid
  cylinder with the link's capsule radius and cylinder length, centred on the
  cylinder (an approximation; the real mass distribution is not published). The
  base's inertial frame is moved to the base frame origin (parallel-axis theorem)
  so that PyBullet's base frame, which is the base's inertial frame, coincides
  with the robot base frame; the base is fixed, so this changes no dynamics.

  No gripper: ee = flange. The frames base, j1..j7 and ee are massless fixed links
  (hri_env.keypoints.ROBOT_KEYPOINTS).
-->
<robot name="iiwa7">
  <material name="orange"><color rgba="1.0 0.4 0.0 1.0"/></material>
  <material name="grey"><color rgba="0.6 0.6 0.62 1.0"/></material>
  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.856"/>
      <inertia ixx="1.579212e-02" ixy="0" ixz="0" iyy="1.579212e-02" iyz="0" izz="2.428000e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.0475"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.0475"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1475" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="1.7104226670" effort="176"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <mass value="3.394"/>
      <inertia ixx="1.463839e-02" ixy="0" ixz="0" iyy="1.463839e-02" iyz="0" izz="8.315300e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.1925" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="1.7104226670" effort="176"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <mass value="4.032"/>
      <inertia ixx="1.940610e-02" ixy="0" ixz="0" iyy="1.940610e-02" iyz="0" izz="9.878400e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2075"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2075" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2075"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2075" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0 0.2075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="1.7453292520" effort="110"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <mass value="3.394"/>
      <inertia ixx="1.463839e-02" ixy="0" ixz="0" iyy="1.463839e-02" iyz="0" izz="8.315300e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.1925" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="2.2689280276" effort="110"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <mass value="4.032"/>
      <inertia ixx="1.940610e-02" ixy="0" ixz="0" iyy="1.940610e-02" iyz="0" izz="9.878400e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2075"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2075" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2075"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2075" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0 0.2075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="2.4434609528" effort="110"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <mass value="1.529"/>
      <inertia ixx="6.594609e-03" ixy="0" ixz="0" iyy="6.594609e-03" iyz="0" izz="3.746050e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.1925" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.1925" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="3.1415926536" effort="40"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 0 0.0455" rpy="0 0 0"/>
      <mass value="2.404"/>
      <inertia ixx="3.822560e-03" ixy="0" ixz="0" iyy="3.822560e-03" iyz="0" izz="4.327200e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.091"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.091" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.091"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.091" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0 0.091" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261910" upper="3.0543261910" velocity="3.1415926536" effort="40"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <mass value="0.259"/>
      <inertia ixx="1.575583e-04" ixy="0" ixz="0" iyy="1.575583e-04" iyz="0" izz="2.622375e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.035"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.035"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <link name="iiwa_flange">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="iiwa_flange_frame" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_flange"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>
  <!-- Keypoint frames (hri_env.keypoints.ROBOT_KEYPOINTS): base, j1..j7 at the joint origins, ee at the flange. -->
  <link name="base">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="base_frame" type="fixed">
    <parent link="iiwa_link_0"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j1">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j1_frame" type="fixed">
    <parent link="iiwa_link_1"/>
    <child link="j1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j2">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j2_frame" type="fixed">
    <parent link="iiwa_link_2"/>
    <child link="j2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j3">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j3_frame" type="fixed">
    <parent link="iiwa_link_3"/>
    <child link="j3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j4">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j4_frame" type="fixed">
    <parent link="iiwa_link_4"/>
    <child link="j4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j5">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j5_frame" type="fixed">
    <parent link="iiwa_link_5"/>
    <child link="j5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j6">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j6_frame" type="fixed">
    <parent link="iiwa_link_6"/>
    <child link="j6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j7">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="j7_frame" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="j7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="ee">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="ee_frame" type="fixed">
    <parent link="iiwa_flange"/>
    <child link="ee"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
