"""Shared fixtures of the 3-D rigid-body tests: Solo-12 with parameters, a synthetic robot."""

import sympy as sp

from sqp_robust.model import LinkCom, LinkMass, Parameter, Payload, read_urdf
from sqp_robust.compiled.rigid3d import generate
from sqp_robust.compiled.rigid3d.tree import rigid_tree
from tests.urdf_cases import SOLO_URDF, SYNTHETIC_URDF

SOLO_POINTS = tuple((f"{leg}_FOOT", (0.0, 0.0, 0.0)) for leg in ("FL", "FR", "HL", "HR")) + (
    ("HR_LOWER_LEG", (0.01, -0.02, -0.05)),)
PAYLOAD_AT = (0.05, 0.03, 0.04)
SOLO_UNCERTAIN = (LinkMass("base_link", "m_base"),
                  Payload("base_link", "m_payload", PAYLOAD_AT, nominal=0.3),
                  LinkCom("FL_LOWER_LEG", "y", "c_fl"), Parameter("h", nominal=0.0))
# the synthetic robot with one joint axis out of every coordinate plane
SYNTHETIC_3D_URDF = SYNTHETIC_URDF.replace(
    '<origin xyz="-0.1 0.1 -0.05"/><axis xyz="0 1 0"/>',
    '<origin xyz="-0.1 0.1 -0.05"/><axis xyz="0.3 0.5 0.8"/>')
SYNTHETIC_POINTS = (("tip", (0.0, 0.0, 0.0)), ("left", (0.02, 0.0, -0.1)),
                    ("right", (0.0, 0.01, -0.12)))

_LOADED = {}


def solo(cache=None):
    """(tree, generated functions) of floating-base Solo-12 with the SOLO_UNCERTAIN parameters."""
    if "solo" not in _LOADED:
        tree = rigid_tree(read_urdf(SOLO_URDF), uncertain=SOLO_UNCERTAIN)
        _LOADED["solo"] = tree, generate.load(tree, SOLO_POINTS, cache)
    return _LOADED["solo"]


def synthetic(base: str):
    if base not in _LOADED:
        tree = rigid_tree(read_urdf(SYNTHETIC_3D_URDF), base=base,
                          uncertain=(LinkMass("arm", "m_arm"), LinkCom("arm", "z", "c_arm")))
        _LOADED[base] = tree, generate.load(tree, SYNTHETIC_POINTS)
    return _LOADED[base]


def parameter_symbols(tree):
    return [sp.Symbol(str(s)) for s in tree.parameters]
