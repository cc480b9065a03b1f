"""The contact KKT system's implicit derivatives, compiled (numba; importing this module needs
numba): what :meth:`sqp_robust.compiled.kinds.lagrangian.LagrangianField.accelerations`
computes with NumPy at orders 1 and 2, one point at a time in a loop.

At each point, K = [[M, −Jᵀ], [J, 0]] is inverted once (LU with partial pivoting) and

    w = K⁻¹ r,    w_a = K⁻¹ (r_a − K_a w),
    w_ab = K⁻¹ (r_ab − K_ab w − K_a w_b − K_b w_a)

applied to the right-hand sides (as the reference does: the systems are small, n ≤ 16); K_a v = (M_a v_q − J_aᵀ v_λ, J_a v_q) is applied from the derivatives of
M and J without forming ∂K (PROBLEMS.md §3; the implicit-function theorem on the KKT system).
The products with ∂M and ∂J run over the directions in which they are non-zero at some
point of the call (the quadruped's M depends on 2 of its 23 arguments, linearly, J on 3–5):
the arithmetic is that of the NumPy reference in another order and without the terms that
are exactly zero: the two agree to round-off
(``tests/model/test_kkt_kernel.py``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _factor(K, piv):
    """LU with partial pivoting of K (n × n) in place; piv the row exchanges."""
    n = K.shape[0]
    for k in range(n):
        p, best = k, abs(K[k, k])
        for i in range(k + 1, n):
            if abs(K[i, k]) > best:
                p, best = i, abs(K[i, k])
        piv[k] = p
        if p != k:
            for j in range(n):
                K[k, j], K[p, j] = K[p, j], K[k, j]
        pivot = K[k, k]
        for i in range(k + 1, n):
            K[i, k] /= pivot
            f = K[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    K[i, j] -= f * K[k, j]


@numba.njit(cache=True, inline="always")
def _solve(LU, piv, b):
    """b ← K⁻¹ b in place from the factors of :func:`_factor`."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= LU[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * b[j]
        b[i] = s / LU[i, i]


@numba.njit(cache=True)
def _inverse(K, piv, Kinv):
    """K⁻¹ (K factorised in place by :func:`_factor`)."""
    n = K.shape[0]
    _factor(K, piv)
    e = np.empty(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        _solve(K, piv, e)
        Kinv[:, j] = e


@numba.njit(cache=True)
def _apply(Kinv, R, out):
    """out[i, …] = Σ_k K⁻¹[i, k] R[k, …] (R, out (n, m): the right-hand sides flattened)."""
    n, m = R.shape
    for i in range(n):
        for c in range(m):
            out[i, c] = 0.0
        for k in range(n):
            f = Kinv[i, k]
            if f != 0.0:
                for c in range(m):
                    out[i, c] += f * R[k, c]


@numba.njit(cache=True)
def _apply_K_derivative(Md, Jd, vq, vl, n_q, n_l, out, sign, read, write):
    """out[i, write[c]] += sign · (K_d v)_i for K_d v = (M_d v_q − J_dᵀ v_λ, J_d v_q), the
    derivative d = write[c] read from Md[·, ·, read[c]] (n_q, n_q, ·) and Jd[·, ·, read[c]]
    (n_λ, n_q, ·); the other directions, where ∂M and ∂J are zero, contribute nothing."""
    n_d = read.shape[0]
    for i in range(n_q):
        for j in range(n_q):
            f = sign * vq[j]
            for c in range(n_d):
                out[i, write[c]] += f * Md[i, j, read[c]]
    for l in range(n_l):
        f = -sign * vl[l]
        for i in range(n_q):
            for c in range(n_d):
                out[i, write[c]] += f * Jd[l, i, read[c]]
        for j in range(n_q):
            f = sign * vq[j]
            for c in range(n_d):
                out[n_q + l, write[c]] += f * Jd[l, j, read[c]]


@numba.njit(cache=True)
def kkt_derivatives(Mv, Mj, Mc, Jv, Jj, Jc, rv, rj, rc, r_pairs, order, first, second, w, wy,
                    wyy):
    """w = (q̈, λ) and its first (``order`` ≥ 1) and second (``order`` 2) derivatives at P
    points: M (P, n_q, n_q), ∂M (P, n_q, n_q, n_y), J (P, n_λ, n_q), ∂J (…, n_y) (n_λ = 0: no
    contacts), r (P, n), ∂r (P, n, n_y) with n = n_q + n_λ; ``first`` the directions a in
    which ∂M or ∂J may be non-zero; the second derivatives on flattened pairs a·n_y + b only:
    ∂²M, ∂²J on ``second`` (Mc (P, n_q, n_q, len(second)), Jc (P, n_λ, n_q, …)), ∂²r on
    ``r_pairs`` (rc (P, n, len(r_pairs))), every other pair zero; written to w (P, n),
    wy (P, n, n_y), wyy (P, n, n_y, n_y) (module docstring)."""
    P, n_q = Mv.shape[0], Mv.shape[1]
    n_l = Jv.shape[1]
    n = n_q + n_l
    n_y = rj.shape[2]
    K, Kinv = np.empty((n, n)), np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    R1 = np.empty((n, n_y))
    R2 = np.empty((n, n_y * n_y))
    C = np.empty((n, n_y, n_y))
    compact = np.arange(second.shape[0])
    for p in range(P):
        K[:n_q, :n_q] = Mv[p]
        K[n_q:, :n_q] = Jv[p]
        K[:n_q, n_q:] = -Jv[p].T
        K[n_q:, n_q:] = 0.0
        _inverse(K, piv, Kinv)
        for i in range(n):
            s = 0.0
            for k in range(n):
                s += Kinv[i, k] * rv[p, k]
            w[p, i] = s
        if order < 1:
            continue
        R1[:, :] = rj[p]
        _apply_K_derivative(Mj[p], Jj[p], w[p, :n_q], w[p, n_q:], n_q, n_l, R1, -1.0, first,
                            first)
        _apply(Kinv, R1, wy[p])
        if order < 2:
            continue
        R2[:, :] = 0.0
        for i in range(n):
            for c in range(r_pairs.shape[0]):
                R2[i, r_pairs[c]] = rc[p, i, c]
        _apply_K_derivative(Mc[p], Jc[p], w[p, :n_q], w[p, n_q:], n_q, n_l, R2, -1.0, compact,
                            second)
        C[:, :, :] = 0.0           # C[i, a, b] = (K_a w_b)_i
        for b in range(n_y):
            _apply_K_derivative(Mj[p], Jj[p], wy[p, :n_q, b].copy(), wy[p, n_q:, b].copy(),
                                n_q, n_l, C[:, :, b], 1.0, first, first)
        for i in range(n):
            for a in range(n_y):
                for b in range(n_y):
                    R2[i, a * n_y + b] -= C[i, a, b] + C[i, b, a]
        _apply(Kinv, R2, wyy[p].reshape((n, n_y * n_y)))
