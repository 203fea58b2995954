<?xml version="1.0"?>
<!--
  UR5 (CB3) with a plain parallel-jaw gripper, written by us from public facts
  (shared/docs/robots.md): the common ROS link layout (base_link .. wrist_3_link, flange,
  tool0), joint origins exactly as its table gives, UR5 limits and link masses, primitive
  collision geometry (cylinders with the radii/lengths others use). No meshes.

  Frames:
  - base_link: the mount. The ROS description's fixed base_link -> base_link_inertia rotation
    (0, 0, pi) is kept (the joint table of robots.md starts below it; without it the check
    values come out with x and y negated). `base` is the controller's base frame
    (base_link rotated by pi about z).
  - tool0: the tool frame of the UR controller (on the flange, z out of the flange).
    Check values (tool0 in base_link): q = 0 -> p = (0.81725, 0.19145, -0.005491),
    R = [[-1,0,0],[0,0,1],[0,1,0]].
  - grasp_link: the gripping frame, 0.065 along tool0's z (the middle of the finger pads),
    same orientation as tool0; the jaw closes along its y axis.

  Gripper: gripper_base (palm box 0.06 x 0.10 x 0.04 on tool0), two box fingers
  (0.022 x 0.008 x 0.05) on one prismatic coordinate: left_finger_joint (0 .. 0.0425 m,
  85 mm stroke in all), right_finger_joint mimics it. q has 7 entries: the 6 arm joints, then
  the jaw.

  Inertia tensors are those of uniform cylinders/boxes of the link mass (approximate).
-->
<robot name="ur5">
  <!-- The mount (the ROS base_link). -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.004433333333333" ixy="0" ixz="0" iyy="0.004433333333333" iyz="0" izz="0.0072"/>
    </inertial>
    <collision name="base">
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <!-- The controller's base frame: x and y of base_link negated. -->
  <link name="base"/>
  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/>
    <child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <link name="base_link_inertia"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.089 0" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.014972358333333" ixy="0" ixz="0" iyy="0.01040625" iyz="0" izz="0.014972358333333"/>
    </inertial>
    <collision name="shoulder">
      <origin xyz="0 -0.089 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.075" length="0.178"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.13585" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.0151074" ixy="0" ixz="0" iyy="0.133885835416667" iyz="0" izz="0.133885835416667"/>
    </inertial>
    <collision name="upper_arm">
      <origin xyz="-0.2125 0 0.13585" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.06" length="0.425"/></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.196125 0 0.01615" rpy="0 0 0"/>
      <mass value="2.33"/>
      <inertia ixx="0.004194" ixy="0" ixz="0" iyy="0.03197149546875" iyz="0" izz="0.03197149546875"/>
    </inertial>
    <collision name="forearm">
      <origin xyz="-0.196125 0 0.01615" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.06" length="0.39225"/></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0.10915" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.047325 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.002013889583333" ixy="0" ixz="0" iyy="0.0021942" iyz="0" izz="0.002013889583333"/>
    </inertial>
    <collision name="wrist_1">
      <origin xyz="0 -0.047325 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.06" length="0.095"/></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.09465 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.04115 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.001831039583333" ixy="0" ixz="0" iyy="0.0021942" iyz="0" izz="0.001831039583333"/>
    </inertial>
    <collision name="wrist_2">
      <origin xyz="0 0.04115 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.06" length="0.085"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0823 0" rpy="1.570796326794897 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 -0.01525" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="8.0624758333e-05" ixy="0" ixz="0" iyy="8.0624758333e-05" iyz="0" izz="0.0001321171875"/>
    </inertial>
    <collision name="wrist_3">
      <origin xyz="0 0 -0.01525" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0305"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.570796326794897 -1.570796326794897"/>
  </joint>
  <!-- The flange (x out of the flange, ROS convention). -->
  <link name="flange"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 1.570796326794897"/>
  </joint>
  <!-- tool0: the tool frame (z out of the flange). -->
  <link name="tool0"/>
  <!-- The gripper sits on tool0. -->
  <joint name="gripper_mount_joint" type="fixed">
    <parent link="tool0"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000773333333333" ixy="0" ixz="0" iyy="0.000346666666667" iyz="0" izz="0.000906666666667"/>
    </inertial>
    <collision name="palm">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.1 0.04"/></geometry>
    </collision>
  </link>
  <!-- The jaw: q = opening of each finger from the centre plane (0 closed, 0.0425 open); -->
  <joint name="left_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0425" velocity="0.1" effort="100"/>
  </joint>
  <link name="left_finger">
    <inertial>
      <origin xyz="0 0.004 0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.0683333333e-05" ixy="0" ixz="0" iyy="1.2433333333e-05" iyz="0" izz="2.283333333e-06"/>
    </inertial>
    <collision name="pad">
      <origin xyz="0 0.004 0.025" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.05"/></geometry>
    </collision>
  </link>
  <!-- The right finger mirrors the left one (mimic). -->
  <joint name="right_finger_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.0425" velocity="0.1" effort="100"/>
    <mimic joint="left_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="right_finger">
    <inertial>
      <origin xyz="0 -0.004 0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.0683333333e-05" ixy="0" ixz="0" iyy="1.2433333333e-05" iyz="0" izz="2.283333333e-06"/>
    </inertial>
    <collision name="pad">
      <origin xyz="0 -0.004 0.025" rpy="0 0 0"/>
      <geometry><box size="0.022 0.008 0.05"/></geometry>
    </collision>
  </link>
  <joint name="grasp_joint" type="fixed">
    <parent link="gripper_base"/>
    <child link="grasp_link"/>
    <origin xyz="0 0 0.065" rpy="0 0 0"/>
  </joint>
  <link name="grasp_link"/>
</robot>
