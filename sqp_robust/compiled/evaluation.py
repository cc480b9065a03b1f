"""Values with derivatives, and the linear algebra of implicitly defined functions.

An :class:`Evaluation` is a vector function and its first and second derivatives in
y = (x, u, p, t) at a batch of points (what one evaluation of a compiled model computes, in
Crocoddyl's model/data split); :func:`implicit_solve` differentiates w = K⁻¹ r twice, the
contact KKT helpers apply ∂K block-wise, :func:`compose` chains c(y, λ(y)).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Callable, Optional

import numpy as np


@dataclass(frozen=True)
class Evaluation:
    """A vector function and its derivatives at a batch of points y (…, n_y).

    ``value`` (…, n), ``jac`` (…, n, n_y) or None, ``hess`` (…, n, n_y, n_y) or None.
    (The contact forces λ of a Lagrangian mode are a second Evaluation: see
    :meth:`CompiledMode.dynamics`.)
    """

    value: np.ndarray
    jac: Optional[np.ndarray] = None
    hess: Optional[np.ndarray] = None


@dataclass(frozen=True)
class Group:
    """value / Jacobian / Hessian functions of one generated expression group, and — in
    modules generated since 2026-12-25 — the structure of its derivatives
    (``jac_directions``: the arguments with a derivative not identically zero;
    ``hess_pairs``: the flattened pairs a·n_y + b of the second derivatives not identically
    zero, and ``hess_compact``: y → (…, n, len(hess_pairs)) those alone); None otherwise."""

    value: Callable
    jac: Callable
    hess: Callable
    jac_directions: Optional[np.ndarray] = None
    hess_pairs: Optional[np.ndarray] = None
    hess_compact: Optional[Callable] = None

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        return Evaluation(self.value(y), self.jac(y) if order >= 1 else None,
                          self.hess(y) if order >= 2 else None)

    @property
    def structured(self) -> bool:
        return self.hess_compact is not None


@dataclass(frozen=True)
class SecondOrderStructure:
    """What the compiled KKT derivatives need beyond M, J, r at order 1, from the generated
    structure (:class:`Group`): ∂²M (…, n_q, n_q, k) and ∂²J (…, n_λ, n_q, k) on the
    flattened pairs ``pairs`` (k,) alone, ∂²r (…, n, k_r) on ``r_pairs``, and the directions
    ``first`` in which ∂M or ∂J is not identically zero — every other entry is exactly
    zero, so no (…, n, n_y, n_y) array of them is built."""

    M_second: np.ndarray
    J_second: Optional[np.ndarray]
    pairs: np.ndarray
    r_second: np.ndarray
    r_pairs: np.ndarray
    first: np.ndarray


def on_pairs(parts, pairs: np.ndarray) -> np.ndarray:
    """Compact second derivatives ``parts`` — (values (…, n_i, k_i), their pairs (k_i,)) —
    stacked on the rows and spread onto the union ``pairs`` (…, Σ n_i, len(pairs)), zeros
    where a part has no pair."""
    lead = parts[0][0].shape[:-2]
    out = np.zeros(lead + (sum(v.shape[-2] for v, _ in parts), pairs.size))
    row = 0
    for values, own in parts:
        out[..., row:row + values.shape[-2], np.searchsorted(pairs, own)] = values
        row += values.shape[-2]
    return out


def group(module: ModuleType, name: str) -> Group:
    """The value / Jacobian / Hessian functions ``name``, ``name_jac``, ``name_hess`` of a
    generated module, with the structure ``name_jac_directions``, ``name_hess_pairs``,
    ``name_hess_compact`` where the module has it."""
    def indices(suffix):
        found = getattr(module, f"{name}{suffix}", None)
        return None if found is None else np.asarray(found, dtype=np.int64)

    return Group(getattr(module, name), getattr(module, f"{name}_jac"),
                 getattr(module, f"{name}_hess"), indices("_jac_directions"),
                 indices("_hess_pairs"), getattr(module, f"{name}_hess_compact", None))


def contract_middle(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_j A[…, i, j, a] v[…, j] → (…, i, a), as one batched matmul (einsum does not use BLAS)."""
    return (v[..., None, None, :] @ A)[..., 0, :]


