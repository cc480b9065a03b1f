"""Symbolic definition of a parametric hybrid system (paper §III–IV).

A :class:`HybridModel` is what a user writes in SymPy: named modes with their continuous
dynamics and constraint functions, and transitions between modes with a guard and a reset map.
It is *only* a definition — nothing here evaluates numbers.  ``sqp_robust.codegen`` derives
every derivative from it and prints a plain NumPy module; the solver only ever sees that
generated module (through :mod:`sqp_robust.compiled.model`).

Two kinds of continuous dynamics are supported:

* :class:`ExplicitDynamics` — ẋ = f(x, u, p, t) given directly (bouncing ball, SLIP).
* :class:`LagrangianDynamics` — M(q, p) q̈ = Q(q, q̇, u, p, t) + J_cᵀ λ with the contact points
  of the mode held fixed (J_c q̈ + J̇_c q̇ = 0); the state is x = (q, q̇) and the contact forces λ
  are available to the mode's constraint functions (planar quadruped).

Transitions carry a guard g(x, u, p, t) (the switch happens when g crosses zero from above)
and a reset: an explicit map T(x, u, p, t), :data:`IDENTITY`, or :class:`PlasticImpact`
(q̇⁺ = (I − M⁻¹J_cᵀ(J_c M⁻¹ J_cᵀ)⁻¹ J_c) q̇⁻ with the contacts of the target mode).  A
plastic impact's transition may carry constraints of its own in the impact impulse Λ of every
contact of the target mode, the symbols ``{contact}_Lx``/``_Lz`` (M(q̇⁺ − q̇⁻) = J_cᵀΛ, the
impulse of the ground on the foot; e.g. the friction cone μΛ_z ± Λ_x ≥ 0 of the impact).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence, Union

import sympy as sp


class ModelError(ValueError):
    """A hybrid model definition is inconsistent (raised on construction)."""


@dataclass(frozen=True)
class ExplicitDynamics:
    """ẋ = rhs(x, u, p, t)."""

    rhs: sp.Matrix


@dataclass(frozen=True)
class LagrangianDynamics:
    """M(q, p) q̈ = forces(q, q̇, u, p, t) + J_cᵀ λ, with the named contact points pinned.

    ``forces`` is the full generalised force (inputs, springs, dampers, gravity, minus the
    Coriolis/centrifugal terms h(q, q̇)); ``contacts`` names entries of
    :attr:`HybridModel.contact_points` that are held fixed in this mode.
    """

    mass_matrix: sp.Matrix
    forces: sp.Matrix
    contacts: tuple[str, ...] = ()


@dataclass(frozen=True)
class Rigid3dDynamics:
    """M(q, p) q̈ + h(q, q̇, p) = forces(x, u, p, t) + J_cᵀ λ of a 3-D rigid-body tree, the
    named contact points pinned (J_c q̈ + J̇_c q̇ = 0, three rows each, world axes).

    M, h = C q̇ + g, J_c and J̇_c q̇ are not SymPy expressions: they are the generated module
    ``source`` of :mod:`sqp_robust.compiled.rigid3d` (traced RNEA/CRBA with exact first and
    second derivatives), which evaluates them numerically (the dynamics kind ``rigid3d``).
    ``points`` names the generated module's points in order (the model's contact points
    among them), ``tree_parameters`` the model parameters the tree reads, in the generated
    order (p_0, p_1, …), ``coordinates`` the tree's coordinate names, ``min_margin`` the
    least cos(pitch) of the ZYX-Euler base that is evaluated (docs/urdf.md, "3-D dynamics").
    ``forces`` is the applied generalised force (joint torques, in SymPy) without h.
    Build it with :meth:`sqp_robust.compiled.rigid3d.SpatialRobot.dynamics`.
    """

    source: str
    points: tuple[str, ...]
    tree_parameters: tuple[sp.Symbol, ...]
    coordinates: tuple[str, ...]
    forces: sp.Matrix
    contacts: tuple[str, ...] = ()
    min_margin: float = 1e-6

    def __hash__(self) -> int:          # the source is large: hash what identifies the tree
        return hash((len(self.source), self.points, self.coordinates, self.contacts))


Dynamics = Union[ExplicitDynamics, LagrangianDynamics, Rigid3dDynamics]


@dataclass(frozen=True)
class PlasticImpact:
    """Perfectly plastic impact onto the contact set of the transition's target mode; q⁺ = q⁻."""


