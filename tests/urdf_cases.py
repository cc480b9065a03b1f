"""Shared URDF fixtures of tests/model/test_urdf.py and tests/model/test_urdf_pinocchio.py."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUADRUPED_URDF = ROOT / "models" / "urdf" / "planar_quadruped.urdf"
SOLO_URDF = ROOT / "models" / "urdf" / "solo12.urdf"
EXAMPLES = ROOT / "examples"

SOLO_FIXED = ("FL_HAA", "FR_HAA", "HL_HAA", "HR_HAA")
SOLO_MERGE = {"FR_HFE": "FL_HFE", "FR_KFE": "FL_KFE", "HR_HFE": "HL_HFE", "HR_KFE": "HL_KFE"}

# A small robot exercising what the shipped ones do not: frames rotated by rpy (a joint axis
# along its frame's z that is lateral in the world), a prismatic joint, fixed links carrying
# mass with rotated inertias, an off-diagonal inertia, a merged mirrored pair whose axes
# point opposite ways, and centres of mass off the joint axes.
SYNTHETIC_URDF = """<?xml version="1.0"?>
<robot name="synthetic">
  <link name="base">
    <inertial><origin xyz="0.02 0.01 -0.03" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
      <inertia ixx="0.03" ixy="0.001" ixz="0.002" iyy="0.05" iyz="-0.001" izz="0.04"/>
    </inertial>
  </link>
  <link name="sensor">
    <inertial><origin xyz="0.01 0 0.02"/><mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0 0.0 0.12" rpy="0 0.4 0"/><mass value="0.5"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0.0003" iyy="0.003" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <link name="slider">
    <inertial><origin xyz="0.01 0 0.03"/><mass value="0.2"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0007" iyz="0" izz="0.0004"/></inertial>
  </link>
  <link name="tip"/>
  <link name="left"><inertial><origin xyz="0.05 0.02 -0.1"/><mass value="0.4"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.003" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="right"><inertial><origin xyz="0.05 -0.02 -0.1"/><mass value="0.4"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.003" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="sensor_mount" type="fixed">
    <parent link="base"/><child link="sensor"/><origin xyz="0.1 0.0 0.05" rpy="0 0.3 0"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="sensor"/><child link="arm"/>
    <origin xyz="0.05 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="1.5" effort="10" velocity="10"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="arm"/><child link="slider"/><origin xyz="0 0 0.2" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-0.05" upper="0.1" effort="10" velocity="1"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <parent link="slider"/><child link="tip"/><origin xyz="0.1 0 0"/>
  </joint>
  <joint name="left_hip" type="continuous">
    <parent link="base"/><child link="left"/><origin xyz="-0.1 0.1 -0.05"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="right_hip" type="continuous">
    <parent link="base"/><child link="right"/><origin xyz="-0.1 -0.1 -0.05"/>
    <axis xyz="0 -1 0"/>
  </joint>
</robot>
"""


def import_example(name: str):
    """An examples/ module (the model files are plain modules)."""
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    import importlib

    return importlib.import_module(name)
