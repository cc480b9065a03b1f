"""Code generation: a :class:`~sqp_robust.model.HybridModel` → one plain NumPy module.

For every mode and transition SymPy derives the value, the Jacobian and the second derivatives
of each expression group in the stacked argument vector y = (x, u, p, t) (plus the contact
forces λ for the constraints of a Lagrangian mode):

====================  ==================================================================
group                 expressions
====================  ==================================================================
``<mode>_f``          explicit dynamics f(x, u, p, t)
``<mode>_M``          mass matrix M(q, p), row-major flattened (Lagrangian modes)
``<mode>_Q``          generalised forces Q(q, q̇, u, p, t) (Lagrangian modes; of a
                      ``rigid3d`` mode the applied forces alone, without h)
``<mode>_J``          contact Jacobian J_c(q), row-major flattened (modes with contacts)
``<mode>_Jdqd``       contact acceleration bias J̇_c(q, q̇) q̇ (modes with contacts)
``<mode>_c``          the mode's constraint functions c(x, u, p, t[, λ])
``<a>_to_<b>_guard``  the guard g(x, u, p, t[, λ]) with u the input before the switch; λ
                      the source mode's contact forces when the guard uses them
                      (``META`` transition ``guard_forces``: a liftoff guard ``foot_Fz``)
``<a>_to_<b>_reset``  the explicit reset map T(x, u, p, t)
``<a>_to_<b>_c``      a plastic impact's constraints c(x, u, p, t, Λ) (when it has any)
====================  ==================================================================

A model with ``rigid3d`` modes (:class:`~sqp_robust.model.Rigid3dDynamics`) also carries its
tree's generated module as the string ``RIGID3D_SOURCE`` and ``META["rigid3d"]`` (the points,
coordinates, which model parameters the tree reads, the Euler margin); M, h, J_c and J̇_c q̇
of those modes are evaluated from it by :mod:`sqp_robust.compiled.kinds.rigid3d`.

And, for every Lagrangian mode, ``<mode>_dynamics_point``: the accelerations and contact
forces (q̈, λ) of the contact KKT system at one point, solved in straight-line code that
follows the sparsity of M and J (:mod:`codegen.kkt`), for the compiled kernels; with
contacts also ``<mode>_forces_point``, λ alone (for the constraints).

Second derivatives are exact and symbolic, so second-order sensitivities (∂Π/∂z, needed for
∂ρ/∂z) are exact too.  For Lagrangian modes the accelerations and contact forces are *not*
solved symbolically (that would blow up); :mod:`sqp_robust.compiled.model` solves the contact KKT
system numerically and differentiates it implicitly, twice, from these groups (the NumPy
reference), and ``<mode>_dynamics_point`` prints only the numerical elimination.
"""

from __future__ import annotations

import importlib
import pprint
from pathlib import Path

import sympy as sp

from sqp_robust.model import (ExplicitDynamics, HybridModel, LagrangianDynamics, PlasticImpact,
                              Rigid3dDynamics)

from .kkt import print_dynamics_point
from .printer import print_group

GENERATED_PACKAGE = "sqp_robust.models.generated"


def argument_symbols(model: HybridModel) -> list:
    """y = (x, u, p, t): the argument vector of every generated function."""
    return list(model.states) + list(model.inputs) + list(model.parameters) + [model.time]