IDENTITY = "identity"
Reset = Union[sp.Matrix, PlasticImpact, str]


@dataclass(frozen=True)
class Mode:
    """One domain of the hybrid system: its dynamics and its named scalar constraints c ≥ 0."""

    name: str
    dynamics: Dynamics
    constraints: tuple[tuple[str, sp.Expr], ...] = ()

    @property
    def constraint_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.constraints)


@dataclass(frozen=True)
class Transition:
    """Switch ``source → target`` when ``guard`` reaches zero, then apply ``reset``.

    ``constraints`` (a :class:`PlasticImpact` only): named scalar functions c ≥ 0 of y⁻ and
    the impact impulse Λ of the target mode's contacts (symbols ``{contact}_Lx``/``_Lz``,
    :meth:`HybridModel.contact_impulse_symbols`), imposed at the planned impact.
    """

    source: str
    target: str
    guard: sp.Expr
    reset: Reset = IDENTITY
    constraints: tuple[tuple[str, sp.Expr], ...] = ()

    @property
    def constraint_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.constraints)


@dataclass(frozen=True)
class HybridModel:
    """A parametric hybrid system, validated on construction.

    Parameters
    ----------
    name : identifier of the model (also the generated module's name).
    states, inputs, parameters : SymPy symbols, in order.
    modes, transitions : the hybrid structure.
    time : the time symbol t (dynamics may depend on it explicitly).
    nominal_parameters : p_n, the model's default nominal parameter values.
    coordinates : for Lagrangian modes, the generalised coordinates q; the state must then be
        (q, q̇) with q̇ given in ``velocities``.
    contact_points : name → position of the point in world coordinates (a 2- or 3-vector in q);
        a contact's force components are the symbols ``contact_force_symbols(name)``.
    description : one line for ``sqp-robust list``.
    units : (name, unit) pairs for axis labels and summaries: any state, input, parameter or
        constraint name (e.g. ``("z", "m")``, ``("F_ground", "N")``); optional, free text.
    """

    name: str
    states: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    parameters: tuple[sp.Symbol, ...]
    modes: tuple[Mode, ...]
    transitions: tuple[Transition, ...]
    time: sp.Symbol = sp.Symbol("t")
    nominal_parameters: tuple[float, ...] = ()
    coordinates: tuple[sp.Symbol, ...] = ()
    velocities: tuple[sp.Symbol, ...] = ()
    contact_points: tuple[tuple[str, sp.Matrix], ...] = ()
    description: str = ""
    units: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        _validate(self)

    # -- lookups -------------------------------------------------------------------------
    @property
    def n_x(self) -> int:
        return len(self.states)

    @property
    def n_u(self) -> int:
        return len(self.inputs)

    @property
    def n_p(self) -> int:
        return len(self.parameters)

    def mode(self, name: str) -> Mode:
        for mode in self.modes:
            if mode.name == name:
                return mode
        raise KeyError(name)

    def unit(self, name: str) -> str:
        """The declared unit of a state, input, parameter or constraint ("" if none)."""
        return dict(self.units).get(name, "")

    def contact_point(self, name: str) -> sp.Matrix:
        return dict(self.contact_points)[name]

    def contact_force_symbols(self, contact: str) -> tuple[sp.Symbol, ...]:
        """The force components (F_x, F_z) or (F_x, F_y, F_z) of contact point ``contact``."""
        dim = len(self.contact_point(contact))
        axes = ("x", "z") if dim == 2 else ("x", "y", "z")[:dim]
        return tuple(sp.Symbol(f"{contact}_F{axis}") for axis in axes)

    def contact_impulse_symbols(self, contact: str) -> tuple[sp.Symbol, ...]:
        """The impact impulse components (Λ_x, Λ_z) or (Λ_x, Λ_y, Λ_z) of ``contact``."""
        return tuple(sp.Symbol(f"{contact}_L{str(f).rsplit('_F', 1)[1]}")
                     for f in self.contact_force_symbols(contact))

    def transition_impulse_symbols(self, tr: "Transition") -> tuple[sp.Symbol, ...]:
        """Λ of a plastic impact: the impulse symbols of the target mode's contacts, stacked
        in the listed order (none for other resets)."""
        if not isinstance(tr.reset, PlasticImpact):
            return ()
        return tuple(s for c in self.mode(tr.target).dynamics.contacts
                     for s in self.contact_impulse_symbols(c))

    def mode_force_symbols(self, mode: Mode) -> tuple[sp.Symbol, ...]:
        """λ of a mode: the force symbols of its contacts, stacked in the listed order."""
        if not isinstance(mode.dynamics, (LagrangianDynamics, Rigid3dDynamics)):
            return ()
        return tuple(s for c in mode.dynamics.contacts for s in self.contact_force_symbols(c))

    def guard_force_symbols(self, tr: "Transition") -> tuple[sp.Symbol, ...]:
        """λ of a guard on contact forces: the source mode's force symbols (all of them, in
        :meth:`mode_force_symbols` order) when the guard uses any, else () — a liftoff guard
        ``foot_Fz`` is g(y, λ(y)) with λ the source mode's contact forces."""
        forces = self.mode_force_symbols(self.mode(tr.source))
        used = set(sp.sympify(tr.guard).free_symbols)
        return forces if used & set(forces) else ()


