<?xml version="1.0"?>
<!--
  Barrett WAM, 7 DOF, with a simple two-finger hand, written by us from the Spong DH table of
  shared/docs/robots.md (a, alpha, d, position limits and link masses from there; velocity
  and effort limits are our placeholders, not the manual's). Primitive collision geometry
  (capsules, spheres, cylinders of plausible size), no meshes.

  DH to URDF: link i is the frame after joint i's rotation Rz(theta_i) (so link i's frame is
  DH frame i-1 turned by theta_i); joint i+1's origin holds the fixed part of DH row i,
  Tz(d_i) Tx(a_i) Rx(alpha_i) = xyz (a_i, 0, d_i), rpy (alpha_i, 0, 0). Every axis is z.

  Frames:
  - base_link: the base mount.
  - dh_base: the DH base frame (the shoulder origin), 0.346 above the mount.
  - flange: DH frame 7 (the wrist's output flange). Check values, flange in dh_base:
    q = 0 -> p = (0, 0, 0.91), R = I; q4 = pi/2 -> p = (0.405, 0, 0.595),
    R = [[0,0,1],[0,1,0],[-1,0,0]].
  - tool frame / grasp_link: the hand base sits on the flange (gripper_base = flange); the
    grasp frame is 0.12 along the flange's z (as the BarrettHand's), same orientation; the
    jaw closes along its y axis.

  Hand: palm cylinder r 0.045, 0.08 long on the flange, two box fingers (0.022 x 0.008 x 0.06)
  from z = 0.08 on one prismatic coordinate: left_finger_joint (0 .. 0.05 m),
  right_finger_joint mimics it. q has 8 entries: the 7 arm joints, then the jaw.

  Inertia tensors are those of uniform shapes of the link mass (approximate).
-->
<robot name="wam7">
  <!-- The base mount. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.173" rpy="0 0 0"/>
      <mass value="9.97"/>
      <inertia ixx="0.124389043333333" ixy="0" ixz="0" iyy="0.124389043333333" iyz="0" izz="0.04985"/>
    </inertial>
    <collision name="base">
      <origin xyz="0 0 0.173" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.346"/></geometry>
    </collision>
  </link>
  <joint name="dh_base_joint" type="fixed">
    <parent link="base_link"/>
    <child link="dh_base"/>
    <origin xyz="0 0 0.346" rpy="0 0 0"/>
  </joint>
  <!-- The DH base frame (shoulder origin). -->
  <link name="dh_base"/>
  <joint name="joint1" type="revolute">
    <parent link="dh_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" velocity="2" effort="60"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="8.3936"/>
      <inertia ixx="0.048347136" ixy="0" ixz="0" iyy="0.048347136" iyz="0" izz="0.048347136"/>
    </inertial>
    <collision name="link1">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.12"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="2" effort="60"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.8487"/>
      <inertia ixx="0.0193948" ixy="0" ixz="0" iyy="0.0193948" iyz="0" izz="0.0193948"/>
    </inertial>
    <collision name="link2">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" velocity="2" effort="45"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.0225 0 0.275" rpy="0 0 0"/>
      <mass value="1.7251"/>
      <inertia ixx="0.045039485833333" ixy="0" ixz="0" iyy="0.045039485833333" iyz="0" izz="0.00310518"/>
    </inertial>
    <collision name="link3">
      <origin xyz="0.0225 0 0.275" rpy="0 0.08163634212907 0"/>
      <geometry><capsule radius="0.06" length="0.55"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.045 0 0.55" rpy="-1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="3.1" velocity="2" effort="30"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0824"/>
      <inertia ixx="0.004081504" ixy="0" ixz="0" iyy="0.004081504" iyz="0" izz="0.004081504"/>
    </inertial>
    <collision name="link4">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="-0.045 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.76" upper="1.24" velocity="3" effort="10"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="0.3067"/>
      <inertia ixx="0.001752662708333" ixy="0" ixz="0" iyy="0.001752662708333" iyz="0" izz="0.00031053375"/>
    </inertial>
    <collision name="link5">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.3" rpy="-1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" velocity="3" effort="10"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4278"/>
      <inertia ixx="0.0004278" ixy="0" ixz="0" iyy="0.0004278" iyz="0" izz="0.0004278"/>
    </inertial>
    <collision name="link6">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="3" effort="3"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.0557"/>
      <inertia ixx="4.4908125e-05" ixy="0" ixz="0" iyy="4.4908125e-05" iyz="0" izz="5.639625e-05"/>
    </inertial>
    <collision name="link7">
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="flange_joint" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
  <!-- DH frame 7: the flange. -->
  <link name="flange"/>
  <!-- The hand base sits on the flange. -->
  <joint name="gripper_mount_joint" type="fixed">
    <parent link="flange"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001039583333333" ixy="0" ixz="0" iyy="0.001039583333333" iyz="0" izz="0.0010125"/>
    </inertial>
    <collision name="palm">
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
    </collision>
  </link>
  <!-- The jaw: q = opening of each finger from the centre plane (0 closed, 0.05 open); -->
  <joint name="left_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.05" velocity="0.1" effort="100"/>
  </joint>
  <link name="left_finger">
    <inertial>
      <origin xyz="0 0.004 0.03" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.5266666667e-05" ixy="0" ixz="0" iyy="1.7016666667e-05" iyz="0" izz="2.283333333e-06"/>
    </inertial>
    <collision name="pad">
      <origin xyz="0 0.004 0.03" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.06"/></geometry>
    </collision>
  </link>
  <!-- The right finger mirrors the left one (mimic). -->
  <joint name="right_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.05" velocity="0.1" effort="100"/>
    <mimic joint="left_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="right_finger">
    <inertial>
      <origin xyz="0 -0.004 0.03" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.5266666667e-05" ixy="0" ixz="0" iyy="1.7016666667e-05" iyz="0" izz="2.283333333e-06"/>
    </inertial>
    <collision name="pad">
      <origin xyz="0 -0.004 0.03" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.06"/></geometry>
    </collision>
  </link>
  <joint name="grasp_joint" type="fixed">
    <parent link="gripper_base"/>
    <child link="grasp_link"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="grasp_link"/>
</robot>
