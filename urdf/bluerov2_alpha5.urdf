<?xml version="1.0"?>
<!--
  A BlueROV2-Heavy-class vehicle with a 4-DOF Reach-Alpha-5-class arm, built for tpqp from
  primitive shapes only.

  Written from published figures (/work/shared/reference/bluerov2_alpha5_facts.md); no vendor
  xacro or mesh is copied. Frames are NED like the GIRONA 500's: base_link at the vehicle
  centre, x forward, y starboard, z down. No world joint: tpqp.robot.Robot adds the base joint
  (planar4: x, y, z, yaw).

  Vehicle: 0.457 m long, 0.575 m wide (across the vertical thruster guards), 0.254 m high;
  11.5 kg. Parts: two side panels, a buoyancy block on top, the electronics tube with the
  camera dome at the bow (0.21 m ahead), a battery tube under it, four vertical thrusters near
  (x +-0.12, y +-0.22) and four vectored horizontal ones near (x +-0.14, y +-0.09).

  Arm: the standard DH parameters of the Reach Alpha 5 datasheet, T_i = Rz(q_i + off_i)
  Tz(d_i) Tx(a_i) Rx(alpha_i):
    1 (slew)       d = 0.0462, a = 0.020, alpha = pi/2
    2 (shoulder)   a = 0.1507, off = atan(40/145.3) = 0.268638 rad
    3 (elbow)      a = 0.020, alpha = -pi/2
    4 (wrist_roll) d = -0.180
  Each URDF joint rotates its link about z; the fixed part of a DH row, Rz(off_i) Tz(d_i)
  Tx(a_i) Rx(alpha_i), is the origin of the next joint (rpy = (alpha_i, 0, off_i), xyz =
  (a_i cos off_i, a_i sin off_i, d_i)). `wrist_end` is DH frame 4; `alpha_base` is DH frame 0,
  mounted under the front at (0.24, -0.10, 0.03) (NED: 3 cm below the centre) with z0 (the slew
  axis) forward and x0 down. `end_effector` is `wrist_end` turned by pi about x so that its z
  points out of the wrist, as on the GIRONA 500; the jaw reaches 0.07 m beyond it, to `tool`.
  Joint ranges [0, 6.10], [0, 3.49], [0, 3.22], [0, 3.22] rad; 0.5 rad/s for the slew and 1.0
  rad/s for the others. Link masses 0.23 (base), 0.16, 0.38, 0.14 (forearm and wrist, half each) and 0.36 (jaw) kg.
  Tubes of the arm are 40 mm across (r = 0.02 m).