def _as_column(expr, what: str) -> sp.Matrix:
    try:
        matrix = sp.Matrix(expr)
    except Exception as exc:  # noqa: BLE001 - re-raised with context
        raise ModelError(f"{what}: not a SymPy matrix ({exc})") from None
    if matrix.shape[1] != 1:
        raise ModelError(f"{what}: expected a column vector, got shape {matrix.shape}")
    return matrix


def _check_symbols(expr, allowed: set, what: str, hint: str = "") -> None:
    stray = set(sp.sympify(expr).free_symbols) - allowed
    if stray:
        names = ", ".join(sorted(str(s) for s in stray))
        raise ModelError(f"{what} uses {names}, which is not a declared state, input, parameter "
                         f"or time symbol{hint}")


def _force_hint(model: "HybridModel", mode: Mode) -> str:
    """For constraints of Lagrangian models: the contact-force names the mode provides."""
    if not model.contact_points:
        return ""
    forces = model.mode_force_symbols(mode)
    if forces:
        return (f" (contact forces are named {{contact}}_Fx/_Fz; expected names in mode "
                f"{mode.name}: {', '.join(str(f) for f in forces)})")
    known = ", ".join(str(f) for c, _ in model.contact_points
                      for f in model.contact_force_symbols(c))
    return (f" (mode {mode.name} holds no contact, so it has no contact forces; forces "
            f"{known} exist only in modes whose LagrangianDynamics(contacts=...) lists them)")


