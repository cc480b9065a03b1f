<?xml version="1.0"?>
<!-- The planar quadruped of PROBLEMS.md §3 / paper §V-B (models/planar_quadruped.py) as a URDF.

     Body: mass m = 5 kg, pitch inertia I = 0.1 kg m² about its centre of mass, which is the
     base frame's origin; hips at (±L/2, 0) = (±0.2 m, 0) in the body frame.  Legs: thigh and
     shank of 0.15 m each, massless; each joint carries a rotor of inertia J_r = 0.005 kg m²
     about the lateral axis, written as a zero-mass link whose inertia about y is J_r with its
     centre of mass at the joint (it turns at the link's absolute rate).  Joint axes are
     0 -1 0 so that a positive joint value is a counter-clockwise pitch in the x–z plane
     (x forward, z up).  The feet are frames (fixed joints) at the shank ends. -->
<robot name="planar_quadruped">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <link name="front_thigh">
    <inertial>
      <mass value="0.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <link name="front_shank">
    <inertial>
      <mass value="0.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <link name="front_foot"/>
  <link name="rear_thigh">
    <inertial>
      <mass value="0.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <link name="rear_shank">
    <inertial>
      <mass value="0.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <link name="rear_foot"/>

  <joint name="front_hip" type="continuous">
    <parent link="body"/>
    <child link="front_thigh"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="front_knee" type="continuous">
    <parent link="front_thigh"/>
    <child link="front_shank"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="front_ankle" type="fixed">
    <parent link="front_shank"/>
    <child link="front_foot"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="rear_hip" type="continuous">
    <parent link="body"/>
    <child link="rear_thigh"/>
    <origin xyz="-0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="rear_knee" type="continuous">
    <parent link="rear_thigh"/>
    <child link="rear_shank"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="rear_ankle" type="fixed">
    <parent link="rear_shank"/>
    <child link="rear_foot"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
  </joint>
</robot>
