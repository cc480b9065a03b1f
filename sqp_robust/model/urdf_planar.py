"""A URDF robot moving in the sagittal x–z plane, in SymPy (docs/urdf.md).

:func:`planar_robot` turns a :class:`~sqp_robust.model.urdf.UrdfRobot` into a :class:`PlanarRobot`:
generalised coordinates q (base first — x, z, pitch θ for ``base="floating"``, none for
``base="fixed"`` — then the movable joints in the URDF's tree order), the mass matrix M(q, p),
the generalised gravity g(q, p) = ∂V/∂q and the Coriolis/centrifugal terms h(q, q̇, p) =
C(q, q̇) q̇ of

    M(q, p) q̈ + h(q, q̇, p) + g(q, p) = Q + J_cᵀ λ,

points fixed in links with their positions, Jacobians and J̇q̇, and joint-limit constraints.
They are handed to :class:`~sqp_robust.model.LagrangianDynamics` (``passive_forces`` is
−h − g); the modes, transitions and actuation are the user's (:func:`make_model`).

Convention.  World x forward, z up, y lateral (the URDF's y axis); angles counter-clockwise
positive in the x–z plane seen with y pointing away from the viewer, so a rotation about +y by
φ is a pitch of −φ.  A link's orientation is R_y(−ψ)·C with ψ its pitch (linear in q) and C a
constant rotation; every kept revolute joint must turn about ±y in the world (after fixed
joints), every kept prismatic joint must slide in the x–z plane.  ``coordinates="relative"``
uses the URDF's joint values (their sign: the child's pitch relative to its parent is −a_y q
for a world axis a); ``"absolute"`` uses, per revolute joint, the pitch of its child link
relative to the base (ψ − θ), a linear change of coordinates.

Reduction (``fixed_joints``, ``merge``): a joint listed in ``fixed_joints`` is held at the given
value and treated as a fixed joint; a joint in ``merge`` (``{"FR_HFE": "FL_HFE"}``) moves as the
joint it names (the same relative pitch), so a mirrored leg pair becomes one planar leg whose
masses and inertias add.  That is the planar robot constrained to the plane, an approximation
of the 3-D one (docs/urdf.md).

Masses (links attached by fixed joints are one rigid body) enter through each body's mass m,
first moment h = Σ m_i c_i and inertia J about its frame origin about the lateral axis
(J = Σ I_yy,i + m_i |c_i|², the parallel-axis theorem), so that kinetic energy is linear in
them: T_b = ½ m |ṗ|² + ψ̇ ṗ · R(ψ) h⊥ + ½ J ψ̇².  Positions are sums of terms c·e(ψ) and
c·e⊥(ψ) (e(ψ) = (cos ψ, sin ψ)), so dot products of Jacobian columns come out as
Σ c c' cos/sin(ψ − ψ') without expanding products of rotations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence, Union

import numpy as np
import sympy as sp

from sqp_robust.model.urdf import UrdfError, UrdfRobot, axis_rotation
from sqp_robust.model.urdf_checks import check_merge, check_names, check_uncertain
from sqp_robust.model.urdf_terms import (add_term, coriolis_of, derivative, gravity_of,
                                         mass_matrix_of, number, rigid_bodies, rotated,
                                         vector_sum, xz)

AXIS_TOLERANCE = 1e-9      # a kept joint's axis must be lateral (or in the plane) to this
GRAVITY = 9.81

Symbolish = Union[str, sp.Symbol]


def _symbol(s: Symbolish) -> sp.Symbol:
    return s if isinstance(s, sp.Symbol) else sp.Symbol(s)


@dataclass(frozen=True)
class LinkMass:
    """A link's mass [kg] as the parameter ``symbol`` (nominal: the URDF's, unless given)."""

    link: str
    symbol: Symbolish
    delta: float = 0.0
    nominal: Optional[float] = None


@dataclass(frozen=True)
class LinkInertia:
    """A link's inertia about its centre of mass and the lateral axis [kg m²]."""

    link: str
    symbol: Symbolish
    delta: float = 0.0
    nominal: Optional[float] = None


