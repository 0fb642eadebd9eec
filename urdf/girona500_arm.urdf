<?xml version="1.0"?>
<!--
  GIRONA 500 I-AUV with a 4-DOF ECA 5E Micro arm, built for tpqp from primitive shapes only.

  Written from /work/shared/reference/girona500_facts.md (numbers gathered from public simulator
  scenarios; no scenario file or mesh is copied). All frames are NED: base_link at the vehicle
  centre, x forward, y starboard, z down. The arm's tool axis is +z (down).

  No world joint: tpqp.robot.Robot adds the 4-DOF base joint (x, y, z, yaw) in Pinocchio.
  Visual geometry equals the collision geometry (same primitives) so the viewer shows the shape
  the collision checks use.

  Choices made here (documented in one place):
  * Arm mount base_link -> arm_base at (0.74, 0, 0.372). Source A gives y = -0.011 and
    z = 0.3856 to the joint-1 axis; A and B agree on x. We keep the symmetric y = 0 and
    z = 0.372 so that at q = 0 the end_effector (F/T) frame is at (1.1828, 0, 0.623) in
    base_link, inside the published 0.623..0.637 band. The 1.1 cm lateral offset of A is dropped
    to keep the vehicle + arm symmetric about the x-z plane.
  * joint4 (wrist roll) is continuous on the real arm; here it is revolute with limits
    [-2 pi, 2 pi] = [-6.283185, 6.283185] rad (two full turns), finite so that position limits
    and random sampling stay well defined and q stays one angle per joint (nq = nv).
  * Joint velocity limits of the ECA 5E Micro are not published; 0.8 rad/s is used for every
    arm joint (the facts quote 0.5..1.0 rad/s as typical for this class of arm).
  * Efforts are nominal (not published) and unused by tpqp (kinematic control).
  * Inertials are plausible, not measured: vehicle 180 kg as a solid box of 1.5 x 1.0 x 1.0 m,
    arm links 0.3..2.5 kg as solid cylinders/boxes.
  * The stern/bow T-bars are modelled as a T: a vertical bar from the top of the lower hull
    (z = 0.214, the frame origin of the facts) up to the upper-hull axis (z = -0.339) and a
    crossbar at z = -0.339 joining the two upper hulls.
  * Jaw: a 0.075 m jaw base below the end_effector frame and two fingers whose tips are
    0.166 m below it (the `tool` frame).