-->
<robot name="bluerov2_alpha5">

  <!-- ============================== vehicle ============================== -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="11.5"/>
      <!-- solid box 0.457 x 0.575 x 0.254 m: I = m/12 (b^2 + c^2) -->
      <inertia ixx="0.3787" ixy="0" ixz="0" iyy="0.2620" iyz="0" izz="0.5170"/>
    </inertial>

    <visual name="panel_port">
      <origin xyz="0 -0.16 0" rpy="0 0 0"/>
      <geometry><box size="0.457 0.012 0.254"/></geometry>
      <material name="frame_black"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <collision name="panel_port">
      <origin xyz="0 -0.16 0" rpy="0 0 0"/>
      <geometry><box size="0.457 0.012 0.254"/></geometry>
    </collision>
    <visual name="panel_starboard">
      <origin xyz="0 0.16 0" rpy="0 0 0"/>
      <geometry><box size="0.457 0.012 0.254"/></geometry>
      <material name="frame_black"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <collision name="panel_starboard">
      <origin xyz="0 0.16 0" rpy="0 0 0"/>
      <geometry><box size="0.457 0.012 0.254"/></geometry>
    </collision>

    <!-- buoyancy block on top: z in [-0.127, -0.037] -->
    <visual name="buoyancy">
      <origin xyz="0 0 -0.082" rpy="0 0 0"/>
      <geometry><box size="0.40 0.308 0.09"/></geometry>
      <material name="foam_blue"><color rgba="0.1 0.35 0.8 1"/></material>
    </visual>
    <collision name="buoyancy">
      <origin xyz="0 0 -0.082" rpy="0 0 0"/>
      <geometry><box size="0.40 0.308 0.09"/></geometry>
    </collision>

    <!-- electronics tube along x, x in [-0.18, 0.18], and the camera dome at its bow -->
    <visual name="electronics_tube">
      <origin xyz="0 0 0.015" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.36"/></geometry>
      <material name="tube_clear"><color rgba="0.75 0.8 0.85 1"/></material>
    </visual>
    <collision name="electronics_tube">
      <origin xyz="0 0 0.015" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.36"/></geometry>
    </collision>
    <visual name="camera_dome">
      <origin xyz="0.18 0 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
      <material name="tube_clear"><color rgba="0.75 0.8 0.85 1"/></material>
    </visual>
    <collision name="camera_dome">
      <origin xyz="0.18 0 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
    </collision>

    <!-- battery tube under it: z up to 0.125 -->
    <visual name="battery_tube">
      <origin xyz="-0.02 0 0.09" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.25"/></geometry>
      <material name="tube_clear"><color rgba="0.75 0.8 0.85 1"/></material>
    </visual>
    <collision name="battery_tube">
      <origin xyz="-0.02 0 0.09" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.25"/></geometry>
    </collision>

    <!-- vertical thruster guards (axis z), reaching y = +-0.2875 -->
    <visual name="thruster_vfp">
      <origin xyz="0.12 -0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_vfp">
      <origin xyz="0.12 -0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_vfs">
      <origin xyz="0.12 0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_vfs">
      <origin xyz="0.12 0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_vap">
      <origin xyz="-0.12 -0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_vap">
      <origin xyz="-0.12 -0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_vas">
      <origin xyz="-0.12 0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_vas">
      <origin xyz="-0.12 0.22 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0675" length="0.08"/></geometry>
    </collision>

    <!-- horizontal thrusters, axes at +-45 degrees in the horizontal plane -->
    <visual name="thruster_hfp">
      <origin xyz="0.14 -0.09 0.07" rpy="0 1.5707963267948966 -0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_hfp">
      <origin xyz="0.14 -0.09 0.07" rpy="0 1.5707963267948966 -0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_hfs">
      <origin xyz="0.14 0.09 0.07" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_hfs">
      <origin xyz="0.14 0.09 0.07" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_hap">
      <origin xyz="-0.14 -0.09 0.07" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_hap">
      <origin xyz="-0.14 -0.09 0.07" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
    </collision>
    <visual name="thruster_has">
      <origin xyz="-0.14 0.09 0.07" rpy="0 1.5707963267948966 -0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
      <material name="thruster_grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
    <collision name="thruster_has">
      <origin xyz="-0.14 0.09 0.07" rpy="0 1.5707963267948966 -0.7853981633974483"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="camera_mount" type="fixed">
    <parent link="base_link"/>
    <child link="camera"/>
    <origin xyz="0.21 0 0.015" rpy="0 0 0"/>
  </joint>
  <link name="camera"/>

  <!-- ============================== arm ============================== -->
  <!-- DH frame 0: z0 (slew axis) forward, x0 down, y0 to port -->
  <joint name="arm_mount" type="fixed">
    <parent link="base_link"/>
    <child link="alpha_base"/>
    <origin xyz="0.24 -0.10 0.03" rpy="3.141592653589793 -1.5707963267948966 0"/>
  </joint>

  <link name="alpha_base">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="0.23"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="0.00005"/>
    </inertial>
    <!-- base housing behind the slew joint: z0 in [-0.08, 0] -->
    <visual name="base_housing">
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.08"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="base_housing">
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="slew" type="revolute">
    <parent link="alpha_base"/>
    <child link="alpha_link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="6.10" effort="9.0" velocity="0.5"/>
  </joint>

  <link name="alpha_link1">
    <inertial>
      <origin xyz="0 0 0.0231" rpy="0 0 0"/>
      <mass value="0.16"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00003"/>
    </inertial>
    <!-- slew tube: z in [0, 0.0462] -->
    <visual name="slew_tube">
      <origin xyz="0 0 0.0231" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.0462"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="slew_tube">
      <origin xyz="0 0 0.0231" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.0462"/></geometry>
    </collision>
    <!-- shoulder housing about the shoulder axis (y of this frame) at (0.02, 0, 0.0462) -->
    <visual name="shoulder_housing">
      <origin xyz="0.02 0 0.0462" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="shoulder_housing">
      <origin xyz="0.02 0 0.0462" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="alpha_link1"/>
    <child link="alpha_link2"/>
    <origin xyz="0.02 0 0.0462" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.49" effort="9.0" velocity="1.0"/>
  </joint>

  <link name="alpha_link2">
    <inertial>
      <origin xyz="0.0727 0.0200 0" rpy="0 0 0"/>
      <mass value="0.38"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0008"/>
    </inertial>
    <!-- upper arm, an L: a tube x in [0, 0.1453], then the 40 mm elbow bracket along y;
         the elbow axis is at (0.1453, 0.0400, 0) = 0.1507 (cos off, sin off, 0) -->
    <visual name="upper_arm">
      <origin xyz="0.07265 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1453"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="upper_arm">
      <origin xyz="0.07265 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1453"/></geometry>
    </collision>
    <visual name="elbow_bracket">
      <origin xyz="0.1453 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.08 0.04"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="elbow_bracket">
      <origin xyz="0.1453 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.08 0.04"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="alpha_link2"/>
    <child link="alpha_link3"/>
    <origin xyz="0.145294882 0.039998591 0" rpy="0 0 0.2686381238870493"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.22" effort="9.0" velocity="1.0"/>
  </joint>

  <link name="alpha_link3">
    <inertial>
      <origin xyz="0.02 -0.06 0" rpy="0 0 0"/>
      <mass value="0.07"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.00003" iyz="0" izz="0.0002"/>
    </inertial>
    <!-- elbow block, then the forearm along -y (the wrist axis), y in [-0.12, 0] -->
    <visual name="elbow_block">
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.04 0.04"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="elbow_block">
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.04 0.04"/></geometry>
    </collision>
    <visual name="forearm">
      <origin xyz="0.02 -0.06 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.12"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="forearm">
      <origin xyz="0.02 -0.06 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="wrist_roll" type="revolute">
    <parent link="alpha_link3"/>
    <child link="alpha_link4"/>
    <origin xyz="0.02 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.22" effort="3.0" velocity="1.0"/>
  </joint>

  <link name="alpha_link4">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="0.07"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00003"/>
    </inertial>
    <!-- wrist: z in [-0.18, -0.12] (the wrist points along -z) -->
    <visual name="wrist">
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.06"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="wrist">
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- DH frame 4: the end of the wrist -->
  <joint name="wrist_end_joint" type="fixed">
    <parent link="alpha_link4"/>
    <child link="wrist_end"/>
    <origin xyz="0 0 -0.18" rpy="0 0 0"/>
  </joint>
  <link name="wrist_end"/>

  <!-- end_effector: wrist_end with z out of the wrist -->
  <joint name="end_effector_joint" type="fixed">
    <parent link="wrist_end"/>
    <child link="end_effector"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 0 0"/>
  </joint>
  <link name="end_effector"/>

  <!-- jaw: base z in [0, 0.02] and two fingers z in [0.02, 0.07] of end_effector -->
  <joint name="jaw_mount" type="fixed">
    <parent link="end_effector"/>
    <child link="jaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="jaw">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.36"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.00005"/>
    </inertial>
    <visual name="jaw_base">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.02"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="jaw_base">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.02"/></geometry>
    </collision>
    <visual name="finger_port">
      <origin xyz="0 -0.0115 0.045" rpy="0 0 0"/>
      <geometry><box size="0.012 0.008 0.05"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="finger_port">
      <origin xyz="0 -0.0115 0.045" rpy="0 0 0"/>
      <geometry><box size="0.012 0.008 0.05"/></geometry>
    </collision>
    <visual name="finger_starboard">
      <origin xyz="0 0.0115 0.045" rpy="0 0 0"/>
      <geometry><box size="0.012 0.008 0.05"/></geometry>
      <material name="arm_black"><color rgba="0.1 0.1 0.12 1"/></material>
    </visual>
    <collision name="finger_starboard">
      <origin xyz="0 0.0115 0.045" rpy="0 0 0"/>
      <geometry><box size="0.012 0.008 0.05"/></geometry>
    </collision>
  </link>

  <!-- tool: the jaw tip, 0.07 m along +z of end_effector -->
  <joint name="tool_joint" type="fixed">
    <parent link="end_effector"/>
    <child link="tool"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