@dataclass(frozen=True)
class LinkCom:
    """One coordinate (``axis`` x, y or z of the link frame) of a link's centre of mass [m]."""

    link: str
    axis: str
    symbol: Symbolish
    delta: float = 0.0
    nominal: Optional[float] = None


@dataclass(frozen=True)
class Payload:
    """A point mass ``symbol`` [kg] fixed at ``at`` (link frame, [m]) on ``link``; in 3-D
    (:func:`sqp_robust.compiled.rigid3d.spatial_robot`) a coordinate of ``at`` may be the
    symbol of a :class:`Parameter` (an uncertain payload position)."""

    link: str
    symbol: Symbolish
    at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delta: float = 0.0
    nominal: float = 0.0


@dataclass(frozen=True)
class Parameter:
    """A parameter that is not in the description (the ground height, say)."""

    symbol: Symbolish
    nominal: float = 0.0
    delta: float = 0.0


Uncertain = Union[LinkMass, LinkInertia, LinkCom, Payload, Parameter]


@dataclass
class _LinkPose:
    pitch: sp.Expr          # ψ of the link (of its body)
    rotation: np.ndarray    # C: the link frame is R_y(−ψ) C
    origin: dict            # planar vector of the link frame's origin
    body: str               # the link heading its rigid body
    offset: np.ndarray      # origin − body origin, in the body's rotated frame (x, z)


