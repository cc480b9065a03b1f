"""The generated NumPy module of a 3-D rigid-body tree (docs/urdf.md, "3-D dynamics").

:func:`generate_source` traces the recursive algorithms of
:mod:`~sqp_robust.compiled.rigid3d.algorithms` on one :class:`~sqp_robust.compiled.rigid3d.tape.Tape`
and prints these functions (every argument batched over leading axes: q, v, a of shape
(..., n), p (..., n_p), lam (..., 3 n_points)):

=================================  ====================================================
``mass_matrix(q, p)``              M(q, p), (..., n, n) — CRBA
``inverse_dynamics(q, v, a, p)``   M a + h(q, v, p), (..., n) — RNEA; h = its value at a = 0
``inverse_dynamics_jac(q, v, a, p)``  ∂/∂(q, v, p) of it, (..., n, 2n + n_p)
``point_positions(q)``             the points' world positions, (..., n_points, 3)
``point_jacobians(q)``             their linear Jacobians (world axes), (..., n_points, 3, n)
``point_accelerations(q, v, a)``   J a + J̇ v, (..., n_points, 3); J̇ v at a = 0
``point_accelerations_jac(q, v, a)``  ∂/∂(q, v) of it, (..., 3 n_points, 2n)
``point_forces_jac(q, lam)``       ∂(J(q)ᵀ λ)/∂q, (..., n, n)
``kkt_second(q, v, a, lam, p, d1, d2)``  D²F[d₁, d₂], (..., n + 3 n_points), of the contact
                                   equations F = (M a + h − Jᵀλ, J a + J̇ v) in
                                   w = (q, v, a, λ, p) (directions d of that layout)
=================================  ====================================================

The derivatives are forward-mode derivatives of the traced program (exact, no finite
differences); ∂/∂a of the inverse dynamics is M and of the point accelerations J.
:func:`load` executes the source into a namespace, through a code cache when given one (an
object with ``lookup(key)`` and ``store(key, source, manifest)``, as
``sqp_robust.compiled.codecache.CodeCache``), keyed on the tree, the points and the environment.
"""

from __future__ import annotations

import dataclasses
import hashlib
import types
from typing import Sequence

import sympy as sp

from sqp_robust.compiled.build_record import environment_digest
from sqp_robust.compiled.rigid3d import algorithms
from sqp_robust.compiled.rigid3d.tape import Tape, directional, emit, jacobian
from sqp_robust.compiled.rigid3d.tree import RigidTree

Points = Sequence[tuple[str, tuple[float, float, float]]]