def _validate(model: HybridModel) -> None:
    if not model.name.isidentifier():
        raise ModelError(f"model name {model.name!r} is not a Python identifier")
    declared = list(model.states) + list(model.inputs) + list(model.parameters) + [model.time]
    if len(set(declared)) != len(declared):
        raise ModelError(f"model {model.name}: a symbol is declared twice among states, inputs, "
                         "parameters and time")
    if model.nominal_parameters and len(model.nominal_parameters) != model.n_p:
        raise ModelError(f"model {model.name}: {len(model.nominal_parameters)} nominal parameter "
                         f"values for {model.n_p} parameters")
    if not model.modes:
        raise ModelError(f"model {model.name}: no modes")
    names = [m.name for m in model.modes]
    if len(set(names)) != len(names):
        raise ModelError(f"model {model.name}: duplicate mode names {names}")
    for name in names:
        if not name.isidentifier():
            raise ModelError(f"mode name {name!r} is not a Python identifier")
    _validate_coordinates(model)
    for mode in model.modes:
        _validate_mode(model, mode, set(declared))
    for tr in model.transitions:
        _validate_transition(model, tr, set(declared), names)
    pairs = [(t.source, t.target) for t in model.transitions]
    if len(set(pairs)) != len(pairs):
        raise ModelError(f"model {model.name}: two transitions share a source and a target")
    _validate_units(model)


def _validate_units(model: HybridModel) -> None:
    """``units`` names declared quantities only, each with a non-empty string."""
    named = [str(s) for s in (*model.states, *model.inputs, *model.parameters)]
    named += [c for mode in model.modes for c in mode.constraint_names]
    named += [c for tr in model.transitions for c in tr.constraint_names]
    for name, unit in model.units:
        if name not in named:
            raise ModelError(f"model {model.name}: units[{name!r}]: not a state, input, "
                             f"parameter or constraint of the model (those are: "
                             f"{', '.join(dict.fromkeys(named))})")
        if not isinstance(unit, str) or not unit.strip():
            raise ModelError(f"model {model.name}: units[{name!r}] must be a non-empty string "
                             f"such as \"m\" or \"N\", got {unit!r}")


def _validate_coordinates(model: HybridModel) -> None:
    if model.coordinates:
        n_q = len(model.coordinates)
        if tuple(model.states) != tuple(model.coordinates) + tuple(model.velocities):
            raise ModelError(f"model {model.name}: with coordinates q the states must be (q, q̇) "
                             "in that order")
        if len(model.velocities) != n_q:
            raise ModelError(f"model {model.name}: {len(model.velocities)} velocities for "
                             f"{n_q} coordinates")
    for cname, pos in model.contact_points:
        _as_column(pos, f"contact point {cname}")
        _check_symbols(pos, set(model.coordinates) | set(model.parameters),
                       f"contact point {cname}")


def _validate_mode(model: HybridModel, mode: Mode, base: set) -> None:
    where = f"mode {mode.name}"
    dyn = mode.dynamics
    allowed = set(base)
    if isinstance(dyn, ExplicitDynamics):
        rhs = _as_column(dyn.rhs, f"{where} dynamics")
        if rhs.shape[0] != model.n_x:
            raise ModelError(f"{where}: dynamics has {rhs.shape[0]} rows for "
                             f"{model.n_x} states")
        _check_symbols(rhs, base, f"{where} dynamics")
    elif isinstance(dyn, LagrangianDynamics):
        _validate_lagrangian(model, mode, base)
        allowed |= set(model.mode_force_symbols(mode))
    elif isinstance(dyn, Rigid3dDynamics):
        _validate_rigid3d(model, mode, base)
        allowed |= set(model.mode_force_symbols(mode))
    else:
        raise ModelError(f"{where}: dynamics must be ExplicitDynamics, LagrangianDynamics or "
                         "Rigid3dDynamics")
    cnames = mode.constraint_names
    if len(set(cnames)) != len(cnames):
        raise ModelError(f"{where}: duplicate constraint names {cnames}")
    for cname, expr in mode.constraints:
        if not cname.isidentifier():
            raise ModelError(f"{where}: constraint name {cname!r} is not an identifier")
        _check_symbols(expr, allowed, f"{where} constraint {cname}", _force_hint(model, mode))


