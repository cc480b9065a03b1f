"""A URDF robot in 3-D for a model file: coordinates, points and the ``rigid3d`` dynamics.

:func:`spatial_robot` is the 3-D counterpart of :func:`sqp_robust.model.planar_robot`
(docs/urdf.md, "Planning for a 3-D robot"): it builds the :class:`~.tree.RigidTree` of the
description (ZYX-Euler floating base, every joint), generates the tree's NumPy module once
(through the code cache when given one) and gives a model file what it writes its modes
with: the coordinates q = (x, y, z, yaw, pitch, roll, joints…) and velocities, the world
positions of the named points as SymPy expressions (for guards and constraints: foot
heights, sink speeds), the applied joint forces, and :meth:`SpatialRobot.dynamics` — a
:class:`~sqp_robust.model.Rigid3dDynamics` whose M, h, J_c and J̇_c q̇ are the generated code,
not SymPy (they would swell), evaluated by the ``rigid3d`` dynamics kind
(:mod:`sqp_robust.compiled.kinds.rigid3d`).

The point positions are the traced forward kinematics of the generated code
(:func:`~.algorithms.frame_points` on a tape) expanded into one expression each, so the
guards and the dynamics see the same points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import sympy as sp

from sqp_robust.compiled.rigid3d import algorithms
from sqp_robust.compiled.rigid3d.generate import cached_source
from sqp_robust.compiled.rigid3d.impact import pyramid_matrix
from sqp_robust.compiled.rigid3d.tape import Tape
from sqp_robust.compiled.rigid3d.tree import RigidTree, rigid_tree
from sqp_robust.model import Rigid3dDynamics, UrdfError, UrdfRobot


def _expanded(tape: Tape, expr) -> sp.Expr:
    """A tape value as one SymPy expression in the tape's inputs (definitions substituted)."""
    memo: dict = {}

    def walk(e):
        e = sp.sympify(e)
        subs = {}
        for s in e.free_symbols:
            if s in memo:
                subs[s] = memo[s]
                continue
            d = tape.definition(s)
            if d is not None:
                memo[s] = subs[s] = walk(d)
        return e.xreplace(subs) if subs else e

    return walk(expr)


@dataclass(frozen=True)
class SpatialRobot:
    """A 3-D tree with its generated code and its named points (name → (link, offset))."""

    tree: RigidTree
    points: tuple[tuple[str, str, tuple[float, float, float]], ...]
    source: str
    coordinates: tuple[sp.Symbol, ...]
    velocities: tuple[sp.Symbol, ...]
    positions: tuple[sp.Matrix, ...]
    min_margin: float = 1e-6

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        return self.tree.parameters

    @property
    def nominal_parameters(self) -> tuple[float, ...]:
        return self.tree.nominal_parameters

    @property
    def delta_max(self) -> tuple[float, ...]:
        return self.tree.delta_max

    @property
    def point_names(self) -> tuple[str, ...]:
        return tuple(name for name, _, _ in self.points)

    @property
    def joints(self) -> tuple[sp.Symbol, ...]:
        """The coordinates after the floating base's six (or all of a fixed base)."""
        return self.coordinates[6:] if self.tree.base == "floating" else self.coordinates

    def point(self, name: str) -> sp.Matrix:
        """World position (x, y, z) of the point ``name``, a SymPy column in q."""
        try:
            return self.positions[self.point_names.index(name)]
        except ValueError:
            raise UrdfError(f"{self.tree.name}: no point {name!r} (points: "
                            f"{', '.join(self.point_names)})") from None

    def point_velocity(self, name: str) -> sp.Matrix:
        """World velocity of the point, ∂p/∂q q̇ (SymPy, in q and q̇)."""
        p = self.point(name)
        return p.jacobian(sp.Matrix(self.coordinates)) * sp.Matrix(self.velocities)

    def joint_forces(self, torques: Mapping[str, sp.Expr]) -> sp.Matrix:
        """The generalised force of joint torques {coordinate name: torque} (zero on the
        floating base's coordinates and on joints not named)."""
        names = [str(s) for s in self.coordinates]
        for name in torques:
            if name not in names[6 if self.tree.base == "floating" else 0:]:
                raise UrdfError(f"{self.tree.name}: joint_forces: {name!r} is not a joint "
                                f"coordinate ({', '.join(str(s) for s in self.joints)})")
        return sp.Matrix([sp.sympify(torques.get(name, 0)) for name in names])

    def dynamics(self, forces, contacts: Sequence[str] = ()) -> Rigid3dDynamics:
        """The ``rigid3d`` dynamics of a mode with the named points held (``contacts``) and
        the applied generalised force ``forces`` (n; e.g. :meth:`joint_forces`)."""
        return Rigid3dDynamics(self.source, self.point_names, self.tree.parameters,
                               tuple(str(s) for s in self.coordinates), sp.Matrix(forces),
                               tuple(contacts), self.min_margin)

    def contact_points(self) -> dict[str, sp.Matrix]:
        """{point name: world position}: the model's ``contact_points``."""
        return dict(zip(self.point_names, self.positions))


