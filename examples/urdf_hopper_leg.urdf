<?xml version="1.0"?>
<!-- A one-legged hopper for examples/urdf_hopper.py (issue 33): a body of 2 kg with a two-link
     leg of massive links (thigh 0.25 kg, shank 0.15 kg, 0.2 m each, centres of mass at mid-link).
     Joint axes 0 -1 0: a positive joint value is a counter-clockwise pitch in the x–z plane.
     Each link lies along its own x-axis; the foot is a frame at the shank's end. -->
<robot name="hopper_leg">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <link name="thigh">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="shank">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0006"/>
    </inertial>
  </link>
  <link name="foot"/>
  <joint name="hip" type="continuous">
    <parent link="body"/>
    <child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="knee" type="continuous">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="ankle" type="fixed">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
