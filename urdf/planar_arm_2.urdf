<?xml version='1.0' encoding='ASCII'?>
<robot name="planar_arm_2">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="10.0"/>
      <inertia ixx="0.01" ixy="0.0" ixz="0.0" iyy="1.5" iyz="0.0" izz="1.5"/>
    </inertial>
    <visual name="link1_visual">
      <geometry>
        <box size="1.0 0.06 0.04"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </visual>
    <collision name="link1_collision">
      <geometry>
        <box size="1.0 0.06 0.04"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="8.0"/>
      <inertia ixx="0.01" ixy="0.0" ixz="0.0" iyy="0.8" iyz="0.0" izz="0.8"/>
    </inertial>
    <visual name="link2_visual">
      <geometry>
        <box size="1.0 0.06 0.04"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </visual>
    <collision name="link2_collision">
      <geometry>
        <box size="1.0 0.06 0.04"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="ee"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
</robot>