def metadata(model: HybridModel) -> dict:
    """Plain-literal description of the model that the runtime needs (no SymPy at run time)."""
    modes = []
    for mode in model.modes:
        dyn = mode.dynamics
        entry = {"name": mode.name, "constraints": list(mode.constraint_names)}
        if isinstance(dyn, LagrangianDynamics):
            entry.update(kind="lagrangian", contacts=list(dyn.contacts),
                         forces=[str(s) for s in model.mode_force_symbols(mode)])
        elif isinstance(dyn, Rigid3dDynamics):
            entry.update(kind="rigid3d", contacts=list(dyn.contacts),
                         forces=[str(s) for s in model.mode_force_symbols(mode)],
                         points=[dyn.points.index(c) for c in dyn.contacts])
        else:
            entry.update(kind="explicit", contacts=[], forces=[])
        modes.append(entry)
    transitions = []
    for tr in model.transitions:
        if isinstance(tr.reset, PlasticImpact):
            target = model.mode(tr.target).dynamics
            kind = "rigid3d" if isinstance(target, Rigid3dDynamics) else "plastic"
        elif isinstance(tr.reset, str):
            kind = "identity"
        else:
            kind = "explicit"
        entry = {"source": tr.source, "target": tr.target, "reset": kind}
        if model.guard_force_symbols(tr):   # only then: the code of other models is unchanged
            entry["guard_forces"] = True
        if tr.constraints:      # only then: the code of models without them is unchanged
            entry.update(constraints=list(tr.constraint_names),
                         impulses=[str(s) for s in model.transition_impulse_symbols(tr)])
        transitions.append(entry)
    meta = {
        "name": model.name,
        "description": model.description,
        "states": [str(s) for s in model.states],
        "inputs": [str(s) for s in model.inputs],
        "parameters": [str(s) for s in model.parameters],
        "nominal_parameters": list(model.nominal_parameters),
        "n_q": len(model.coordinates),
        "contact_points": {name: len(pos) for name, pos in model.contact_points},
        "modes": modes,
        "transitions": transitions,
        "units": dict(model.units),
    }
    tree = _rigid3d(model)
    if tree is not None:        # only then: the code of other models is unchanged
        meta["rigid3d"] = {"points": list(tree.points), "coordinates": list(tree.coordinates),
                           "parameters": [model.parameters.index(s)
                                          for s in tree.tree_parameters],
                           "min_margin": float(tree.min_margin)}
    return meta


def _rigid3d(model: HybridModel):
    """The Rigid3dDynamics of the model's first 3-D mode (all share one tree), or None."""
    for mode in model.modes:
        if isinstance(mode.dynamics, Rigid3dDynamics):
            return mode.dynamics
    return None


def _contact_dynamics(model: HybridModel, mode):
    """(M, Q, J_c, J̇_c q̇) of a Lagrangian mode; J_c and the bias are None without contacts."""
    q, qd = sp.Matrix(model.coordinates), sp.Matrix(model.velocities)
    dyn = mode.dynamics
    if not dyn.contacts:
        return sp.Matrix(dyn.mass_matrix), sp.Matrix(dyn.forces), None, None
    pos = sp.Matrix.vstack(*[model.contact_point(c) for c in dyn.contacts])
    jac = pos.jacobian(q)
    return sp.Matrix(dyn.mass_matrix), sp.Matrix(dyn.forces), jac, (jac * qd).jacobian(q) * qd


def _mode_groups(model: HybridModel, mode) -> list[tuple[str, sp.Matrix, list, str]]:
    y = argument_symbols(model)
    dyn = mode.dynamics
    groups = []
    if isinstance(dyn, ExplicitDynamics):
        groups.append((f"{mode.name}_f", sp.Matrix(dyn.rhs), y, f"dynamics f of mode {mode.name}"))
    elif isinstance(dyn, Rigid3dDynamics):     # M, h, J, J̇q̇: the tree's code (RIGID3D_SOURCE)
        groups.append((f"{mode.name}_Q", sp.Matrix(dyn.forces), y,
                       f"applied generalised forces of 3-D mode {mode.name}"))
    else:
        mass, forces, jac, bias = _contact_dynamics(model, mode)
        groups.append((f"{mode.name}_M", mass.reshape(mass.shape[0] ** 2, 1), y,
                       f"mass matrix of mode {mode.name} (row-major)"))
        groups.append((f"{mode.name}_Q", forces, y, f"generalised forces of mode {mode.name}"))
        if jac is not None:
            groups.append((f"{mode.name}_J", jac.reshape(jac.shape[0] * jac.shape[1], 1), y,
                           f"contact Jacobian of mode {mode.name} (row-major)"))
            groups.append((f"{mode.name}_Jdqd", bias, y,
                           f"contact acceleration bias J̇q̇ of mode {mode.name}"))
    c_args = y + list(model.mode_force_symbols(mode))
    exprs = sp.Matrix([expr for _, expr in mode.constraints]) if mode.constraints \
        else sp.zeros(0, 1)
    groups.append((f"{mode.name}_c", exprs, c_args, f"constraints of mode {mode.name}"))
    return groups


def _dynamics_functions(model: HybridModel) -> list[str]:
    """``<mode>_dynamics_point`` of every Lagrangian mode and ``<mode>_forces_point`` of every
    one with contacts (:mod:`codegen.kkt`)."""
    texts = []
    for mode in model.modes:
        if isinstance(mode.dynamics, LagrangianDynamics):
            dynamics = _contact_dynamics(model, mode)
            for suffix, forces_only in (("dynamics", False), ("forces", True)):
                if forces_only and dynamics[2] is None:
                    continue
                text = print_dynamics_point(f"{mode.name}_{suffix}_point", mode.name,
                                            argument_symbols(model), *dynamics,
                                            forces_only=forces_only)
                if text is not None:
                    texts.append(text)
    return texts


