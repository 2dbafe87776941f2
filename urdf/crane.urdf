<?xml version="1.0"?>
<!-- The 2D overhead crane of crane_adaptive (crane_adaptive.core.scene.urdf, l = 1 m).
     x along the rail, z up; the payload at (q1 + l sin q2, 0, -l cos q2), as in (2.1). -->
<robot name="crane">
  <material name="rail"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="trolley"><color rgba="0.15 0.35 0.8 1"/></material>
  <material name="rope"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="payload"><color rgba="0.9 0.55 0.1 1"/></material>
  <link name="world"/>
  <link name="rail">
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><box size="30 0.1 0.1"/></geometry>
      <material name="rail"/>
    </visual>
  </link>
  <joint name="rail_joint" type="fixed">
    <parent link="world"/>
    <child link="rail"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="trolley">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.6 0.4 0.25"/></geometry>
      <material name="trolley"/>
    </visual>
  </link>
  <joint name="trolley_joint" type="prismatic">
    <parent link="rail"/>
    <child link="trolley"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-15" upper="15" effort="1e5" velocity="10"/>
  </joint>
  <link name="payload">
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="1"/></geometry>
      <material name="rope"/>
    </visual>
    <visual>
      <origin xyz="0 0 -1" rpy="0 0 0"/>
      <geometry><sphere radius="0.15"/></geometry>
      <material name="payload"/>
    </visual>
  </link>
  <joint name="payload_swing_joint" type="revolute">
    <parent link="trolley"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="0" velocity="10"/>
  </joint>
</robot>
