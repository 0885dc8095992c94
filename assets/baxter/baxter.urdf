<?xml version="1.0"?>
<!--
  Baxter (Rethink Robotics): torso mount, right arm s0..w2 and the electric gripper with narrow extended
  fingers. Joint origins, axes, limits, damping, masses and inertias follow the published
  baxter_description 1.2.0 numbers; collision geometry is primitives only. Cylinders are read by SimTwin
  as capsules of the same radius whose caps stay inside the cylinder's length (URDF 1.0 has no capsule).
  The finger masses are not published: 0.02 kg each, the inertia of a solid pad box (an assumption).
-->
<robot name="baxter">
  <link name="base">
    <collision>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.6"/></geometry>
    </collision>
  </link>

  <joint name="right_torso_arm_mount" type="fixed">
    <parent link="base"/>
    <child link="right_arm_mount"/>
    <origin xyz="0.024645 -0.219645 0.118588" rpy="0 0 -0.7854"/>
  </joint>
  <link name="right_arm_mount"/>

  <joint name="right_s0" type="revolute">
    <parent link="right_arm_mount"/>
    <child link="right_upper_shoulder"/>
    <origin xyz="0.055695 0 0.011038" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.70168" upper="1.70168" effort="50.0" velocity="1.5"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_upper_shoulder">
    <inertial>
      <origin xyz="0.01783 0.00086 0.19127" rpy="0 0 0"/>
      <mass value="5.70044"/>
      <inertia ixx="0.04709102" ixy="0.00012788" ixz="0.00614870" iyy="0.03766976" iyz="0.00078087" izz="0.03595988"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.27"/></geometry>
    </collision>
  </link>

  <joint name="right_s1" type="revolute">
    <parent link="right_upper_shoulder"/>
    <child link="right_lower_shoulder"/>
    <origin xyz="0.069 0 0.27035" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.147" upper="1.047" effort="50.0" velocity="1.5"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_lower_shoulder">
    <inertial>
      <origin xyz="0.06845 0.00269 -0.00529" rpy="0 0 0"/>
      <mass value="3.22698"/>
      <inertia ixx="0.01175209" ixy="-0.00030096" ixz="0.00207676" iyy="0.02788598" iyz="-0.00018822" izz="0.02078749"/>
    </inertial>
    <collision>
      <origin xyz="0.051 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.06" length="0.102"/></geometry>
    </collision>
  </link>

  <joint name="right_e0" type="revolute">
    <parent link="right_lower_shoulder"/>
    <child link="right_upper_elbow"/>
    <origin xyz="0.102 0 0" rpy="1.57079632679 0 1.57079632679"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05418" upper="3.05418" effort="50.0" velocity="1.5"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_upper_elbow">
    <inertial>
      <origin xyz="-0.00276 0.00132 0.18086" rpy="0 0 0"/>
      <mass value="4.31272"/>
      <inertia ixx="0.02661734" ixy="0.00029271" ixz="0.00392190" iyy="0.02844355" iyz="0.00108389" izz="0.01248008"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.131" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.262"/></geometry>
    </collision>
  </link>

  <joint name="right_e1" type="revolute">
    <parent link="right_upper_elbow"/>
    <child link="right_lower_elbow"/>
    <origin xyz="0.069 0 0.26242" rpy="-1.57079632679 -1.57079632679 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.05" upper="2.618" effort="50.0" velocity="1.5"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_lower_elbow">
    <inertial>
      <origin xyz="0.02611 0.00159 -0.01117" rpy="0 0 0"/>
      <mass value="2.07206"/>
      <inertia ixx="0.00711583" ixy="0.00036036" ixz="0.00074595" iyy="0.01318228" iyz="-0.00019663" izz="0.00926852"/>
    </inertial>
    <collision>
      <origin xyz="0.052 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.06" length="0.104"/></geometry>
    </collision>
  </link>

  <joint name="right_w0" type="revolute">
    <parent link="right_lower_elbow"/>
    <child link="right_upper_forearm"/>
    <origin xyz="0.10359 0 0" rpy="1.57079632679 0 1.57079632679"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.059" upper="3.059" effort="15.0" velocity="4.0"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_upper_forearm">
    <inertial>
      <origin xyz="-0.00168 0.0046 0.13952" rpy="0 0 0"/>
      <mass value="2.24665"/>
      <inertia ixx="0.01667743" ixy="0.00018404" ixz="0.00018658" iyy="0.01675457" iyz="-0.00064732" izz="0.00374631"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.27"/></geometry>
    </collision>
  </link>

  <joint name="right_w1" type="revolute">
    <parent link="right_upper_forearm"/>
    <child link="right_lower_forearm"/>
    <origin xyz="0.01 0 0.2707" rpy="-1.57079632679 -1.57079632679 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="2.094" effort="15.0" velocity="4.0"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_lower_forearm">
    <inertial>
      <origin xyz="0.06041 0.00697 0.006" rpy="0 0 0"/>
      <mass value="1.60979"/>
      <inertia ixx="0.00387607" ixy="-0.00044385" ixz="-0.00021115" iyy="0.00700538" iyz="0.00015348" izz="0.00552755"/>
    </inertial>
    <collision>
      <origin xyz="0.058 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.06" length="0.116"/></geometry>
    </collision>
  </link>

  <joint name="right_w2" type="revolute">
    <parent link="right_lower_forearm"/>
    <child link="right_wrist"/>
    <origin xyz="0.115975 0 0" rpy="1.57079632679 0 1.57079632679"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.059" upper="3.059" effort="15.0" velocity="4.0"/>
    <dynamics damping="0.7" friction="0.0"/>
  </joint>
  <link name="right_wrist">
    <inertial>
      <origin xyz="0.00198 0.00125 0.01855" rpy="0 0 0"/>
      <mass value="0.35093"/>
      <inertia ixx="0.00025289" ixy="0.00000575" ixz="-0.00000159" iyy="0.00026886" iyz="-0.00000520" izz="0.00030741"/>
    </inertial>
  </link>

  <joint name="right_hand" type="fixed">
    <parent link="right_wrist"/>
    <child link="right_hand"/>
    <origin xyz="0 0 0.11355" rpy="0 0 0"/>
  </joint>
  <link name="right_hand">
    <inertial>
      <origin xyz="0.01093 0.00042 -0.01532" rpy="0 0 0"/>
      <mass value="0.19125"/>
      <inertia ixx="0.00017588" ixy="0.00000147" ixz="0.00002436" iyy="0.00021166" iyz="0.00000173" izz="0.00023745"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="right_gripper_base" type="fixed">
    <parent link="right_hand"/>
    <child link="right_gripper_base"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
  </joint>
  <link name="right_gripper_base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="2e-8" ixy="0" ixz="0" iyy="3e-8" iyz="0" izz="2e-8"/>
    </inertial>
    <!-- The palm: the face between the fingers, 25 mm above the gripper base. -->
    <collision name="palm">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.04 0.1 0.03"/></geometry>
    </collision>
  </link>

  <joint name="right_endpoint" type="fixed">
    <parent link="right_gripper_base"/>
    <child link="right_gripper"/>
    <origin xyz="0 0 0.1327" rpy="0 0 0"/>
  </joint>
  <link name="right_gripper"/>

  <!-- Electric gripper: 0 is closed (inner gap 18 mm), 0.020833 m open (gap 60 mm). -->
  <joint name="right_gripper_l_finger_joint" type="prismatic">
    <parent link="right_gripper_base"/>
    <child link="right_gripper_l_finger"/>
    <origin xyz="0 -0.0015 0.02" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.020833" effort="20.0" velocity="5.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="right_gripper_l_finger">
    <inertial>
      <origin xyz="0 0.01725 0.0615" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.1472e-5" ixy="0" ixz="0" iyy="2.1335e-5" iyz="0" izz="4.704e-7"/>
    </inertial>
    <collision name="l_finger_pad">
      <origin xyz="0 0.01725 0.0615" rpy="0 0 0"/>
      <geometry><box size="0.01 0.0135 0.1127"/></geometry>
    </collision>
  </link>

  <joint name="right_gripper_r_finger_joint" type="prismatic">
    <parent link="right_gripper_base"/>
    <child link="right_gripper_r_finger"/>
    <origin xyz="0 0.0015 0.02" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.020833" upper="0.0" effort="20.0" velocity="5.0"/>
    <dynamics damping="0.0" friction="0.0"/>
    <mimic joint="right_gripper_l_finger_joint" multiplier="-1" offset="0"/>
  </joint>
  <link name="right_gripper_r_finger">
    <inertial>
      <origin xyz="0 -0.01725 0.0615" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.1472e-5" ixy="0" ixz="0" iyy="2.1335e-5" iyz="0" izz="4.704e-7"/>
    </inertial>
    <collision name="r_finger_pad">
      <origin xyz="0 -0.01725 0.0615" rpy="0 0 0"/>
      <geometry><box size="0.01 0.0135 0.1127"/></geometry>
    </collision>
  </link>
</robot>