def _validate_lagrangian(model: HybridModel, mode: Mode, base: set) -> None:
    where, dyn = f"mode {mode.name}", mode.dynamics
    if not model.coordinates:
        raise ModelError(f"{where}: Lagrangian dynamics need model coordinates q")
    n_q = len(model.coordinates)
    mass = sp.Matrix(dyn.mass_matrix)
    if mass.shape != (n_q, n_q):
        raise ModelError(f"{where}: mass matrix is {mass.shape}, expected ({n_q}, {n_q})")
    if mass != mass.T:
        raise ModelError(f"{where}: mass matrix is not symmetric")
    _check_symbols(mass, set(model.coordinates) | set(model.parameters),
                   f"{where} mass matrix")
    forces = _as_column(dyn.forces, f"{where} forces")
    if forces.shape[0] != n_q:
        raise ModelError(f"{where}: forces has {forces.shape[0]} rows for {n_q} "
                         "coordinates")
    _check_symbols(forces, base, f"{where} forces")
    contacts = dict(model.contact_points)
    for c in dyn.contacts:
        if c not in contacts:
            raise ModelError(f"{where}: unknown contact point {c!r} "
                             f"(known: {sorted(contacts)})")


def _validate_rigid3d(model: HybridModel, mode: Mode, base: set) -> None:
    """A 3-D rigid-body mode: q is the tree's coordinates, its contacts are points of the
    tree and contact points of the model, the tree's parameters are model parameters."""
    where, dyn = f"mode {mode.name}", mode.dynamics
    names = tuple(str(s) for s in model.coordinates)
    if names != tuple(dyn.coordinates):
        raise ModelError(f"{where}: the model coordinates ({', '.join(names)}) are not the "
                         f"3-D tree's ({', '.join(dyn.coordinates)})")
    forces = _as_column(dyn.forces, f"{where} forces")
    if forces.shape[0] != len(names):
        raise ModelError(f"{where}: forces has {forces.shape[0]} rows for {len(names)} "
                         "coordinates")
    _check_symbols(forces, base, f"{where} forces")
    stray = [str(s) for s in dyn.tree_parameters if s not in model.parameters]
    if stray:
        raise ModelError(f"{where}: the 3-D tree's parameters {', '.join(stray)} are not "
                         "model parameters")
    contacts = dict(model.contact_points)
    for c in dyn.contacts:
        if c not in contacts or c not in dyn.points:
            raise ModelError(f"{where}: contact {c!r} is not both a contact point of the model "
                             f"({', '.join(sorted(contacts))}) and a point of the 3-D tree "
                             f"({', '.join(dyn.points)})")
        if len(contacts[c]) != 3:
            raise ModelError(f"{where}: contact point {c!r} of a 3-D mode needs 3 components")
    for other in model.modes:
        if isinstance(other.dynamics, Rigid3dDynamics) and (
                other.dynamics.source != dyn.source or other.dynamics.points != dyn.points):
            raise ModelError(f"{where}: modes {other.name} and {mode.name} use different 3-D "
                             "trees (one generated tree per model)")


def _validate_transition(model: HybridModel, tr: Transition, base: set, names: list) -> None:
    where = f"transition {tr.source}->{tr.target}"
    for end in (tr.source, tr.target):
        if end not in names:
            raise ModelError(f"{where}: unknown mode {end!r} (modes: {names})")
    source = model.mode(tr.source)
    _check_symbols(tr.guard, base | set(model.mode_force_symbols(source)), f"{where} guard",
                   _force_hint(model, source))
    if isinstance(tr.reset, PlasticImpact):
        target = model.mode(tr.target)
        if not isinstance(target.dynamics, (LagrangianDynamics, Rigid3dDynamics)):
            raise ModelError(f"{where}: a plastic impact needs a Lagrangian or 3-D target "
                             "mode")
        if isinstance(target.dynamics, Rigid3dDynamics) and not target.dynamics.contacts:
            raise ModelError(f"{where}: a plastic impact needs contacts in its target mode")
    elif isinstance(tr.reset, str):
        if tr.reset != IDENTITY:
            raise ModelError(f"{where}: reset {tr.reset!r} is not 'identity'")
    else:
        reset = _as_column(tr.reset, f"{where} reset")
        if reset.shape[0] != model.n_x:
            raise ModelError(f"{where}: reset has {reset.shape[0]} rows for "
                             f"{model.n_x} states")
        _check_symbols(reset, base, f"{where} reset")
    _validate_transition_constraints(model, tr, base)


