<?xml version="1.0"?>
<!-- A test chain: an unaligned continuous joint, a prismatic joint, fixed links
     with mass, a side branch off the chain (locked and merged) and fingers past the tip. -->
<robot name="branchy">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="3.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0.01 0 0.2" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.0" effort="40" velocity="2.0"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.02 0.01 0.15" rpy="0.2 0.1 0"/><mass value="2.0"/><inertia ixx="0.03" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0005" izz="0.008"/></inertial>
  </link>
  <joint name="sensor_mount" type="fixed">
    <parent link="link1"/><child link="sensor"/>
    <origin xyz="0.05 0 0.1" rpy="0 0.5 0"/>
  </joint>
  <link name="sensor">
    <inertial><origin xyz="0 0.02 0"/><mass value="0.4"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0005"/></inertial>
  </link>
  <joint name="aux_joint" type="revolute">
    <parent link="link1"/><child link="aux"/>
    <origin xyz="-0.05 0.03 0.12" rpy="0 0 1.0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="5" velocity="1"/>
  </joint>
  <link name="aux">
    <inertial><origin xyz="0.03 0 0.01"/><mass value="0.7"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="j2" type="continuous">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0.02 0.3" rpy="-0.4 0 0.2"/>
    <axis xyz="0.6 0.8 0"/>
    <limit effort="30" velocity="3.0"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0.01" rpy="0 0.3 0.1"/><mass value="1.5"/><inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.03" iyz="0" izz="0.031"/></inertial>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 1.2 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="0.2" effort="100" velocity="0.5"/>
    <dynamics damping="3.0"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.6"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0004"/></inertial>
  </link>
  <joint name="tcp_joint" type="fixed">
    <parent link="link3"/><child link="tcp"/>
    <origin xyz="0 0.01 0.12" rpy="0.3 0 0"/>
  </joint>
  <link name="tcp"/>
  <joint name="finger_joint" type="prismatic">
    <parent link="link3"/><child link="finger"/>
    <origin xyz="0 0.02 0.08"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.2"/>
  </joint>
  <link name="finger">
    <inertial><origin xyz="0 0.01 0.01"/><mass value="0.1"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
</robot>