-->
<robot name="girona500_arm">

  <!-- ============================== vehicle ============================== -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="180.0"/>
      <!-- solid box 1.5 x 1.0 x 1.0 m: I = m/12 (b^2 + c^2) -->
      <inertia ixx="30.0" ixy="0" ixz="0" iyy="48.75" iyz="0" izz="48.75"/>
    </inertial>

    <!-- lower hull: cylinder along x (URDF cylinders lie along z: pitch by pi/2) -->
    <visual name="lower_hull">
      <origin xyz="-0.049 0 0.361" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.54"/></geometry>
      <material name="hull_yellow"><color rgba="0.95 0.75 0.1 1"/></material>
    </visual>
    <collision name="lower_hull">
      <origin xyz="-0.049 0 0.361" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.54"/></geometry>
    </collision>

    <!-- port upper hull -->
    <visual name="port_hull">
      <origin xyz="-0.049 -0.35 -0.339" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.50"/></geometry>
      <material name="hull_yellow"><color rgba="0.95 0.75 0.1 1"/></material>
    </visual>
    <collision name="port_hull">
      <origin xyz="-0.049 -0.35 -0.339" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.50"/></geometry>
    </collision>

    <!-- starboard upper hull -->
    <visual name="starboard_hull">
      <origin xyz="-0.049 0.35 -0.339" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.50"/></geometry>
      <material name="hull_yellow"><color rgba="0.95 0.75 0.1 1"/></material>
    </visual>
    <collision name="starboard_hull">
      <origin xyz="-0.049 0.35 -0.339" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.154" length="1.50"/></geometry>
    </collision>

    <!-- stern T-bar (x = -0.299): vertical bar z in [-0.339, 0.214], crossbar at z = -0.339 -->
    <visual name="stern_tbar_vertical">
      <origin xyz="-0.299 0 -0.0625" rpy="0 0 0"/>
      <geometry><box size="0.04 0.10 0.553"/></geometry>
      <material name="frame_grey"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
    <collision name="stern_tbar_vertical">
      <origin xyz="-0.299 0 -0.0625" rpy="0 0 0"/>
      <geometry><box size="0.04 0.10 0.553"/></geometry>
    </collision>
    <visual name="stern_tbar_cross">
      <origin xyz="-0.299 0 -0.339" rpy="0 0 0"/>
      <geometry><box size="0.04 0.70 0.06"/></geometry>
      <material name="frame_grey"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
    <collision name="stern_tbar_cross">
      <origin xyz="-0.299 0 -0.339" rpy="0 0 0"/>
      <geometry><box size="0.04 0.70 0.06"/></geometry>
    </collision>

    <!-- bow T-bar (x = 0.251) -->
    <visual name="bow_tbar_vertical">
      <origin xyz="0.251 0 -0.0625" rpy="0 0 0"/>
      <geometry><box size="0.04 0.10 0.553"/></geometry>
      <material name="frame_grey"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
    <collision name="bow_tbar_vertical">
      <origin xyz="0.251 0 -0.0625" rpy="0 0 0"/>
      <geometry><box size="0.04 0.10 0.553"/></geometry>
    </collision>
    <visual name="bow_tbar_cross">
      <origin xyz="0.251 0 -0.339" rpy="0 0 0"/>
      <geometry><box size="0.04 0.70 0.06"/></geometry>
      <material name="frame_grey"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
    <collision name="bow_tbar_cross">
      <origin xyz="0.251 0 -0.339" rpy="0 0 0"/>
      <geometry><box size="0.04 0.70 0.06"/></geometry>
    </collision>

    <!-- antenna mast on the port hull: z from -0.339 (hull axis) up to -0.77 -->
    <visual name="antenna">
      <origin xyz="-0.539 -0.35 -0.5545" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.431"/></geometry>
      <material name="antenna_black"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision name="antenna">
      <origin xyz="-0.539 -0.35 -0.5545" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.431"/></geometry>
    </collision>
  </link>

  <!-- ============================== arm ============================== -->
  <joint name="arm_mount" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base"/>
    <origin xyz="0.74 0 0.372" rpy="0 0 0"/>
  </joint>

  <link name="arm_base">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00093" ixy="0" ixz="0" iyy="0.00093" iyz="0" izz="0.00125"/>
    </inertial>
    <!-- mount flange above the slew joint: cylinder along z, z in [-0.06, 0] -->
    <visual name="mount_flange">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.06"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="mount_flange">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.06"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="arm_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.43" upper="1.54" effort="30.0" velocity="0.8"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.05325 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00213" ixy="0" ixz="0" iyy="0.00686" iyz="0" izz="0.00686"/>
    </inertial>
    <!-- slew housing to the shoulder: box x in [-0.04, 0.1465] -->
    <visual name="slew_body">
      <origin xyz="0.05325 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1865 0.08 0.08"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="slew_body">
      <origin xyz="0.05325 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1865 0.08 0.08"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.1065 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.10" upper="1.45" effort="30.0" velocity="0.8"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.11666 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0020" ixy="0" ixz="0" iyy="0.01234" iyz="0" izz="0.01234"/>
    </inertial>
    <!-- upper arm: cylinder along x, x in [0, 0.23332] -->
    <visual name="upper_arm">
      <origin xyz="0.11666 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.23332"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="upper_arm">
      <origin xyz="0.11666 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.23332"/></geometry>
    </collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.23332 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.22" upper="0.645" effort="20.0" velocity="0.8"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.06 0 0.07" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0080" ixy="0" ixz="0" iyy="0.0100" iyz="0" izz="0.0030"/>
    </inertial>
    <!-- forearm, an L: x in [0, 0.103] at z = 0, then z in [0, 0.201] at x = 0.103 -->
    <visual name="elbow">
      <origin xyz="0.0515 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.103"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="elbow">
      <origin xyz="0.0515 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.103"/></geometry>
    </collision>
    <visual name="forearm">
      <origin xyz="0.103 0 0.1005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.201"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="forearm">
      <origin xyz="0.103 0 0.1005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.201"/></geometry>
    </collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.103 0 0.201" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="10.0" velocity="0.8"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00017" ixy="0" ixz="0" iyy="0.00017" iyz="0" izz="0.00031"/>
    </inertial>
    <!-- wrist flange: cylinder along z, z in [0, 0.02] -->
    <visual name="wrist_flange">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
      <material name="arm_grey"><color rgba="0.35 0.35 0.4 1"/></material>
    </visual>
    <collision name="wrist_flange">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
    </collision>
  </link>

  <!-- force/torque sensor between the wrist flange and the end_effector frame -->
  <joint name="ft_sensor_mount" type="fixed">
    <parent link="link4"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
  </joint>

  <link name="ft_sensor">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00014" ixy="0" ixz="0" iyy="0.00014" iyz="0" izz="0.00024"/>
    </inertial>
    <!-- z in [0, 0.03] of this frame = [0.02, 0.05] of link4 -->
    <visual name="ft_body">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="ft_blue"><color rgba="0.2 0.3 0.7 1"/></material>
    </visual>
    <collision name="ft_body">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
    </collision>
  </link>

  <!-- end_effector: the F/T sensor frame, 0.05 m along link4's z -->
  <joint name="end_effector_joint" type="fixed">
    <parent link="link4"/>
    <child link="end_effector"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>

  <link name="end_effector"/>

  <!-- jaw: base z in [0, 0.075] and two fingers z in [0.075, 0.166] of end_effector -->
  <joint name="jaw_mount" type="fixed">
    <parent link="end_effector"/>
    <child link="jaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="jaw">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.0010" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.0006"/>
    </inertial>
    <visual name="jaw_base">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.05 0.09 0.075"/></geometry>
      <material name="jaw_dark"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <collision name="jaw_base">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.05 0.09 0.075"/></geometry>
    </collision>
    <visual name="finger_port">
      <origin xyz="0 -0.03 0.1205" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.091"/></geometry>
      <material name="jaw_dark"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <collision name="finger_port">
      <origin xyz="0 -0.03 0.1205" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.091"/></geometry>
    </collision>
    <visual name="finger_starboard">
      <origin xyz="0 0.03 0.1205" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.091"/></geometry>
      <material name="jaw_dark"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <collision name="finger_starboard">
      <origin xyz="0 0.03 0.1205" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.091"/></geometry>
    </collision>
  </link>

  <!-- tool: jaw tip, 0.166 m along +z (down) of end_effector -->
  <joint name="tool_joint" type="fixed">
    <parent link="end_effector"/>
    <child link="tool"/>
    <origin xyz="0 0 0.166" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