@dataclass(frozen=True)
class PlanarRobot:
    """The planar dynamics of a URDF robot (see the module docstring); built by
    :func:`planar_robot`, read by the user's ``build_model()``."""

    name: str
    coordinates: tuple[sp.Symbol, ...]
    velocities: tuple[sp.Symbol, ...]
    parameters: tuple[sp.Symbol, ...]
    nominal_parameters: tuple[float, ...]
    delta_max: tuple[float, ...]
    mass_matrix: sp.Matrix
    gravity: sp.Matrix
    coriolis: sp.Matrix
    joint_angles: tuple[tuple[str, sp.Expr], ...]      # URDF joint value in q, every movable
    limits: tuple[tuple[str, float, float], ...]        # (joint, lower, upper) of kept joints
    coordinate_of: tuple[tuple[str, str], ...]          # joint → coordinate name it moves
    merged_joints: tuple[str, ...] = ()                 # joints moving as another (merge)
    urdf: UrdfRobot = field(repr=False, compare=False, default=None)
    _poses: tuple = field(repr=False, compare=False, default=())

    # -- forces ----------------------------------------------------------------------------
    @property
    def passive_forces(self) -> sp.Matrix:
        """−h(q, q̇) − g(q): the generalised forces of gravity and the velocity terms."""
        return -self.coriolis - self.gravity

    def coordinate_forces(self, forces: Mapping[str, sp.Expr]) -> sp.Matrix:
        """A generalised force vector with ``forces[name]`` on the coordinate ``name``."""
        names = [str(q) for q in self.coordinates]
        out = sp.zeros(len(names), 1)
        for name, value in forces.items():
            if name not in names:
                raise UrdfError(f"{self.name}: no coordinate {name!r} (coordinates: "
                                f"{', '.join(names)})")
            out[names.index(name)] += sp.sympify(value)
        return out

    def joint_forces(self, torques: Mapping[str, sp.Expr]) -> sp.Matrix:
        """Generalised forces of torques (forces) τ_j acting in URDF joints j between parent
        and child: virtual power Σ τ_j q̇_j with q_j the joint's value in q."""
        angles = dict(self.joint_angles)
        out = sp.zeros(len(self.coordinates), 1)
        for joint, tau in torques.items():
            if joint not in angles:
                raise UrdfError(f"{self.name}: joint {joint!r} is not a kept movable joint "
                                f"(kept: {', '.join(angles)})")
            out += sp.Matrix([angles[joint]]).jacobian(self.coordinates).T * sp.sympify(tau)
        return out

    def limit_constraints(self, joints: Optional[Sequence[str]] = None) -> dict:
        """``{<joint>_lower: q_j − lower, <joint>_upper: upper − q_j}`` (c ≥ 0) for the kept
        revolute and prismatic joints (or those named)."""
        angles, out = dict(self.joint_angles), {}
        for joint, lower, upper in self.limits:
            if joints is None or joint in joints:
                stem = _identifier(joint)
                out[f"{stem}_lower"] = angles[joint] - sp.Float(lower)
                out[f"{stem}_upper"] = sp.Float(upper) - angles[joint]
        return out

    # -- points ----------------------------------------------------------------------------
    def _pose(self, link: str) -> _LinkPose:
        poses = dict(self._poses)
        if link not in poses:
            raise UrdfError(f"{self.name}: no link {link!r} (links: {', '.join(poses)})")
        return poses[link]

    def _point_vector(self, link: str, offset=(0.0, 0.0, 0.0)) -> dict:
        pose = self._pose(link)
        local = pose.rotation @ np.asarray(offset, dtype=float)
        return vector_sum(pose.origin, rotated(pose.pitch, (number(local[0]), number(local[2]))))

    def point(self, link: str, offset=(0.0, 0.0, 0.0)) -> sp.Matrix:
        """World (x, z) of the point at ``offset`` [m] in the frame of ``link`` (a link merged
        through a fixed joint, such as a foot, is a frame of its own)."""
        return xz(self._point_vector(link, offset))

    def point_jacobian(self, link: str, offset=(0.0, 0.0, 0.0)) -> sp.Matrix:
        """∂(x, z)/∂q of the point, derived on the planar terms (not by sp.jacobian)."""
        vec = self._point_vector(link, offset)
        return sp.Matrix.hstack(*[xz(derivative(vec, q)) for q in self.coordinates])

    def point_bias(self, link: str, offset=(0.0, 0.0, 0.0)) -> sp.Matrix:
        """J̇q̇ = Σ_jk q̇_j q̇_k ∂²p/∂q_j∂q_k of the point."""
        vec = self._point_vector(link, offset)
        total: dict = {}
        for qj, vj in zip(self.coordinates, self.velocities):
            dj = derivative(vec, qj)
            for qk, vk in zip(self.coordinates, self.velocities):
                for key, c in derivative(dj, qk).items():
                    add_term(total, *key, c * vj * vk)
        return xz(total)

    def link_pitch(self, link: str) -> sp.Expr:
        """ψ of ``link``: its frame is R_y(−ψ)·C in the world (linear in q)."""
        return self._pose(link).pitch

    def link_rotation(self, link: str) -> np.ndarray:
        """C of ``link``: the constant part of its frame's rotation R_y(−ψ)·C."""
        return self._pose(link).rotation.copy()

    def stick_figure(self, colours: Mapping[str, str] | None = None, labels=None):
        """A function x ↦ polylines of the robot at state x, for plots (the format of the
        built-in models' ``stick_figure``): the base as the line through the origins of its
        child joints, and per chain from the base the link origins down to each leaf.  A
        chain through a merged joint is drawn once (its primary coincides with it in x–z).
        ``colours``/``labels``: by the name of the chain's first joint."""
        robot, merged = self.urdf, set(self.merged_joints)
        chains = []
        for first in robot.children(robot.root):
            stack = [(first, [robot.root])]
            while stack:
                joint, path = stack.pop()
                if joint.name in merged:
                    continue
                path = path + [joint.child]
                kids = robot.children(joint.child)
                if not kids:
                    chains.append((first.name, path))
                stack += [(k, path) for k in kids]
        links = sorted({link for _, path in chains for link in path})
        points = sp.Matrix.hstack(*[self.point(link) for link in links]) if links else None
        at = sp.lambdify([self.coordinates], points, "numpy")
        base = sorted({c.child for c in robot.children(robot.root)} & set(links),
                      key=lambda link: float(self._pose(link).offset[0]))
        palette = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple")
        colours, labels = dict(colours or {}), dict(labels or {})

        def figure(x):
            values = np.asarray(at(np.asarray(x, dtype=float)[:len(self.coordinates)]))
            where = {link: values[:, i] for i, link in enumerate(links)}
            lines = [{"points": [where[b] for b in base], "colour": "k", "width": 3,
                      "label": "base"}]
            seen = []
            for first, path in chains:
                if first not in seen:
                    seen.append(first)
                lines.append({"points": [where[link] for link in path[1:]],
                              "colour": colours.get(first, palette[seen.index(first) % 5]),
                              "width": 1.5, "marker": "o",
                              "label": labels.get(first, first)})
            return lines

        return figure


