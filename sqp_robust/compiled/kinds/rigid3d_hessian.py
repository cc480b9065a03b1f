"""Second derivatives s_yy of a ``rigid3d`` mode's contact KKT solution from its structure.

The contact equations (PROBLEMS.md §3; :mod:`~sqp_robust.compiled.kinds.rigid3d`)

    F(y, s) = K(q, p) s + b(y),   K = [[M, −J_cᵀ], [J_c, 0]],   b = [h(q, q̇, p) − Q(y); J̇_c q̇]

are linear in s = (q̈, λ), and h and J̇_c q̇ are quadratic in q̇.  Differentiating F(y, s(y)) = 0
twice (the implicit-function theorem, as eqs. 12–15 use it) gives, for unit directions j, k of y,

    K s_yy[j, k] = −( ∂²F/∂y_j∂y_k |_s + (∂_j K) s_y[:, k] + (∂_k K) s_y[:, j] ),

the term in s_y s_y vanishing because F is linear in s.  The pieces, each from the generated
first-derivative code of the tree (no finite-difference approximation):

* ∂_j K (∂M/∂(q, p) and ∂J_c/∂q): ``inverse_dynamics_jac(q, 0, e_c, p)`` minus its value at
  ``a = 0`` is ∂(M e_c)/∂(q, p); ``point_accelerations_jac(q, 0, e_c)`` is ∂(J e_c)/∂q (J̇ q̇ and
  its q-derivative vanish at q̇ = 0);
* the pairs with a velocity direction: the Jacobians G(q̇) = ∂F/∂(q, q̇, p) at fixed s are
  quadratic in q̇, so ∂G/∂q̇_l = (G(q̇ + e_l) − G(q̇ − e_l)) / 2 exactly (up to rounding);
* the pairs of configuration and parameter directions: the generated ``kkt_second`` with unit
  directions, only for the coordinates F depends on (the columns the generated Jacobians hold:
  the base position does not enter M, h, J_c or J̇_c q̇).

All points are evaluated in one call per function (chunks of :data:`POINTS_PER_CALL` points), so
about 300 stage points cost 10 × 3 calls of the straight-line code instead of 1 326 direction
pairs a point.  ``Rigid3dField.reference_second`` is the former evaluation (``kkt_second`` at
every pair of the directions of w, :mod:`~sqp_robust.compiled.rigid3d.contact`), the check of
this one in tests/model/test_rigid3d_speed.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

POINTS_PER_CALL = 32     # points per call of the generated code: bounds memory (H is B·n_s·n_y²)


def emitted_columns(source: str, name: str) -> tuple[int, ...]:
    """The last-axis indices of the entries that :func:`~sqp_robust.compiled.rigid3d.tape.emit`
    wrote into the (…, rows, columns) output of the generated function ``name`` in ``source``:
    the structurally non-zero columns of a generated Jacobian (a column absent is zero for
    every argument, its derivatives too)."""
    start = source.find(f"\ndef {name}(")
    if start < 0:
        raise KeyError(f"no generated function {name!r}")
    end = source.find("\ndef ", start + 1)
    body = source[start:end if end > 0 else None]
    return tuple(sorted({int(m.group(1))
                         for m in re.finditer(r"^    out\[\.\.\., \d+, (\d+)\] = ", body, re.M)}))


def used_coordinates(source: str, n: int) -> tuple[tuple, tuple]:
    """(configuration coordinates, tree parameters) that F = (M q̈ + h − J_cᵀλ, J_c q̈ + J̇_c q̇)
    depends on: the columns of the generated ``inverse_dynamics_jac`` (q, q̇, p),
    ``point_accelerations_jac`` (q, q̇) and ``point_forces_jac`` (q)."""
    tau = emitted_columns(source, "inverse_dynamics_jac")
    if not tau:
        raise ValueError("the generated inverse_dynamics_jac has no entries: not emit's format")
    cols = set(tau) | set(emitted_columns(source, "point_accelerations_jac")) | \
        set(emitted_columns(source, "point_forces_jac"))
    return (tuple(c for c in range(n) if c in cols),
            tuple(c - 2 * n for c in tau if c >= 2 * n))


@dataclass(frozen=True)
class HessianLayout:
    """Where the tree's arguments sit in y, and the coordinates F depends on.

    ``p_cols``: y-columns of the tree's parameters; ``rows``: the held contact rows of the
    tree's 3 n_points; ``q_used`` / ``p_used``: the configuration coordinates and tree
    parameters that appear in the generated Jacobians of F (the others' derivatives of F are
    structurally zero)."""

    n: int
    n_y: int
    n_points: int
    p_cols: np.ndarray
    rows: tuple
    q_used: tuple
    p_used: tuple


@dataclass(frozen=True)
class FirstOrder:
    """The solution at B points: s (B, n_s), s_y (B, n_s, n_y), K⁻¹ and the tree's
    arguments (q, q̇, p, q̈ and λ scattered into 3 n_points) — what the second order needs."""

    s: np.ndarray
    s_y: np.ndarray
    K_inv: np.ndarray
    q: np.ndarray
    v: np.ndarray
    p: np.ndarray
    acc: np.ndarray
    full: np.ndarray


def stacked_jacobians(f, q, v, p, acc, contacts: bool):
    """inverse_dynamics_jac and (with ``contacts``) point_accelerations_jac at the 3n + 1
    argument sets (q̇, q̈) a point needs, in one call each: [(0, e_c)]ₙ, [(0, 0)],
    [(q̇ + e_l, q̈)]ₙ, [(q̇ − e_l, q̈)]ₙ — (B, 3n + 1, n, 2n + n_p) and (B, 3n + 1, 3 n_points, 2n)
    (None without contacts)."""
    B, n = q.shape
    eye = np.broadcast_to(np.eye(n), (B, n, n))
    V = np.concatenate([np.zeros((B, n + 1, n)), v[:, None] + eye, v[:, None] - eye], axis=1)
    A = np.concatenate([eye, np.zeros((B, 1, n)), np.repeat(acc[:, None], 2 * n, axis=1)],
                       axis=1)
    return (f.inverse_dynamics_jac(q[:, None], V, A, p[:, None]),
            f.point_accelerations_jac(q[:, None], V, A) if contacts else None)


def _k_terms(lay: HessianLayout, Gid, Gpa, s_y) -> np.ndarray:
    """(∂_j K) s_y[:, k] (B, n_s, n_y, n_y) from ∂M/∂(q, p) and ∂J/∂q."""
    n, n_y, rows = lay.n, lay.n_y, list(lay.rows)
    B, n_s = s_y.shape[:2]
    n_tp = len(lay.p_cols)
    qp_w = np.r_[0:n, 2 * n:2 * n + n_tp]
    qp_y = np.concatenate([np.arange(n), lay.p_cols])
    dM = Gid[:, :n][..., qp_w] - Gid[:, n:n + 1][..., qp_w]            # [b, c, i, j]: ∂M_ic/∂y_j
    A, L = s_y[:, :n], s_y[:, n:]
    T = np.zeros((B, n_s, n_y, n_y))
    T[:, :n, qp_y] = _contract(dM.transpose(0, 2, 3, 1), A)          # Σ_c ∂M_ic/∂y_j A_ck
    if rows:
        dJ = Gpa[:, :n][:, :, rows, :n]                               # [b, c, r, j]: ∂J_rc/∂q_j
        T[:, :n, :n] -= _contract(dJ.transpose(0, 1, 3, 2), L)         # Σ_r ∂J_ri/∂q_j L_rk
        T[:, n:, :n] = _contract(dJ.transpose(0, 2, 3, 1), A)          # Σ_c ∂J_rc/∂q_j A_ck
    return T


def _contract(X, Y) -> np.ndarray:
    """Σ_c X[b, i, j, c] Y[b, c, k] → (b, i, j, k), one batched matrix product."""
    b, i, j, c = X.shape
    return (np.ascontiguousarray(X).reshape(b, i * j, c) @ Y).reshape(b, i, j, Y.shape[-1])


def _velocity_terms(lay: HessianLayout, Gid, Gpa, n_s) -> np.ndarray:
    """∂²F/∂q̇_l ∂y_w at fixed s (B, n_s, n, n_y): central differences of Jacobians that are
    quadratic in q̇ (exact)."""
    n, rows = lay.n, list(lay.rows)
    B = Gid.shape[0]
    D = 0.5 * (Gid[:, n + 1:2 * n + 1] - Gid[:, 2 * n + 1:])          # (B, l, n, 2n + n_p)
    out = np.zeros((B, n, n_s, lay.n_y))
    out[:, :, :n, :2 * n] = D[..., :2 * n]
    out[:, :, :n, lay.p_cols] += D[..., 2 * n:]
    if rows:
        out[:, :, n:, :2 * n] = 0.5 * (Gpa[:, n + 1:2 * n + 1][:, :, rows] -
                                       Gpa[:, 2 * n + 1:][:, :, rows])
    return np.moveaxis(out, 1, 2)


def _configuration_terms(lay: HessianLayout, f, first: FirstOrder, n_s) -> tuple:
    """∂²F/∂y_j∂y_k at fixed s for the configuration and parameter coordinates F depends on:
    ``kkt_second`` at pairs of unit directions of w; (values (B, n_s, pairs), y-columns j, k)."""
    n, n_c = lay.n, 3 * lay.n_points
    n_tp = len(lay.p_cols)
    dims_w = np.array(list(lay.q_used) + [3 * n + n_c + i for i in lay.p_used], dtype=int)
    dims_y = np.array(list(lay.q_used) + [lay.p_cols[i] for i in lay.p_used], dtype=int)
    j, k = np.triu_indices(len(dims_w))
    eye = np.eye(3 * n + n_c + n_tp)[dims_w]
    q, v, acc, full, p = first.q, first.v, first.acc, first.full, first.p
    d2 = f.kkt_second(q[:, None], v[:, None], acc[:, None], full[:, None], p[:, None],
                      eye[j][None], eye[k][None])                     # (B, pairs, n + n_c)
    d2 = np.concatenate([d2[..., :n], d2[..., n:][..., list(lay.rows)]], axis=-1)
    return np.moveaxis(d2, 1, 2), dims_y[j], dims_y[k]


def second_derivatives(lay: HessianLayout, f, first: FirstOrder, Q_hess) -> np.ndarray:
    """s_yy (B, n_s, n_y, n_y) at the points of ``first``; ``Q_hess`` (B, n, n_y, n_y) the
    applied forces' Hessian."""
    n, n_y = lay.n, lay.n_y
    B, n_s = first.s.shape
    out = np.empty((B, n_s, n_y, n_y))
    for lo in range(0, B, POINTS_PER_CALL):
        sl = slice(lo, lo + POINTS_PER_CALL)
        part = FirstOrder(*[a[sl] for a in (first.s, first.s_y, first.K_inv, first.q, first.v,
                                            first.p, first.acc, first.full)])
        Gid, Gpa = stacked_jacobians(f, part.q, part.v, part.p, part.acc, bool(lay.rows))
        H = _k_terms(lay, Gid, Gpa, part.s_y)
        H += np.swapaxes(H, 2, 3)
        V = _velocity_terms(lay, Gid, Gpa, n_s)
        H[:, :, n:2 * n] += V
        H[:, :, :, n:2 * n] += np.swapaxes(V, 2, 3)
        H[:, :, n:2 * n, n:2 * n] -= V[:, :, :, n:2 * n]              # added twice above
        d2, j, k = _configuration_terms(lay, f, part, n_s)
        H[:, :, j, k] += d2
        off = j != k
        H[:, :, k[off], j[off]] += d2[:, :, off]
        H[:, :n] -= Q_hess[sl]
        b = H.shape[0]
        # einsum, not matmul: on a loaded machine the threaded BLAS product of these stacks
        # took 10-20x longer (docs/notes/2026-12-25-rigid3d-speed.md)
        out[sl] = -np.einsum("bij,bjk->bik", part.K_inv,
                             H.reshape(b, n_s, -1)).reshape(b, n_s, n_y, n_y)
    return out