def symbols(prefix: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{prefix}_{i}") for i in range(n)]


def _renamed_parameters(tree: RigidTree) -> RigidTree:
    """The tree with its parameters as p_0, p_1, ... (collision-free local names)."""
    mapping = dict(zip(tree.parameters, symbols("p", len(tree.parameters))))
    bodies = tuple(dataclasses.replace(b, mass=sp.sympify(b.mass).xreplace(mapping),
                                       moment=b.moment.xreplace(mapping),
                                       inertia=b.inertia.xreplace(mapping))
                   for b in tree.bodies)
    return dataclasses.replace(tree, bodies=bodies)


def _flat(rows: list[dict], width: int, shape: tuple) -> list:
    """(index, value) pairs of a row-sparse Jacobian laid out as ``shape``."""
    out = []
    for r, row in enumerate(rows):
        for j, value in row.items():
            flat = r * width + j
            index, rest = [], flat
            for size in reversed(shape):
                index.append(rest % size)
                rest //= size
            out.append((tuple(reversed(index)), value))
    return out


def _second_derivatives(t: Tape, outputs: list, inputs: list) -> tuple[list, list, list]:
    """D²outputs[d₁, d₂] (two tangents on the tape) and the direction symbols d₁, d₂."""
    d1, d2 = symbols("d1", len(inputs)), symbols("d2", len(inputs))
    first = directional(t, outputs, dict(zip(inputs, d1)))
    return directional(t, first, dict(zip(inputs, d2))), d1, d2


def generate_source(tree: RigidTree, points: Points) -> str:
    """The NumPy module (text) of ``tree`` with the ``points`` (link, offset)."""
    tree = _renamed_parameters(tree)
    n, n_p, n_c = tree.n, len(tree.parameters), 3 * len(points)
    q, v, a, p, lam = (symbols("q", n), symbols("v", n), symbols("a", n), symbols("p", n_p),
                       symbols("lam", n_c))
    t = Tape()
    mass = algorithms.mass_matrix(tree, t, q)
    tau = algorithms.inverse_dynamics(tree, t, q, v, a)
    tau_jac = jacobian(t, tau, q + v + p)
    kin = algorithms.frame_points(tree, t, q, v, a, list(points))
    accel = [e for _, _, acc in kin for e in acc]
    accel_jac = jacobian(t, accel, q + v)
    force = [t.let(sum(J[k][j] * lam[3 * c + k] for c, (_, J, _) in enumerate(kin)
                       for k in range(3))) for j in range(n)]
    force_jac = jacobian(t, force, q)
    second = _second_derivatives(t, [tau[j] - force[j] for j in range(n)] + accel,
                                 q + v + a + lam + p)
    P, Q, V, A = ("p", p), ("q", q), ("v", v), ("a", a)
    functions = [
        ("mass_matrix", "M(q, p), (..., n, n).", [Q, P],
         [((i, j), mass[i][j]) for i in range(n) for j in range(n)], (n, n)),
        ("inverse_dynamics", "M(q, p) a + h(q, v, p), (..., n).", [Q, V, A, P],
         [((i,), tau[i]) for i in range(n)], (n,)),
        ("inverse_dynamics_jac", "d/d(q, v, p) of inverse_dynamics, (..., n, 2n + n_p).",
         [Q, V, A, P], _flat(tau_jac, 2 * n + n_p, (n, 2 * n + n_p)), (n, 2 * n + n_p)),
        ("point_positions", "World positions of the points, (..., n_points, 3).", [Q],
         [((c, k), kin[c][0][k]) for c in range(len(points)) for k in range(3)],
         (len(points), 3)),
        ("point_jacobians", "World-aligned linear Jacobians, (..., n_points, 3, n).", [Q],
         [((c, k, j), kin[c][1][k][j]) for c in range(len(points)) for k in range(3)
          for j in range(n)], (len(points), 3, n)),
        ("point_accelerations", "J a + Jdot v, (..., n_points, 3).", [Q, V, A],
         [((c, k), kin[c][2][k]) for c in range(len(points)) for k in range(3)],
         (len(points), 3)),
        ("point_accelerations_jac", "d/d(q, v) of point_accelerations, (..., 3 n_points, 2n).",
         [Q, V, A], _flat(accel_jac, 2 * n, (n_c, 2 * n)), (n_c, 2 * n)),
        ("point_forces_jac", "d/dq of J(q)^T lam, (..., n, n).", [Q, ("lam", lam)],
         _flat(force_jac, n, (n, n)), (n, n)),
        ("kkt_second", "D^2 F[d1, d2] of F = (M a + h - J^T lam, J a + Jdot v) in "
         "w = (q, v, a, lam, p), (..., n + 3 n_points).",
         [Q, V, A, ("lam", lam), P, ("d1", second[1]), ("d2", second[2])],
         [((i,), e) for i, e in enumerate(second[0])], (n + n_c,)),
    ]
    header = [f'"""Generated by sqp_robust.compiled.rigid3d.generate from the URDF robot '
              f'{tree.name!r}: do not edit."""', "", "import numpy", "",
              f"N = {n}", f"N_PARAMETERS = {n_p}", f"N_POINTS = {len(points)}",
              f"COORDINATES = {tuple(tree.coordinates)!r}",
              f"POINTS = {tuple((str(l), tuple(map(float, o))) for l, o in points)!r}",
              f"TAPE_LENGTH = {len(t)}", ""]
    body = [emit(t, name, doc, inputs, outputs, shape)
            for name, doc, inputs, outputs, shape in functions]
    return "\n".join(header) + "\n\n" + "\n\n".join(body)


def source_key(tree: RigidTree, points: Points) -> str:
    """The cache key: the tree (bodies, frames, parameters), the points, the environment."""
    digest = hashlib.sha256(b"rigid3d\0" + environment_digest().encode())
    digest.update(repr((tree.name, tree.base, tree.gravity, tree.coordinates,
                        [dataclasses.astuple(b) for b in tree.bodies],
                        sorted((k, dataclasses.astuple(f)) for k, f in tree.frames.items()),
                        tree.parameters, tuple(points))).encode())
    return "rigid3d-" + digest.hexdigest()[:32]


_SOURCES: dict[str, str] = {}     # source_key -> source: each tree is generated once a process


def cached_source(tree: RigidTree, points: Points, cache=None) -> tuple[str, str, bool]:
    """(key, source, from the on-disk cache) of ``tree`` with ``points``: generated once per
    process, and read from / stored in ``cache`` when given one."""
    key = source_key(tree, points)
    hit = cache.lookup(key) if cache is not None else None
    if hit is not None:
        source = hit[0]
    else:
        source = _SOURCES.get(key) or generate_source(tree, points)
        if cache is not None:
            cache.store(key, source, {})
    _SOURCES[key] = source
    return key, source, hit is not None


def load(tree: RigidTree, points: Points, cache=None) -> types.SimpleNamespace:
    """The generated functions of ``tree`` (generated, or read from ``cache``)."""
    key, source, from_cache = cached_source(tree, points, cache)
    hit = True if from_cache else None
    namespace: dict = {}
    exec(compile(source, f"<rigid3d {tree.name}>", "exec"), namespace)
    namespace.pop("__builtins__", None)
    return types.SimpleNamespace(**namespace, KEY=key, FROM_CACHE=hit is not None)
