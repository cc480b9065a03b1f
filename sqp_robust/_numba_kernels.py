"""The numba kernels behind :mod:`sqp_robust.kernels` (importing this module needs numba).

All loops of one mode of the planned simulation; the arithmetic of
:func:`sqp_robust.simulate.rk4_step` (RK4 on x, on the variational system of Θ, eq. 4, and
forward-mode in z with the exact second derivatives).  Shapes as in
:class:`sqp_robust.simulate.ModeTrajectory`.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

POINT_SIGNATURE = types.void(types.float64[::1], types.float64[::1])
POINT = types.FunctionType(POINT_SIGNATURE)
NODES = (0.0, 0.5, 0.5, 1.0)
WEIGHTS = (1.0, 2.0, 2.0, 1.0)


def point(fn):
    """Jit a generated ``<group>_point(y, out)`` function (cached next to its module)."""
    return numba.njit(POINT_SIGNATURE, cache=True)(fn)


@numba.njit(cache=True)
def _rates(kind, f, M, Q, J, b, n_q, n_l, y, out):
    """ẋ at one point: explicit f, or (q̇, q̈) from the contact KKT system (compiled.py)."""
    if kind == 0:
        f(y, out)
        return
    n = n_q + n_l
    m_flat, q_vec = np.empty(n_q * n_q), np.empty(n_q)
    M(y, m_flat)
    Q(y, q_vec)
    K, r = np.zeros((n, n)), np.empty(n)
    for i in range(n_q):
        r[i] = q_vec[i]
        for j in range(n_q):
            K[i, j] = m_flat[i * n_q + j]
    if n_l > 0:
        j_flat, bias = np.empty(n_l * n_q), np.empty(n_l)
        J(y, j_flat)
        b(y, bias)
        for i in range(n_l):
            r[n_q + i] = -bias[i]
            for j in range(n_q):
                K[n_q + i, j] = j_flat[i * n_q + j]
                K[j, n_q + i] = -j_flat[i * n_q + j]
    w = np.linalg.solve(K, r)
    for i in range(n_q):
        out[i] = y[n_q + i]
        out[n_q + i] = w[i]


@numba.njit(types.int64(types.int64, POINT, POINT, POINT, POINT, POINT, types.int64,
                        types.int64, types.float64[::1], types.float64[:, ::1],
                        types.float64[::1], types.float64, types.float64, types.int64,
                        types.float64[:, :, :, ::1]), cache=True)
def stage_points(kind, f, M, Q, J, b, n_q, n_l, x0, inputs, p, t0, h, substeps, Y):
    """Integrate x alone and record every RK4 stage point y = (X, u, p, t) into Y.

    Returns the first interval after which x is not finite, or −1.
    """
    n_x, n_u, n_p = x0.size, inputs.shape[1], p.size
    n_y = n_x + n_u + n_p + 1
    x, t = x0.copy(), t0
    y, k = np.empty(n_y), np.zeros(n_x)
    for kk in range(inputs.shape[0]):
        for s in range(substeps):
            x_new = x.copy()
            for j in range(4):
                c = NODES[j]
                for a in range(n_x):
                    y[a] = x[a] if j == 0 else x[a] + c * h * k[a]
                for a in range(n_u):
                    y[n_x + a] = inputs[kk, a]
                for a in range(n_p):
                    y[n_x + n_u + a] = p[a]
                y[n_y - 1] = t + c * h
                Y[kk, s, j, :] = y
                _rates(kind, f, M, Q, J, b, n_q, n_l, y, k)
                w = WEIGHTS[j] / 6.0
                for a in range(n_x):
                    x_new[a] += w * h * k[a]
            x, t = x_new, t + h
        if not np.all(np.isfinite(x)):
            return kk
    return -1


@numba.njit(cache=True)
def _theta_y(P, Pu, Sel, n_y, closed):
    """∂y/∂θ = (Θ, Θ_u, S, 0) stacked (n_y, n_θ)."""
    n_x, n_u = P.shape[0], Pu.shape[0]
    out = np.zeros((n_y, P.shape[1]))
    out[:n_x] = P
    if closed:
        out[n_x:n_x + n_u] = Pu
    out[n_x + n_u:n_x + n_u + Sel.shape[0]] = Sel
    return out


@numba.njit(cache=True)
def _stage_rates(jac, hess, P, Pu, Sel, Xz, Pz, Puz, ucol, ts_z, want_pi, want_tan, second,
                 closed):
    """L = f_x Θ + f_u Θ_u + f_p S, k_z = f_y y_z, L_z (as simulate._stage)."""
    n_x, n_y = Xz.shape[0], jac.shape[1]
    n_u = Pu.shape[0]
    n_th, n_z = P.shape[1], Xz.shape[1]
    L = np.zeros((n_x, n_th))
    k_z = np.zeros((n_x, n_z))
    L_z = np.zeros((n_x, n_th, n_z))
    if want_pi:
        L = jac @ _theta_y(P, Pu, Sel, n_y, closed)
    if not want_tan:
        return L, k_z, L_z
    y_z = np.zeros((n_y, n_z))
    y_z[:n_x] = Xz
    for a in range(n_u):
        y_z[n_x + a, ucol + a] = 1.0
    y_z[n_y - 1] = ts_z
    k_z = jac @ y_z
    if not second:
        return L, k_z, L_z
    G = (hess.reshape(n_x * n_y, n_y) @ y_z).reshape(n_x, n_y, n_z)
    P_tT = np.ascontiguousarray(_theta_y(P, Pu, Sel, n_y, closed).T)
    for i in range(n_x):
        L_z[i] = P_tT @ G[i]
    jac_x = np.ascontiguousarray(jac[:, :n_x])
    L_z += (jac_x @ Pz.reshape(n_x, n_th * n_z)).reshape(n_x, n_th, n_z)
    if closed:
        jac_u = np.ascontiguousarray(jac[:, n_x:n_x + n_u])
        L_z += (jac_u @ Puz.reshape(n_u, n_th * n_z)).reshape(n_x, n_th, n_z)
    return L, k_z, L_z


@numba.njit(cache=True)
def _outer(a, v):
    out = np.empty(a.shape + v.shape)
    flat = out.reshape(a.size, v.size)
    af = a.reshape(a.size)
    for i in range(a.size):
        for z in range(v.size):
            flat[i, z] = af[i] * v[z]
    return out


@numba.njit(cache=True)
def _rk4_step(kv, jac, hess, x, P, Xz, Pz, Pu, Puz, Sel, ucol, t_z, h, h_z, want_pi,
              want_tan, second, closed):
    """One RK4 sub-step of (x, Θ, x_z, Θ_z) from its four stage evaluations."""
    x_new, P_new, xz_new, Pz_new = x.copy(), P.copy(), Xz.copy(), Pz.copy()
    k, L = np.zeros_like(x), np.zeros_like(P)
    k_z, L_z = np.zeros_like(Xz), np.zeros_like(Pz)
    for j in range(4):
        c = NODES[j]
        if j == 0:
            P_s, Xz_s, Pz_s = P, Xz, Pz
        else:
            P_s = P + c * h * L
            Xz_s = Xz + c * (h * k_z + _outer(k, h_z))
            Pz_s = Pz + c * (h * L_z + _outer(L, h_z)) if second else Pz
        k = kv[j]
        L, k_z, L_z = _stage_rates(jac[j], hess[j], P_s, Pu, Sel, Xz_s, Pz_s, Puz, ucol,
                                   t_z + c * h_z, want_pi, want_tan, second, closed)
        w = WEIGHTS[j] / 6.0
        x_new += w * h * k
        if want_pi:
            P_new += w * h * L
        if want_tan:
            xz_new += w * (h * k_z + _outer(k, h_z))
            if second:
                Pz_new += w * (h * L_z + _outer(L, h_z))
    return x_new, P_new, xz_new, Pz_new


@numba.njit(cache=True)
def propagate(kv, jac, hess, state, gains, Sel, ucols, t0, h, h_z, flags, rec):
    """Every sub-step of one mode: record (t, t_z, x, Θ, x_z, Θ_z, Θ_u, Θ_u,z) at every
    sub-step point and return (first non-finite interval or −1, final state, final t).

    ``state`` = (x, Θ, x_z, Θ_z, Θ_u, Θ_u,z, t_z), ``flags`` = (Θ?, tangents?, closed loop?),
    ``rec`` = the record arrays in that order with the times first; absent parts are empty.
    """
    want_pi, want_tan, closed = flags
    second = want_pi and want_tan
    x, P, Xz, Pz, Pu, Puz, t_z = state
    rec_t, rec_tz, rec_x, rec_P, rec_xz, rec_Pz, rec_Pu, rec_Puz = rec
    N, S = kv.shape[0], kv.shape[1]
    n_u, n_th, n_z = Pu.shape[0], P.shape[1], Xz.shape[1]
    t = t0
    for kk in range(N):
        for s in range(S + 1):
            if closed and s < S:
                K = np.ascontiguousarray(gains[kk, s])
                Pu = -(K @ P)
                if second:
                    Puz = -(K @ Pz.reshape(Pz.shape[0], n_th * n_z)).reshape(n_u, n_th, n_z)
            rec_t[kk, s] = t
            rec_tz[kk, s] = t_z
            rec_x[kk, s] = x
            if want_pi:
                rec_P[kk, s] = P
            if want_tan:
                rec_xz[kk, s] = Xz
            if second:
                rec_Pz[kk, s] = Pz
            if closed:
                rec_Pu[kk, s] = Pu
                if second:
                    rec_Puz[kk, s] = Puz
            if s == S:
                break
            x, P, Xz, Pz = _rk4_step(kv[kk, s], jac[kk, s], hess[kk, s], x, P, Xz, Pz, Pu,
                                     Puz, Sel, ucols[kk], t_z, h, h_z, want_pi, want_tan,
                                     second, closed)
            t = t + h
            t_z = t_z + h_z
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            return kk, (x, P, Xz, Pz, Pu, Puz, t_z), t
    return -1, (x, P, Xz, Pz, Pu, Puz, t_z), t
