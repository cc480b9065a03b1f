"""The extended branches' M-step RK4 recursion, compiled (numba; importing this module needs
numba).

:func:`branch_propagate` is :func:`sqp_robust.tubes.continuous.sub_stepped_branch` — M calls
of :func:`~sqp_robust.tubes.continuous.partial_steps` — for a batch of branches b, each over
h[b] (negative: backwards) in M equal RK4 steps with the input (and Θ_u) held: x, Θ (eq. 4,
the variational system; eqs. 18–20 on an extended branch) and their z-tangents, with a dense
∂h/∂z (a window's length ∝ ρ_τ depends on every decision variable).  The stage evaluations
f, f_y, f_yy come from one batched call of the generated code at every stage point of every
branch (found by :func:`sqp_robust.kernels._solver.stage_points`); the arithmetic is
``partial_steps``' (``_batched_stage``) one point at a time.
"""

from __future__ import annotations

import numba
import numpy as np

NODES = (0.0, 0.5, 0.5, 1.0)
WEIGHTS = (1.0, 2.0, 2.0, 1.0)


@numba.njit(cache=True, error_model="numpy")
def _sensitivity_rate(jac, n_x, n_u, P_s, Pu, Sel, closed, L):
    """L = f_x Θ + f_p S (+ f_u Θ_u) at one stage point (eq. 4)."""
    n_th, n_p = L.shape[1], Sel.shape[0]
    for i in range(n_x):
        for a in range(n_th):
            acc = 0.0
            for b in range(n_x):
                acc += jac[i, b] * P_s[b, a]
            pacc = 0.0
            for b in range(n_p):
                pacc += jac[i, n_x + n_u + b] * Sel[b, a]
            acc += pacc
            if closed:
                uacc = 0.0
                for b in range(n_u):
                    uacc += jac[i, n_x + b] * Pu[b, a]
                acc += uacc
            L[i, a] = acc


@numba.njit(cache=True, error_model="numpy")
def _second_rate(jac, hess, n_x, n_u, P_s, Pu, Sel, Pz_s, Puz, closed, y_z, y_th, HP, L_z):
    """L_z[i, a, z] = Σ_l y_z[l, z] Σ_m f_yy[i, m, l] ∂y_m/∂θ_a + f_x Θ_z (+ f_u Θ_u,z):
    the Hessian contracted with ∂y/∂θ = (Θ, Θ_u, S, 0) first (n_θ ≪ n_z)."""
    n_y, n_th, n_z = jac.shape[1], P_s.shape[1], y_z.shape[1]
    n_p = Sel.shape[0]
    y_th[:] = 0.0
    for b in range(n_x):
        for a in range(n_th):
            y_th[b, a] = P_s[b, a]
    if closed:
        for b in range(n_u):
            for a in range(n_th):
                y_th[n_x + b, a] = Pu[b, a]
    for b in range(n_p):
        for a in range(n_th):
            y_th[n_x + n_u + b, a] = Sel[b, a]
    HP[:] = 0.0
    for i in range(n_x):
        for m in range(n_y):
            for l in range(n_y):
                hv = hess[i, m, l]
                if hv != 0.0:
                    for a in range(n_th):
                        HP[i, l, a] += hv * y_th[m, a]
    for i in range(n_x):                 # rows of contiguous z-columns; structural zeros skipped
        for a in range(n_th):
            row = L_z[i, a]
            row[:] = 0.0
            for l in range(n_y):
                hv = HP[i, l, a]
                if hv != 0.0:
                    for z in range(n_z):
                        row[z] += hv * y_z[l, z]
            for b in range(n_x):
                jv = jac[i, b]
                if jv != 0.0:
                    for z in range(n_z):
                        row[z] += jv * Pz_s[b, a, z]
            if closed:
                for b in range(n_u):
                    jv = jac[i, n_x + b]
                    if jv != 0.0:
                        for z in range(n_z):
                            row[z] += jv * Puz[b, a, z]


@numba.njit(cache=True, error_model="numpy")
def _tangent_rate(jac, n_x, n_u, Xz_s, u_z, tz_s, y_z, k_z):
    """k_z = f_y y_z at one stage point, y_z = (X_z, u_z, 0, t_z) written into ``y_z``."""
    n_y, n_z = jac.shape[1], k_z.shape[1]
    y_z[:] = 0.0
    for b in range(n_x):
        for z in range(n_z):
            y_z[b, z] = Xz_s[b, z]
    for b in range(n_u):
        for z in range(n_z):
            y_z[n_x + b, z] = u_z[b, z]
    for z in range(n_z):
        y_z[n_y - 1, z] = tz_s[z]
    for i in range(n_x):
        row = k_z[i]
        row[:] = 0.0
        for b in range(n_y):
            jv = jac[i, b]
            if jv != 0.0:
                for z in range(n_z):
                    row[z] += jv * y_z[b, z]


