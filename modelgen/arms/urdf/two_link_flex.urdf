<?xml version="1.0"?>
<!--
  A small spatial test arm for modelgen's URDF import (modelgen/model/urdf.py): three revolute
  joints (base yaw about z, shoulder pitch, elbow about a tilted axis), two slender links along their
  frames' x axes (upper_arm, forearm), and a tool frame on a fixed joint. Every link has a mass
  and an inertia tensor; the centres of mass and the inertial frames are deliberately offset and
  turned so that the import's handling of origins (xyz, rpy) is exercised.
  two_link_flex.flex.yaml marks upper_arm and forearm elastic. SI units throughout.
-->
<robot name="two_link_flex">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.008"/>
    </inertial>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="50" velocity="2"/>
  </joint>

  <link name="shoulder">
    <inertial>
      <origin xyz="0.01 -0.005 0.03" rpy="0 0 0.3"/>
      <mass value="0.8"/>
      <inertia ixx="0.0012" ixy="0.0001" ixz="0" iyy="0.0010" iyz="0" izz="0.0009"/>
    </inertial>
  </link>

  <!-- roll by +90 deg: the shoulder joint's z axis is horizontal (the shoulder frame's -y) -->
  <joint name="joint2" type="revolute">
    <parent link="shoulder"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.06" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="40" velocity="2"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.2 0.004 -0.003" rpy="0.1 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0165" iyz="0.0002" izz="0.0165"/>
    </inertial>
  </link>

  <!-- the elbow: bent by 0.2 rad about z, turning about an axis tilted from z toward y -->
  <joint name="joint3" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.4 0 0" rpy="0 0 0.2"/>
    <axis xyz="0 0.28 0.96"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="3"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.17 0 0.005" rpy="0 -0.05 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.0002" ixy="0" ixz="0.00001" iyy="0.0062" iyz="0" izz="0.0061"/>
    </inertial>
  </link>

  <!-- the tool frame at the end of the forearm -->
  <joint name="tool_joint" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.35 0 0" rpy="0.1 -0.2 0.3"/>
  </joint>

  <link name="tool">
    <inertial>
      <origin xyz="0.03 0 0.01" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
</robot>
