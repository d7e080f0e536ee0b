<?xml version="1.0"?>
<!-- A hand-written 6-DOF arm: yaw, shoulder pitch, elbow pitch and a spherical wrist (roll, pitch, roll).
     Zero configuration: the arm stretched along +x at 0.3 m height (singular; its default pose bends the
     elbow). The tool frame tool0 sits 0.08 m beyond the wrist centre; its approach axis (z) continues the
     last roll axis. Homogeneous box links. -->
<robot name="arm6">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="2.0"/>
      <inertia ixx="0.003333" ixy="0" ixz="0" iyy="0.003333" iyz="0" izz="0.003333"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.06" length="0.3"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.06" length="0.3"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.6"/>
      <inertia ixx="0.000360" ixy="0" ixz="0" iyy="0.000500" iyz="0" izz="0.000500"/></inertial>
    <visual><geometry><box size="0.08 0.06 0.06"/></geometry></visual>
    <collision><geometry><box size="0.08 0.06 0.06"/></geometry></collision>
  </link>
  <link name="upper_arm_link">
    <inertial><origin xyz="0.2 0 0"/><mass value="2.0"/>
      <inertia ixx="0.002133" ixy="0" ixz="0" iyy="0.027733" iyz="0" izz="0.027733"/></inertial>
    <visual><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.08 0.08"/></geometry></visual>
    <collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.08 0.08"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <inertial><origin xyz="0.175 0 0"/><mass value="1.2"/>
      <inertia ixx="0.000980" ixy="0" ixz="0" iyy="0.012740" iyz="0" izz="0.012740"/></inertial>
    <visual><origin xyz="0.175 0 0"/><geometry><box size="0.35 0.07 0.07"/></geometry></visual>
    <collision><origin xyz="0.175 0 0"/><geometry><box size="0.35 0.07 0.07"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.4"/>
      <inertia ixx="0.000240" ixy="0" ixz="0" iyy="0.000240" iyz="0" izz="0.000240"/></inertial>
    <visual><geometry><box size="0.06 0.06 0.06"/></geometry></visual>
    <collision><geometry><box size="0.06 0.06 0.06"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.4"/>
      <inertia ixx="0.000240" ixy="0" ixz="0" iyy="0.000240" iyz="0" izz="0.000240"/></inertial>
    <visual><geometry><box size="0.06 0.06 0.06"/></geometry></visual>
    <collision><geometry><box size="0.06 0.06 0.06"/></geometry></collision>
  </link>
  <link name="wrist_3_link">
    <inertial><origin xyz="0.04 0 0"/><mass value="0.2"/>
      <inertia ixx="0.000083" ixy="0" ixz="0" iyy="0.000148" iyz="0" izz="0.000148"/></inertial>
    <visual><origin xyz="0.04 0 0"/><geometry><box size="0.08 0.05 0.05"/></geometry></visual>
    <collision><origin xyz="0.04 0 0"/><geometry><box size="0.08 0.05 0.05"/></geometry></collision>
  </link>
  <link name="tool0"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="3.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="150" velocity="3.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="100" velocity="3.0"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="30" velocity="4.0"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="4.0"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="30" velocity="4.0"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0.08 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
