"""A URDF tree as 3-D rigid bodies: one body per movable joint, fixed links merged (docs/urdf.md).

:func:`rigid_tree` turns a :class:`~sqp_robust.model.urdf.UrdfRobot` into a
:class:`RigidTree`: a list of bodies, each moved by one 1-DoF joint (revolute about any unit
axis, or prismatic along one) relative to its parent body, with its spatial inertia about
its own origin — mass m, first moment h = m c and rotational inertia I_O = I_c − m [c]×[c]×
in its frame — summed over the links fixed to it (parallel-axis theorem), and the frames
(every link's pose in its body) where points such as feet are taken.

The floating base is the chain of six joints PX, PY, PZ (world axes), RZ, RY, RX: the base
position (x, y, z) and its ZYX Euler angles (yaw ψ, pitch θ, roll φ; R = R_z(ψ) R_y(θ) R_x(φ),
the URDF's rpy convention), massless but for the last, which carries the root link.  The
Euler rates map to the body's angular velocity by a matrix of determinant cos θ: the
coordinates are singular at θ = ±π/2 (:func:`~sqp_robust.compiled.rigid3d.contact.euler_margin`).

Parameters: :class:`~sqp_robust.model.urdf_planar.LinkMass`, ``Payload``, ``LinkCom`` and
``Parameter`` as in the planar reduction; ``LinkInertia`` (a planar, lateral-axis inertia) is
not defined in 3-D and is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np
import sympy as sp

from sqp_robust.model.urdf import UrdfError, UrdfRobot
from sqp_robust.model.urdf_checks import check_uncertain
from sqp_robust.model.urdf_planar import LinkInertia, _link_masses

BASE_NAMES = ("x", "y", "z", "yaw", "pitch", "roll")
_BASE_JOINTS = (("prismatic", (1, 0, 0)), ("prismatic", (0, 1, 0)), ("prismatic", (0, 0, 1)),
                ("revolute", (0, 0, 1)), ("revolute", (0, 1, 0)), ("revolute", (1, 0, 0)))


def number(value) -> sp.Expr:
    """A URDF number as SymPy: integers exactly (so 0·x and 1·x simplify), else a Float."""
    value = float(value)
    return sp.Integer(int(value)) if value == int(value) else sp.Float(value)


def matrix(values) -> sp.Matrix:
    return sp.Matrix([[number(v) for v in row] for row in np.asarray(values, dtype=float)])


@dataclass(frozen=True)
class Body:
    """One rigid body: moved by joint ``joint`` (``kind`` revolute or prismatic, unit
    ``axis`` in the body frame) from its ``parent`` body (−1: the world), whose frame holds
    the joint's origin at ``xyz`` rotated by ``rotation``; spatial inertia (mass, first
    moment, rotational inertia about the body origin) in the body frame."""

    joint: str
    kind: str
    parent: int
    axis: sp.Matrix
    xyz: sp.Matrix
    rotation: sp.Matrix
    mass: sp.Expr
    moment: sp.Matrix
    inertia: sp.Matrix


@dataclass(frozen=True)
class Frame:
    """A link frame fixed in body ``body`` (−1: the world): position and rotation in it."""

    body: int
    xyz: sp.Matrix
    rotation: sp.Matrix


@dataclass(frozen=True)
class RigidTree:
    """The bodies in tree order (a parent before its children), the coordinate names (one per
    body), the link frames, and the parameters (symbols, nominal values, half-widths)."""

    name: str
    bodies: tuple[Body, ...]
    coordinates: tuple[str, ...]
    frames: Mapping[str, Frame]
    parameters: tuple[sp.Symbol, ...]
    nominal_parameters: tuple[float, ...]
    delta_max: tuple[float, ...]
    base: str
    gravity: float = 9.81

    @property
    def n(self) -> int:
        return len(self.bodies)

    def ancestors(self, body: int) -> list[int]:
        """``body`` and the bodies between it and the world, nearest first."""
        chain = []
        while body >= 0:
            chain.append(body)
            body = self.bodies[body].parent
        return chain


def _exact(value):
    """A planar-reader number as :func:`number` writes it (a symbol stays a symbol)."""
    return number(value) if isinstance(value, (sp.Float, float, int, np.floating)) else value


def _link_inertias(robot: UrdfRobot, uncertain: Sequence) -> tuple[dict, list, list, list]:
    """Per link: [(mass, com, inertia about the com)] in the link frame, and the parameters
    (symbols, nominal values, half-widths) — read as the planar reduction reads them."""
    for spec in uncertain:
        if isinstance(spec, LinkInertia):
            raise UrdfError(f"LinkInertia({spec.link!r}): a lateral-axis inertia is planar; "
                            "not supported in 3-D")
    items, symbols, nominal, delta = _link_masses(robot, uncertain)
    inertias = {name: [(_exact(mass), [_exact(c) for c in com], matrix(inertia))
                       for mass, com, inertia, _ in entries] for name, entries in items.items()}
    return inertias, symbols, nominal, delta


def skew(v) -> sp.Matrix:
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _spatial(mass, com, inertia, rotation: sp.Matrix, xyz: sp.Matrix):
    """(m, h, I_O) of a link's inertia placed at (rotation, xyz) in its body's frame."""
    c = rotation * sp.Matrix(com) + xyz
    return mass, mass * c, rotation * inertia * rotation.T - mass * skew(c) * skew(c)


class _Builder:
    def __init__(self, robot: UrdfRobot, items: dict):
        self.robot, self.items = robot, items
        self.bodies: list[dict] = []
        self.frames: dict[str, Frame] = {}

    def add_body(self, joint: str, kind: str, parent: int, axis, xyz, rotation) -> int:
        self.bodies.append(dict(joint=joint, kind=kind, parent=parent, axis=sp.Matrix(axis),
                                xyz=sp.Matrix(xyz), rotation=rotation, mass=sp.Integer(0),
                                moment=sp.zeros(3, 1), inertia=sp.zeros(3, 3)))
        return len(self.bodies) - 1

    def place(self, link: str, body: int, rotation: sp.Matrix, xyz: sp.Matrix) -> None:
        """Put ``link`` (and, through its joints, its subtree) into ``body``."""
        self.frames[link] = Frame(body, xyz, rotation)
        if body >= 0:
            record = self.bodies[body]
            for mass, com, inertia in self.items[link]:
                m, h, i = _spatial(mass, com, inertia, rotation, xyz)
                record["mass"] += m
                record["moment"] += h
                record["inertia"] += i
        for joint in self.robot.children(link):
            origin_r, origin_t = matrix(joint.rotation), sp.Matrix([number(v) for v in joint.xyz])
            rot, at = rotation * origin_r, rotation * origin_t + xyz
            if joint.movable:
                kind = "prismatic" if joint.type == "prismatic" else "revolute"
                child = self.add_body(joint.name, kind, body, [number(a) for a in joint.axis],
                                      at, rot)
                self.place(joint.child, child, sp.eye(3), sp.zeros(3, 1))
            else:
                self.place(joint.child, body, rot, at)


def rigid_tree(robot: UrdfRobot, *, base: str = "floating", uncertain: Sequence = (),
               names: Optional[Mapping[str, str]] = None, gravity: float = 9.81) -> RigidTree:
    """The 3-D rigid bodies of ``robot`` (see the module docstring); ``names`` renames
    joints' coordinates (default: the joint names)."""
    if base not in ("floating", "fixed"):
        raise UrdfError(f"base must be 'floating' or 'fixed', not {base!r}")
    check_uncertain(robot, uncertain)
    items, symbols, nominal, delta = _link_inertias(robot, uncertain)
    builder = _Builder(robot, items)
    parent = -1
    if base == "floating":
        for name, (kind, axis) in zip(BASE_NAMES, _BASE_JOINTS):
            parent = builder.add_body(name, kind, parent, axis, sp.zeros(3, 1), sp.eye(3))
    builder.place(robot.root, parent, sp.eye(3), sp.zeros(3, 1))
    bodies = tuple(Body(**{k: (sp.ImmutableMatrix(v) if isinstance(v, sp.MatrixBase) else v)
                           for k, v in b.items()}) for b in builder.bodies)
    names = dict(names or {})
    coordinates = tuple(names.get(b.joint, b.joint) for b in bodies)
    for name in coordinates:
        if not name.isidentifier():
            raise UrdfError(f"names: coordinate {name!r} is not a Python identifier")
    if len(set(coordinates)) != len(coordinates):
        raise UrdfError(f"names: coordinates repeat ({', '.join(coordinates)})")
    return RigidTree(robot.name, bodies, coordinates, builder.frames, tuple(symbols),
                     tuple(nominal), tuple(delta), base, float(gravity))