def friction_pyramid(contact: str, mu, facets: int = 4, impulse: bool = False) -> dict:
    """The rows of the friction pyramid inscribed in the cone μF_z ≥ ‖(F_x, F_y)‖
    (:func:`~.impact.pyramid_matrix`: the normal row and one row per facet) in the force
    symbols ``{contact}_Fx/_Fy/_Fz`` (or, with ``impulse``, the impact impulse's
    ``{contact}_Lx/_Ly/_Lz``): {name: expression ≥ 0}, names ``{contact}_Fz`` /
    ``{contact}_facet{i}`` (``{contact}_impulse_z`` / ``{contact}_impact_facet{i}``)."""
    letter = "L" if impulse else "F"
    f = sp.symbols(f"{contact}_{letter}x {contact}_{letter}y {contact}_{letter}z")
    A = pyramid_matrix(float(mu), facets)
    rows = {}
    for i, row in enumerate(A):
        expr = sum(sp.Float(float(a)) * s for a, s in zip(row, f) if a != 0.0)
        name = (f"{contact}_impulse_z" if impulse else f"{contact}_Fz") if i == 0 else \
            f"{contact}_{'impact_' if impulse else ''}facet{i - 1}"
        rows[name] = expr
    return rows


def spatial_robot(description: UrdfRobot, points: Mapping[str, tuple], *,
                  uncertain: Sequence = (), names: Optional[Mapping[str, str]] = None,
                  base: str = "floating", cache=None, min_margin: float = 1e-6) -> SpatialRobot:
    """The 3-D robot of ``description`` with named ``points`` {name: (link, offset (3,))}.

    ``uncertain``: the parameters (:class:`~sqp_robust.model.LinkMass`, ``Payload`` — whose
    position may hold a ``Parameter``'s symbol —, ``LinkCom``, ``Parameter``), in the order
    of the model's parameters; ``cache``: a code cache (``lookup``/``store``, as
    :class:`~sqp_robust.compiled.codecache.CodeCache`) for the generated tree module (cold:
    about 30 s CPU for Solo-12; each tree is generated once per process).  A model file
    needs none: ``load_model_file`` caches its whole generated code (and a cache written
    inside its build would make the build uncacheable).
    """
    tree = rigid_tree(description, base=base, uncertain=uncertain, names=names)
    declared = set(tree.parameters)
    for body in tree.bodies:
        stray = (sp.sympify(body.mass).free_symbols | body.moment.free_symbols
                 | body.inertia.free_symbols) - declared
        if stray:
            raise UrdfError(f"{tree.name}: {', '.join(sorted(map(str, stray)))} used in an "
                            "inertia but not declared (add a Parameter to uncertain)")
    listed = []
    for name, spec in points.items():
        if not str(name).isidentifier():
            raise UrdfError(f"points: {name!r} is not an identifier")
        link, offset = (spec, (0.0, 0.0, 0.0)) if isinstance(spec, str) else spec
        if link not in tree.frames:
            raise UrdfError(f"points[{name!r}]: no link {link!r} in {tree.name}")
        listed.append((str(name), str(link), tuple(float(c) for c in offset)))
    q = tuple(sp.Symbol(c) for c in tree.coordinates)
    qd = tuple(sp.Symbol(f"{c}dot") for c in tree.coordinates)
    tape = Tape()
    kin = algorithms.frame_points(tree, tape, list(q), [0] * tree.n, [0] * tree.n,
                                  [(link, offset) for _, link, offset in listed])
    positions = tuple(sp.Matrix([_expanded(tape, e) for e in pos]) for pos, _, _ in kin)
    _, source, _ = cached_source(tree, [(link, offset) for _, link, offset in listed], cache)
    return SpatialRobot(tree, tuple(listed), source, q, qd, positions, float(min_margin))