def contract_first(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_j A[…, j, i, a] v[…, j] → (…, i, a)."""
    lead, (n_j, n_i, n_a) = A.shape[:-3], A.shape[-3:]
    return (v[..., None, :] @ A.reshape(lead + (n_j, n_i * n_a))).reshape(lead + (n_i, n_a))


def apply_jacobian(A: np.ndarray, B: np.ndarray, first: bool = False) -> np.ndarray:
    """Σ_j A[…, i, j, a] B[…, j, b] (or A[…, j, i, a] with ``first``) → (…, i, a, b)."""
    At = np.moveaxis(A, -3, -1) if first else np.swapaxes(A, -1, -2)
    return At @ B[..., None, :, :]


def implicit_solve(K: Evaluation, r: Evaluation, order: int) -> Evaluation:
    """w = K⁻¹ r and its derivatives, with K (…, n, n[, n_y[, n_y]]) and r (…, n[, …]).

    K.jac is (…, n, n, n_y) and K.hess (…, n, n, n_y, n_y) here (matrix-valued functions).
    K is inverted once per point and the three right-hand sides are applied by matmul (the
    systems are small, n ≤ 16, so this is cheaper than three factorisations and einsum).
    """
    if order == 0:
        return Evaluation(np.linalg.solve(K.value, r.value[..., None])[..., 0])
    K_inv = np.linalg.inv(K.value)
    w = (K_inv @ r.value[..., None])[..., 0]
    K_ya = np.swapaxes(K.jac, -1, -2)                       # (…, n, n_y, n): [i, a, j]
    Ky_w = (K_ya @ w[..., None, :, None])[..., 0]           # Σ_j K_ija w_j
    w_y = K_inv @ (r.jac - Ky_w)
    if order == 1:
        return Evaluation(w, w_y)
    n, n_y = w_y.shape[-2:]
    cross = K_ya @ w_y[..., None, :, :]                     # Σ_j K_ija w_y,jb
    K_hh = K.hess.reshape(K.hess.shape[:-2] + (n_y * n_y,))
    Kyy_w = contract_middle(K_hh, w).reshape(r.hess.shape)
    rhs = r.hess - Kyy_w - cross - np.swapaxes(cross, -1, -2)
    w_yy = K_inv @ rhs.reshape(rhs.shape[:-2] + (n_y * n_y,))
    return Evaluation(w, w_y, w_yy.reshape(w_yy.shape[:-1] + (n_y, n_y)))


def kkt_apply(M_d: np.ndarray, J_d: Optional[np.ndarray], qdd: np.ndarray,
               lam: Optional[np.ndarray]) -> np.ndarray:
    """(∂K) w for K = [[M, −Jᵀ], [J, 0]], w = (q̈, λ), without forming ∂K.

    ``M_d`` (…, n_q, n_q, d) and ``J_d`` (…, n_λ, n_q, d) are derivatives of M and J in d
    directions (d = n_y for the Jacobian, n_y² for the flattened Hessian); the result is
    (…, n_q + n_λ, d) = (M_d q̈ − J_dᵀ λ, J_d q̈).
    """
    top = contract_middle(M_d, qdd)
    if J_d is None:
        return top
    top = top - contract_first(J_d, lam)
    return np.concatenate([top, contract_middle(J_d, qdd)], axis=-2)


def reshape_matrix(ev: Evaluation, rows: int, cols: int) -> Evaluation:
    """A flattened (row-major) matrix group → matrix-shaped value and derivatives."""
    lead = ev.value.shape[:-1]
    value = ev.value.reshape(lead + (rows, cols))
    jac = None if ev.jac is None else ev.jac.reshape(lead + (rows, cols) + ev.jac.shape[-1:])
    hess = None if ev.hess is None else ev.hess.reshape(lead + (rows, cols) + ev.hess.shape[-2:])
    return Evaluation(value, jac, hess)


def kkt_block(m: np.ndarray, j: np.ndarray, axis: int) -> np.ndarray:
    """[[m, −jᵀ], [j, 0]] with the matrix axes at ``axis``, ``axis + 1`` (derivative axes after)."""
    n_l = j.shape[axis]
    top = np.concatenate([m, -np.swapaxes(j, axis, axis + 1)], axis=axis + 1)
    bottom = np.concatenate([j, np.zeros(j.shape[:axis] + (n_l, n_l) + j.shape[axis + 2:])],
                            axis=axis + 1)
    return np.concatenate([top, bottom], axis=axis)


def pad_rows(a: np.ndarray, rows: int, axis: int) -> np.ndarray:
    """Append ``rows`` zero rows along ``axis``."""
    return np.concatenate([a, np.zeros(a.shape[:axis] + (rows,) + a.shape[axis + 1:])], axis=axis)


def compose(outer: Evaluation, inner: Evaluation, n_y: int, order: int) -> Evaluation:
    """c(y, λ(y)): ``outer`` is c over (y, λ), ``inner`` is λ over y."""
    if order == 0:
        return Evaluation(outer.value)
    c_y, c_l = outer.jac[..., :n_y], outer.jac[..., n_y:]
    jac = c_y + c_l @ inner.jac
    if order == 1:
        return Evaluation(outer.value, jac)
    H = outer.hess
    lam_y = inner.jac[..., None, :, :]
    H_yl = H[..., :n_y, n_y:] @ lam_y
    lead = c_l.shape[:-1]
    hess = (H[..., :n_y, :n_y] + H_yl + np.swapaxes(H_yl, -1, -2)
            + np.swapaxes(lam_y, -1, -2) @ (H[..., n_y:, n_y:] @ lam_y)
            + (c_l @ inner.hess.reshape(inner.hess.shape[:-2] + (n_y * n_y,))
               ).reshape(lead + (n_y, n_y)))
    return Evaluation(outer.value, jac, hess)