def _identifier(name: str) -> str:
    text = "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    return text if text.isidentifier() else f"j_{text}"


def _planar_axis(robot: UrdfRobot, joint, world) -> None:
    lateral = abs(world[1])
    if joint.type == "prismatic":
        if lateral > AXIS_TOLERANCE:
            raise UrdfError(f"{robot.source}: joint {joint.name!r}: its axis slides out of the "
                            f"x–z plane (world axis {np.round(world, 6).tolist()}); fix it "
                            f"(fixed_joints={{{joint.name!r}: 0.0}}) for a planar model")
    elif abs(lateral - 1.0) > AXIS_TOLERANCE:
        raise UrdfError(f"{robot.source}: joint {joint.name!r}: its axis is not the lateral "
                        f"axis y (world axis {np.round(world, 6).tolist()}); fix it "
                        f"(fixed_joints={{{joint.name!r}: 0.0}}) for a planar model")


class _Builder:
    """Walks the tree once: link poses, coordinates, joint values."""

    def __init__(self, robot, base, coordinates, fixed, merge, names, base_names):
        self.robot, self.fixed, self.merge = robot, dict(fixed), dict(merge)
        self.absolute = coordinates == "absolute"
        self.names = dict(names)
        self.coords: list[sp.Symbol] = []
        self.angles: dict[str, sp.Expr] = {}       # URDF joint value
        self.pitch_of: dict[str, sp.Expr] = {}     # relative pitch of a joint's child
        self.slide_of: dict[str, tuple] = {}       # prismatic: (coordinate, world axis)
        self.coordinate_of: dict[str, str] = {}
        self.poses: dict[str, _LinkPose] = {}
        if base == "floating":
            x, z, theta = (sp.Symbol(n) for n in base_names)
            self.coords += [x, z, theta]
            origin, pitch = vector_sum(rotated(sp.Integer(0), (x, z))), theta
        elif base == "fixed":
            origin, pitch = {}, sp.Integer(0)
        else:
            raise UrdfError(f"base must be 'floating' or 'fixed', not {base!r}")
        self.base_pitch = pitch
        self.poses[robot.root] = _LinkPose(pitch, np.eye(3), origin, robot.root, np.zeros(2))

    def walk(self) -> None:
        for name in list(self.fixed) + list(self.merge):
            self.robot.joint(name)           # unknown names are errors
        for name, primary in self.merge.items():
            if primary in self.merge or primary in self.fixed or not \
                    self.robot.joint(primary).movable:
                raise UrdfError(f"{self.robot.source}: merge: joint {name!r} is merged into "
                                f"{primary!r}, which is not a kept movable joint")
        order = self.robot.tree_order()
        position = {j.name: i for i, j in enumerate(order)}
        for name, primary in self.merge.items():
            if position[primary] > position[name]:
                raise UrdfError(f"{self.robot.source}: merge: joint {primary!r} must come "
                                f"before {name!r} in the tree order")
        for joint in order:
            self._joint(joint)

    def _coordinate(self, joint) -> sp.Symbol:
        name = self.names.get(joint.name, _identifier(joint.name))
        symbol = sp.Symbol(name)
        if symbol in self.coords:
            raise UrdfError(f"{self.robot.source}: coordinate name {name!r} used twice")
        self.coords.append(symbol)
        self.coordinate_of[joint.name] = name
        return symbol

    def _joint(self, joint) -> None:
        parent = self.poses[joint.parent]
        shift = parent.rotation @ np.asarray(joint.xyz)
        rotation = parent.rotation @ np.asarray(joint.rotation)
        origin = vector_sum(parent.origin,
                            rotated(parent.pitch, (number(shift[0]), number(shift[2]))))
        world = rotation @ np.asarray(joint.axis)      # the axis in the parent body's frame
        if not joint.movable or joint.name in self.fixed:
            self._held(joint, parent, shift, rotation, origin, world)
            return
        _planar_axis(self.robot, joint, world)
        if joint.type == "prismatic":
            pitch, origin = parent.pitch, self._slide(joint, parent, origin, world)
        else:
            pitch = parent.pitch + self._turn(joint, parent, world)
        self.poses[joint.child] = _LinkPose(pitch, rotation, origin, joint.child, np.zeros(2))

    def _held(self, joint, parent, shift, rotation, origin, world) -> None:
        """A fixed joint, or a movable one held at its ``fixed_joints`` value: its child
        joins the parent's rigid body."""
        value = float(self.fixed.get(joint.name, 0.0))
        offset = parent.offset + shift[[0, 2]]
        if joint.type == "prismatic":
            slide = value * world
            origin = vector_sum(origin,
                                rotated(parent.pitch, (number(slide[0]), number(slide[2]))))
            offset = offset + slide[[0, 2]]
        elif joint.movable:
            rotation = rotation @ axis_rotation(joint.axis, value)
        self.poses[joint.child] = _LinkPose(parent.pitch, rotation, origin, parent.body, offset)

    def _slide(self, joint, parent, origin, world) -> dict:
        """A kept prismatic joint: the child's origin moved by d along the in-plane axis."""
        if joint.name in self.merge:
            d, axis = self.slide_of[self.merge[joint.name]]
            if not np.allclose(axis[[0, 2]], world[[0, 2]], atol=AXIS_TOLERANCE):
                raise UrdfError(f"{self.robot.source}: merge: prismatic joint {joint.name!r} "
                                f"slides along another axis than {self.merge[joint.name]!r}")
            self.coordinate_of[joint.name] = str(d)
        else:
            d = self._coordinate(joint)
            self.slide_of[joint.name] = (d, world)
        self.angles[joint.name] = d
        return vector_sum(origin, rotated(parent.pitch,
                                          (d * number(world[0]), d * number(world[2]))))

    def _turn(self, joint, parent, world) -> sp.Expr:
        """A kept revolute joint: the child's pitch relative to its parent (in q)."""
        sigma = -int(round(world[1]))           # pitch of the child per unit joint value
        if joint.name in self.merge:
            primary = self.merge[joint.name]
            relative = self.pitch_of[primary]
            self.coordinate_of[joint.name] = self.coordinate_of[primary]
        else:
            q = self._coordinate(joint)
            relative = (self.base_pitch + q - parent.pitch) if self.absolute else sigma * q
        self.pitch_of[joint.name] = relative
        self.angles[joint.name] = sp.expand(sigma * relative)
        return relative