def _transition_groups(model: HybridModel, tr) -> list[tuple[str, sp.Matrix, list, str]]:
    y = argument_symbols(model)
    stem = f"{tr.source}_to_{tr.target}"
    forces = list(model.guard_force_symbols(tr))     # a guard on the source mode's forces
    groups = [(f"{stem}_guard", sp.Matrix([tr.guard]), y + forces,
               f"guard of {tr.source}->{tr.target}")]
    if not isinstance(tr.reset, (PlasticImpact, str)):
        groups.append((f"{stem}_reset", sp.Matrix(tr.reset), y,
                       f"reset map of {tr.source}->{tr.target}"))
    if tr.constraints:
        groups.append((f"{stem}_c", sp.Matrix([expr for _, expr in tr.constraints]),
                       y + list(model.transition_impulse_symbols(tr)),
                       f"impact constraints of {tr.source}->{tr.target}"))
    return groups


def generate_source(model: HybridModel) -> str:
    """The full text of the generated module for ``model`` (deterministic)."""
    groups = []
    for mode in model.modes:
        groups += _mode_groups(model, mode)
    for tr in model.transitions:
        groups += _transition_groups(model, tr)
    header = (
        f'"""Generated code for the hybrid model `{model.name}` — DO NOT EDIT BY HAND.\n\n'
        f"Source: models/{model.name}.py (sqp_robust.models.{model.name}).\n"
        f"Regenerate with: sqp-robust codegen {model.name}\n\n"
        "Every function takes y = (x, u, p, t[, λ]) on the last axis, with any leading batch\n"
        "axes, and returns the value, Jacobian (_jac) or second derivatives (_hess).\n"
        "The _point functions (one point, written into out) are compiled by\n"
        "sqp_robust.kernels with numba, NumPy floating-point error model (x/0 = inf).\n"
        '"""\n\n'
        "import numpy\n\n"
        f"ARGUMENTS = {[str(s) for s in argument_symbols(model)]!r}\n\n"
        f"META = {pprint.pformat(metadata(model), width=96, sort_dicts=True)}\n"
    )
    tree = _rigid3d(model)
    if tree is not None:        # the 3-D tree's generated module, executed by the rigid3d kind
        header += f"\nRIGID3D_SOURCE = {tree.source!r}\n"
    return header + "\n\n" + "\n\n".join(_print_groups(groups) + _dynamics_functions(model))


def _print_groups(groups) -> list[str]:
    """Print every group once: a group identical to an earlier one (same expressions in the
    same arguments — e.g. the mass matrix and forces shared by all modes of a Lagrangian
    model) becomes an alias of its three functions instead of a second copy."""
    first: dict[str, str] = {}
    texts = []
    for name, exprs, args, what in groups:
        key = sp.srepr((sp.ImmutableMatrix(exprs), tuple(args)))
        if key in first:
            source = first[key]
            texts.append(f"# {what}: identical to {source}\n"
                         + "".join(f"{name}{suffix} = {source}{suffix}\n"
                                   for suffix in ("", "_jac", "_hess", "_point",
                                                  "_jac_directions", "_hess_pairs",
                                                  "_hess_compact")))
        else:
            first[key] = name
            texts.append(print_group(name, exprs, args, what))
    return texts


def generated_path(name: str) -> Path:
    package = importlib.import_module(GENERATED_PACKAGE)
    return Path(package.__file__).parent / f"{name}.py"


def build_model(name: str) -> HybridModel:
    """Import ``sqp_robust.models.<name>`` and call its ``build_model()``."""
    from sqp_robust.models import BUILTIN_MODELS, UnknownModelError

    if name not in BUILTIN_MODELS:
        raise UnknownModelError(name)
    return importlib.import_module(f"sqp_robust.models.{name}").build_model()


def regenerate(name: str, check: bool = False) -> bool:
    """Write (or with ``check`` compare) the generated module; returns True if it is current."""
    source = generate_source(build_model(name))
    path = generated_path(name)
    current = path.exists() and path.read_text() == source
    if not check and not current:
        from sqp_robust.common.io import write_text_atomic

        write_text_atomic(path, source)
    return current