@numba.njit(cache=True, error_model="numpy")
def _branch_step(kv, jac, hess, x, P, Xz, Pz, Pu, Puz, Sel, u_z, t_z, h, h_z, flags, work):
    """One RK4 step of length h (h_z = ∂h/∂z) of (x, Θ, x_z, Θ_z), in place:
    ``partial_steps``' arithmetic for one point."""
    want_pi, want_tan, second, closed = flags
    L, k_z, L_z, y_z, y_th, HP, P_s, Xz_s, Pz_s, tz_s = work
    n_x, n_u = x.size, u_z.shape[0]
    x0, P0, Xz0, Pz0 = x.copy(), P.copy(), Xz.copy(), Pz.copy()
    for s in range(4):
        c = NODES[s]
        if s == 0:
            P_s[:] = P0
            Xz_s[:] = Xz0
            Pz_s[:] = Pz0
        else:
            if want_pi:
                P_s[:] = P0 + c * h * L
            if want_tan:        # uses the previous stage's k = kv[s - 1] and k_z
                for i in range(n_x):
                    for z in range(h_z.size):
                        Xz_s[i, z] = Xz0[i, z] + c * (h * k_z[i, z] + kv[s - 1, i] * h_z[z])
            if second:
                for i in range(n_x):
                    for a in range(L.shape[1]):
                        for z in range(h_z.size):
                            Pz_s[i, a, z] = Pz0[i, a, z] + c * (h * L_z[i, a, z]
                                                                + L[i, a] * h_z[z])
        if want_tan:
            for z in range(h_z.size):
                tz_s[z] = t_z[z] + c * h_z[z]
        if want_pi:
            _sensitivity_rate(jac[s], n_x, n_u, P_s, Pu, Sel, closed, L)
        if want_tan:
            _tangent_rate(jac[s], n_x, n_u, Xz_s, u_z, tz_s, y_z, k_z)
        if second:
            _second_rate(jac[s], hess[s], n_x, n_u, P_s, Pu, Sel, Pz_s, Puz, closed, y_z,
                         y_th, HP, L_z)
        w = WEIGHTS[s] / 6.0
        for i in range(n_x):
            x[i] = x[i] + w * h * kv[s, i]
        if want_pi:
            P[:] = P + w * h * L
        if want_tan:
            for i in range(n_x):
                for z in range(h_z.size):
                    Xz[i, z] = Xz[i, z] + w * (h * k_z[i, z] + kv[s, i] * h_z[z])
        if second:
            for i in range(n_x):
                for a in range(L.shape[1]):
                    for z in range(h_z.size):
                        Pz[i, a, z] = Pz[i, a, z] + w * (h * L_z[i, a, z] + L[i, a] * h_z[z])


@numba.njit(cache=True, error_model="numpy")
def branch_propagate(kv, jac, hess, X, P, Xz, Pz, Pu, Puz, Sel, U_z, T_z, H, H_z, flags):
    """Every branch b over H[b] in M = kv.shape[1] RK4 steps of H[b]/M (∂/∂z: H_z[b]/M),
    in place on X, P, Xz, Pz, T_z (the branches' start on entry, their end on return).

    kv (B, M, 4, n_x), jac (B, M, 4, n_x, n_y), hess (B, M, 4, n_x, n_y, n_y): f, f_y, f_yy
    at the stage points; ``flags`` = (Θ?, ∂x/∂z?, ∂Θ/∂z?, Θ_u held?); absent parts are empty
    arrays (a zero-sized axis).
    """
    want_pi, want_tan, second, closed = flags
    B, M = kv.shape[0], kv.shape[1]
    n_x, n_th = X.shape[1], P.shape[2]
    n_z = H_z.shape[1]
    n_y = jac.shape[4]
    n_zt = n_z if want_tan else 0
    n_zs = n_z if second else 0
    work = (np.zeros((n_x, n_th)), np.zeros((n_x, n_zt)), np.zeros((n_x, n_th, n_zs)),
            np.zeros((n_y, n_zt)), np.zeros((n_y, n_th)), np.zeros((n_x, n_y, n_th)),
            np.zeros((n_x, n_th)), np.zeros((n_x, n_zt)), np.zeros((n_x, n_th, n_zs)),
            np.zeros(n_zt))
    for b in range(B):
        h = H[b] / M
        h_z = H_z[b] / M
        for m in range(M):
            _branch_step(kv[b, m], jac[b, m], hess[b, m], X[b], P[b], Xz[b], Pz[b], Pu[b],
                         Puz[b], Sel, U_z[b], T_z[b], h, h_z, flags, work)
            if want_tan:
                T_z[b] = T_z[b] + h_z