def _link_masses(robot: UrdfRobot, uncertain: Sequence[Uncertain]):
    """Per link: [(mass, com (3, link frame), lateral inertia about the com or None)], the
    parameter symbols, nominal values and half-widths, in the order given."""
    items = {link.name: [[number(link.inertial.mass), [number(c) for c in link.inertial.com],
                          np.asarray(link.inertial.inertia, dtype=float), None]]
             for link in robot.links}
    symbols, nominal, delta = [], [], []
    for spec in uncertain:
        symbol = _symbol(spec.symbol)
        if symbol in symbols:
            raise UrdfError(f"{robot.name}: parameter {symbol} declared twice")
        symbols.append(symbol)
        delta.append(float(spec.delta))
        if isinstance(spec, Parameter):
            nominal.append(float(spec.nominal))
            continue
        robot.link(spec.link)
        entry = items[spec.link][0]
        if isinstance(spec, LinkMass):
            nominal.append(float(entry[0]) if spec.nominal is None else float(spec.nominal))
            entry[0] = symbol
        elif isinstance(spec, LinkInertia):
            # None: the URDF's, in the link's rotated frame, filled in by rigid_bodies
            nominal.append(None if spec.nominal is None else float(spec.nominal))
            entry[3] = symbol
        elif isinstance(spec, LinkCom):
            if spec.axis not in ("x", "y", "z"):
                raise UrdfError(f"LinkCom({spec.link!r}): axis must be x, y or z, not "
                                f"{spec.axis!r}")
            k = "xyz".index(spec.axis)
            nominal.append(float(entry[1][k]) if spec.nominal is None else float(spec.nominal))
            entry[1][k] = symbol
        elif isinstance(spec, Payload):
            nominal.append(float(spec.nominal))
            # a coordinate of ``at`` may be a declared parameter's symbol (3-D trees)
            at = [c if isinstance(c, sp.Symbol) else number(c) for c in spec.at]
            items[spec.link].append([symbol, at, np.zeros((3, 3)), None])
        else:
            raise UrdfError(f"unknown uncertain-parameter specification {spec!r}")
    return items, symbols, nominal, delta


