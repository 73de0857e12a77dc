<?xml version="1.0"?>
<!--
  A small robot tree for the URDF import tests: the chain world - base - column - carriage -
  upper - elbow_housing - forearm - tool has a revolute joint (yaw), a prismatic one (lift),
  two more revolute ones (shoulder; elbow about a tilted axis) and fixed joints (mount,
  upper_to_elbow, tool_joint). A camera branch (with a joint of its own) hangs on the upper
  link, and two fingers (one a mimic joint) hang past the tool. Every link but the world has a
  full inertia tensor with offset, turned inertial frames. The upper link's child joint is not
  on its x axis (an elastic link in any direction). Also present, to be ignored or reported: a
  mesh by package:// URI, a non-standard dynamics attribute (K), a transmission and a tag the
  URDF format does not have. SI units throughout.
-->
<robot name="branched_prismatic">
  <link name="world"/>

  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0.1 -0.05 0.02" rpy="0 0 0.3"/>
  </joint>

  <link name="base">
    <visual>
      <geometry><mesh filename="package://no_such_package/meshes/base.stl"/></geometry>
    </visual>
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.012"/>
    </inertial>
  </link>

  <joint name="yaw" type="revolute">
    <parent link="base"/>
    <child link="column"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="2.5"/>
    <dynamics damping="0.2" friction="0.05"/>
  </joint>

  <link name="column">
    <inertial>
      <origin xyz="0.01 0.005 0.12" rpy="0.1 0.2 -0.1"/>
      <mass value="1.1"/>
      <inertia ixx="0.006" ixy="0.0002" ixz="-0.0001" iyy="0.0055" iyz="0.0003" izz="0.0012"/>
    </inertial>
  </link>

  <joint name="lift" type="prismatic">
    <parent link="column"/>
    <child link="carriage"/>
    <origin xyz="0.02 0 0.2" rpy="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="0.15" effort="200" velocity="0.3"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0.03 -0.01 0.0" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.0009" ixy="0.0001" ixz="0" iyy="0.0011" iyz="0" izz="0.0013"/>
    </inertial>
  </link>

  <!-- roll by +90 deg: the shoulder turns about a horizontal axis -->
  <joint name="shoulder" type="revolute">
    <parent link="carriage"/>
    <child link="upper"/>
    <origin xyz="0.06 0 0.02" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="2"/>
  </joint>

  <link name="upper">
    <inertial>
      <origin xyz="0.02 0.01 0.15" rpy="0 0.05 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.011" ixy="0.0001" ixz="0.0004" iyy="0.0108" iyz="-0.0002" izz="0.0009"/>
    </inertial>
  </link>

  <!-- a camera on the upper link, with a tilt joint of its own (locked at 0 by the import) -->
  <joint name="camera_tilt" type="revolute">
    <parent link="upper"/>
    <child link="camera"/>
    <origin xyz="0.04 0.03 0.1" rpy="0 -0.4 0.2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>

  <link name="camera">
    <inertial>
      <origin xyz="0.01 0 0.005" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.00015"/>
    </inertial>
  </link>

  <joint name="lens_mount" type="fixed">
    <parent link="camera"/>
    <child link="lens"/>
    <origin xyz="0.03 0 0" rpy="0 0 0"/>
  </joint>

  <link name="lens">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00002"/>
    </inertial>
  </link>

  <!-- the upper link runs to (0.05, 0.02, 0.3): not along its x axis -->
  <joint name="upper_to_elbow" type="fixed">
    <parent link="upper"/>
    <child link="elbow_housing"/>
    <origin xyz="0.05 0.02 0.3" rpy="0 0 0.25"/>
  </joint>

  <link name="elbow_housing">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="elbow_housing"/>
    <child link="forearm"/>
    <origin xyz="0 0.01 0.05" rpy="0.2 -0.1 0.4"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-2.5" upper="2.5" effort="15" velocity="3"/>
    <dynamics damping="0.5" friction="0.1" K="1000"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.12 0.0 0.01" rpy="0 0 0.1"/>
      <mass value="0.6"/>
      <inertia ixx="0.0003" ixy="0.00002" ixz="0" iyy="0.0041" iyz="0.00001" izz="0.004"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0.01" rpy="0.1 -0.2 0.3"/>
  </joint>

  <link name="tool">
    <inertial>
      <origin xyz="0.02 0 0.01" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.00025" iyz="0" izz="0.0002"/>
    </inertial>
  </link>

  <!-- fingers past the tool (the tip): locked at 0, their mass on the tool -->
  <joint name="finger_left_joint" type="prismatic">
    <parent link="tool"/>
    <child link="finger_left"/>
    <origin xyz="0.05 0.01 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>

  <link name="finger_left">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="0.000005" ixy="0" ixz="0" iyy="0.000004" iyz="0" izz="0.000003"/>
    </inertial>
  </link>

  <joint name="finger_right_joint" type="prismatic">
    <parent link="tool"/>
    <child link="finger_right"/>
    <origin xyz="0.05 -0.01 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_left_joint"/>
  </joint>

  <link name="finger_right">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="0.000005" ixy="0" ixz="0" iyy="0.000004" iyz="0" izz="0.000003"/>
    </inertial>
  </link>

  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_motor">
      <mechanicalReduction>50</mechanicalReduction>
    </actuator>
  </transmission>

  <not_a_urdf_tag value="1"/>
</robot>
