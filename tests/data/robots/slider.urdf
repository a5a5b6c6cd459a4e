<?xml version="1.0"?>
<!-- one prismatic joint along x carrying a 2 kg carriage: an exact 1-DOF mass (tests/test_controllers_analytic.py) -->
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/>
    <child link="carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="10000" velocity="10"/>
  </joint>
</robot>
