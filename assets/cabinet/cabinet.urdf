<?xml version="1.0"?>
<!--
  The sektion cabinet of Isaac Gym's cabinet tasks, as boxes: the body (0.63 x 0.762 x 0.764 m, origin at
  its centre), the top drawer on a prismatic joint and its handle bar. The drawer damping is the tasks'
  override (10 N s/m); the drawer and handle masses are not published and are assumptions (2.0 kg, 0.1 kg).
  The handle bar is a cylinder along y (read as a capsule), inside the published handle box
  x 0.2732..0.3113, y +-0.0841, z -0.0003..0.0214 of the drawer frame.
-->
<robot name="cabinet">
  <link name="sektion">
    <!-- Everything below the top drawer, then the back and the top around it. -->
    <collision name="lower_body">
      <origin xyz="0 0 -0.056" rpy="0 0 0"/>
      <geometry><box size="0.63 0.762 0.652"/></geometry>
    </collision>
    <collision name="back">
      <origin xyz="-0.2625 0 0.326" rpy="0 0 0"/>
      <geometry><box size="0.105 0.762 0.112"/></geometry>
    </collision>
    <collision name="top">
      <origin xyz="0 0 0.3806" rpy="0 0 0"/>
      <geometry><box size="0.63 0.762 0.0028"/></geometry>
    </collision>
  </link>

  <joint name="drawer_top_joint" type="prismatic">
    <parent link="sektion"/>
    <child link="drawer_top"/>
    <origin xyz="0.0515 0 0.3172" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.4" effort="100.0" velocity="1.0"/>
    <dynamics damping="10.0" friction="1.0"/>
  </joint>
  <link name="drawer_top">
    <inertial>
      <origin xyz="0.00785 0 0.01" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0975" ixy="0" ixz="0" iyy="0.0487" iyz="0" izz="0.1427"/>
    </inertial>
    <collision name="drawer_box">
      <origin xyz="0.00785 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.5307 0.758 0.104"/></geometry>
    </collision>
  </link>

  <joint name="drawer_handle_top_joint" type="fixed">
    <parent link="drawer_top"/>
    <child link="drawer_handle_top"/>
    <origin xyz="0.3005 0 0.01055" rpy="0 0 0"/>
  </joint>
  <link name="drawer_handle_top">
    <inertial>
      <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.000236" ixy="0" ixz="0" iyy="0.000236" iyz="0" izz="0.0000058"/>
    </inertial>
    <collision name="handle_bar">
      <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.0108" length="0.1682"/></geometry>
    </collision>
  </link>
</robot>
