<?xml version="1.0"?>
<!--
  3-DOF planar arm of Section IV of Zhang, Leibold, Wollherr, "Integral sliding mode
  observer ..." (Tables I-IV). All joints rotate about z and gravity acts along -z, so
  G(q) = 0: the arm moves in the horizontal plane. Link values are derived from Table IV
  in docs/paper_arm.md and printed with repr() precision; ixx and iyy do not enter the
  planar dynamics and only make each inertia physically valid.
  Joint limits are design choices (the paper gives none); see docs/paper_arm.md.
-->
<robot name="paper_arm">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.12269999999999986" iyz="0" izz="0.12269999999999986"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.10531275720164605 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.1673404541736524" iyz="0" izz="0.1673404541736524"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.10124999999999999 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.16854843749999998" iyz="0" izz="0.16854843749999998"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="60.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="60.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.27753086419753087 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="60.0"/>
  </joint>
</robot>