def planar_robot(robot: UrdfRobot, *, base: str = "floating", coordinates: str = "relative",
                 fixed_joints: Mapping[str, float] | None = None,
                 merge: Mapping[str, str] | None = None,
                 names: Mapping[str, str] | None = None,
                 base_names: Sequence[str] = ("x", "z", "theta"),
                 uncertain: Sequence[Uncertain] = (), gravity: float = GRAVITY,
                 velocity_suffix: str = "dot") -> PlanarRobot:
    """The :class:`PlanarRobot` of ``robot`` (see the module docstring for the arguments)."""
    if coordinates not in ("relative", "absolute"):
        raise UrdfError(f"coordinates must be 'relative' or 'absolute', not {coordinates!r}")
    check_names(names or {}, base_names)
    check_uncertain(robot, uncertain)
    check_merge(robot, merge or {})
    builder = _Builder(robot, base, coordinates, fixed_joints or {}, merge or {}, names or {},
                       base_names)
    builder.walk()
    q = tuple(builder.coords)
    qd = tuple(sp.Symbol(f"{s}{velocity_suffix}") for s in q)
    items, symbols, nominal, delta = _link_masses(robot, uncertain)
    bodies = rigid_bodies(builder.poses, items, nominal, symbols)
    mass = mass_matrix_of(bodies, q)
    limits = tuple((j.name, j.lower, j.upper) for j in robot.tree_order()
                   if j.name in builder.angles and j.lower is not None
                   and j.name not in builder.merge)
    return PlanarRobot(
        name=robot.name, coordinates=q, velocities=qd, parameters=tuple(symbols),
        nominal_parameters=tuple(float(v) for v in nominal), delta_max=tuple(delta),
        mass_matrix=mass, gravity=gravity_of(bodies, q, gravity), coriolis=coriolis_of(mass, q, qd),
        joint_angles=tuple(builder.angles.items()), limits=limits,
        coordinate_of=tuple(builder.coordinate_of.items()),
        merged_joints=tuple(builder.merge), urdf=robot,
        _poses=tuple(builder.poses.items()))


__all__ = ["PlanarRobot", "planar_robot", "LinkMass", "LinkInertia", "LinkCom", "Payload",
           "Parameter", "Uncertain", "GRAVITY"]