def _validate_transition_constraints(model: HybridModel, tr: Transition, base: set) -> None:
    """A transition's constraints: a plastic impact's, identifiers, in y and its impulses."""
    where = f"transition {tr.source}->{tr.target}"
    if not tr.constraints:
        return
    if not isinstance(tr.reset, PlasticImpact):
        raise ModelError(f"{where}: constraints need a PlasticImpact reset (they are "
                         "functions of the impact impulse)")
    names = tr.constraint_names
    if len(set(names)) != len(names):
        raise ModelError(f"{where}: duplicate constraint names {names}")
    impulses = model.transition_impulse_symbols(tr)
    hint = (f" (impact impulses are named {{contact}}_Lx/_Lz; expected names at this impact: "
            f"{', '.join(str(s) for s in impulses)})")
    for cname, expr in tr.constraints:
        if not cname.isidentifier():
            raise ModelError(f"{where}: constraint name {cname!r} is not an identifier")
        _check_symbols(expr, base | set(impulses), f"{where} constraint {cname}", hint)


def make_model(name: str, *, states: Sequence, inputs: Sequence, parameters: Sequence,
               modes: Sequence[Mode], transitions: Sequence[Transition],
               nominal_parameters: Sequence[float] = (), time=None,
               coordinates: Sequence = (), velocities: Sequence = (),
               contact_points: Mapping[str, sp.Matrix] | None = None,
               description: str = "", units: Mapping[str, str] | None = None) -> HybridModel:
    """Convenience constructor accepting lists and dicts.  ``units``: {name: unit} of any
    states, inputs, parameters and constraints (axis labels, summaries)."""
    return HybridModel(
        name=name, states=tuple(states), inputs=tuple(inputs), parameters=tuple(parameters),
        modes=tuple(modes), transitions=tuple(transitions),
        time=time if time is not None else sp.Symbol("t"),
        nominal_parameters=tuple(float(v) for v in nominal_parameters),
        coordinates=tuple(coordinates), velocities=tuple(velocities),
        contact_points=tuple((k, sp.Matrix(v)) for k, v in (contact_points or {}).items()),
        description=description,
        units=tuple(sorted((str(k), v) for k, v in (units or {}).items())))


def constraints(**named) -> tuple[tuple[str, sp.Expr], ...]:
    """``constraints(z=z, F_z=k*(l0 - z) + u)`` → the tuple form :class:`Mode` stores."""
    return tuple((k, sp.sympify(v)) for k, v in named.items())


def impact_cone(feet, mu) -> tuple[tuple[str, sp.Expr], ...]:
    """The friction cone of each foot's impact impulse, as a plastic impact's transition
    constraints: ``{foot}_impulse_z`` = Λ_z ≥ 0 and ``{foot}_impact_slip_pos/neg`` =
    μΛ_z ± Λ_x ≥ 0, in the impulse symbols ``{foot}_Lx``, ``{foot}_Lz`` (planar feet)."""
    rows = {}
    for foot in feet:
        lx, lz = sp.symbols(f"{foot}_Lx {foot}_Lz")
        rows.update({f"{foot}_impulse_z": lz, f"{foot}_impact_slip_pos": mu * lz + lx,
                     f"{foot}_impact_slip_neg": mu * lz - lx})
    return constraints(**rows)


__all__ = ["ModelError", "ExplicitDynamics", "LagrangianDynamics", "Rigid3dDynamics",
           "PlasticImpact", "IDENTITY",
           "Mode", "Transition", "HybridModel", "make_model", "constraints", "impact_cone"]
