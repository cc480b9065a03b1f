"""The numba kernels behind :mod:`sqp_robust.kernels` (importing this module needs numba).

All loops of one mode of the planned simulation; the arithmetic of
:func:`sqp_robust.simulation.planned.rk4_step` (RK4 on x, on the variational system of Θ, eq. 4, and
forward-mode in z with the exact second derivatives).  Shapes as in
:class:`sqp_robust.simulation.planned.ModeTrajectory`.  The model enters as the addresses of its
generated point functions, evaluated at one point by :mod:`sqp_robust.kernels._point`
(:func:`point`, :func:`rates`, :func:`contact_forces`; those that :mod:`.kernels` uses are
re-exported here).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

from sqp_robust.kernels._point import (  # noqa: F401 - re-exported for sqp_robust.kernels
    EXPLICIT_FNS,
    LAGRANGIAN_FNS,
    call_point_at,
    contact_forces,
    kkt_work,
    pivoted_kkt_address,
    point,
    rates,
)

NODES = (0.0, 0.5, 0.5, 1.0)
WEIGHTS = (1.0, 2.0, 2.0, 1.0)


def _signatures(build):
    """One explicit signature per mode kind: ``build(fns_type)``."""
    return [build(EXPLICIT_FNS), build(LAGRANGIAN_FNS)]


@numba.njit(_signatures(lambda fns: types.void(
    fns, types.int64, types.int64, types.float64[:, ::1], types.float64[:, ::1],
    types.float64[:, ::1], types.float64[::1], types.float64[::1], types.float64[::1],
    types.float64[:, ::1], types.float64[::1], types.int64, types.float64[:, :, ::1],
    types.float64[:, ::1])), cache=True, error_model="numpy")
def explicit_rk_batch(fns, n_q, n_l, X, U, P, T, H, nodes, A, weights,
                      first_given, K, X_new):
    """One explicit Runge–Kutta step per row, stages fused with the field (the replay).

    Tableau: stage i at t + nodes[i]·h and x + h Σ_j A[i, j] k_j; x_new = x + h Σ_i
    weights[i] k_i (zero coefficients skipped, so a zero weight never meets a non-finite
    stage).  ``first_given``: K[:, 0] already holds stage 0 (FSAL), else it is evaluated.
    """
    n_x, n_u, n_p = X.shape[1], U.shape[1], P.shape[1]
    n_y = n_x + n_u + n_p + 1
    n_stages = nodes.size
    y = np.empty(n_y)
    work = kkt_work(n_q, n_l)
    for s in range(X.shape[0]):
        h = H[s]
        for a in range(n_u):
            y[n_x + a] = U[s, a]
        for a in range(n_p):
            y[n_x + n_u + a] = P[s, a]
        for i in range(1 if first_given else 0, n_stages):
            for a in range(n_x):
                acc = 0.0
                for j in range(i):
                    if A[i, j] != 0.0:
                        acc += A[i, j] * K[s, j, a]
                y[a] = X[s, a] + acc * h
            y[n_y - 1] = T[s] + nodes[i] * h
            rates(fns, n_q, n_l, y, K[s, i], work)
        for a in range(n_x):
            acc = 0.0
            for j in range(n_stages):
                if weights[j] != 0.0:
                    acc += weights[j] * K[s, j, a]
            X_new[s, a] = X[s, a] + h * acc


@numba.njit(_signatures(lambda fns: types.void(
    fns, types.int64, types.int64, types.float64[:, ::1], types.float64[:, ::1],
    types.float64[:, ::1])), cache=True, error_model="numpy")
def field_batch(fns, n_q, n_l, Y, Xdot, forces):
    """ẋ (and, for a Lagrangian mode, the contact forces λ) at every row of Y (the replay)."""
    work = kkt_work(n_q, n_l)
    for s in range(Y.shape[0]):
        rates(fns, n_q, n_l, Y[s], Xdot[s], work)
        for i in range(forces.shape[1]):
            forces[s, i] = work[n_q + i]


@numba.njit(_signatures(lambda fns: types.void(
    fns, types.int64, types.int64, types.int64, types.float64[:, ::1],
    types.float64[:, ::1])), cache=True, error_model="numpy")
def constraints_batch(fns, n_q, n_l, c_fn, Y, out):
    """The constraints (point function at address c_fn) at every row y of Y, with the contact
    forces of the mode's KKT system at y appended where the mode has them (the replay)."""
    n_y = Y.shape[1]
    y = np.empty(n_y + n_l)
    work = kkt_work(n_q, n_l)
    for s in range(Y.shape[0]):
        for a in range(n_y):
            y[a] = Y[s, a]
        if n_l > 0:
            contact_forces(fns, n_q, n_l, y, work)
            for a in range(n_l):
                y[n_y + a] = work[n_q + a]
        call_point_at(c_fn, y, 0, out, s * out.shape[1])


@numba.njit(_signatures(lambda fns: types.int64(
    fns, types.int64, types.int64, types.float64[::1], types.float64[:, ::1],
    types.float64[::1], types.float64, types.float64, types.int64,
    types.float64[:, :, :, ::1])), cache=True, error_model="numpy")
def stage_points(fns, n_q, n_l, x0, inputs, p, t0, h, substeps, Y):
    """Integrate x alone and record every RK4 stage point y = (X, u, p, t) into Y.

    Returns the first interval after which x is not finite, or −1.
    """
    n_x, n_u, n_p = x0.size, inputs.shape[1], p.size
    n_y = n_x + n_u + n_p + 1
    x, t = x0.copy(), t0
    y, k = np.empty(n_y), np.zeros(n_x)
    work = kkt_work(n_q, n_l)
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
                rates(fns, n_q, n_l, y, k, work)
                w = WEIGHTS[j] / 6.0
                for a in range(n_x):
                    x_new[a] += w * h * k[a]
            x, t = x_new, t + h
        if not np.all(np.isfinite(x)):
            return kk
    return -1


@numba.njit(cache=True, error_model="numpy")
def _axpy(out, a, x, spans):
    """out[z] += a·x[z] over the column spans (two [start, stop) ranges); nothing for a = 0
    (structural zeros of f_y and f_yy: the velocity rows of a Lagrangian mode, …)."""
    if a == 0.0:
        return
    for r in range(2):
        for z in range(spans[r, 0], spans[r, 1]):
            out[z] += a * x[z]


@numba.njit(cache=True, error_model="numpy")
def _stage_rates(jac, hess, P, Pu, Sel, Xz, Pz, Puz, ucol, ts_z, spans, flags, work):
    """At one stage: L = f_y ∂y/∂θ, k_z = f_y y_z, L_z (simulate._rates) into ``work``.

    L_z = Σ_b (Σ_a f_yy,iba ∂y_a/∂θ) y_z,b + f_x Θ_z (+ f_u Θ_u,z): the Hessian is contracted
    with ∂y/∂θ (n_θ columns) before y_z (n_z columns), and y_z's structure (the unit input
    columns, the zero p rows, the t row) and the causal zeros of the tangents are used.
    """
    want_pi, want_tan, second, closed = flags
    L, k_z, L_z, P_t, HP = work
    n_x, n_y, n_u = Xz.shape[0], P_t.shape[0], Pu.shape[0]
    n_th, n_p = P.shape[1], Sel.shape[0]
    ti = n_y - 1
    if want_pi:
        P_t[:] = 0.0
        P_t[:n_x] = P
        if closed:
            P_t[n_x:n_x + n_u] = Pu
        P_t[n_x + n_u:n_x + n_u + n_p] = Sel
        L[:] = jac @ P_t
    if not want_tan:
        return
    for i in range(n_x):
        k_z[i] = 0.0
        _axpy(k_z[i], jac[i, ti], ts_z, spans)
        for b in range(n_x):
            _axpy(k_z[i], jac[i, b], Xz[b], spans)
        for a in range(n_u):
            k_z[i, ucol + a] += jac[i, n_x + a]
    if not second:
        return
    HP[:] = 0.0
    for i in range(n_x):
        for b in range(n_y):
            for a in range(n_y):
                hv = hess[i, b, a]
                if hv != 0.0:
                    for q in range(n_th):
                        HP[i, b, q] += hv * P_t[a, q]
        for q in range(n_th):
            row = L_z[i, q]
            row[:] = 0.0
            _axpy(row, HP[i, ti, q], ts_z, spans)
            for b in range(n_x):
                _axpy(row, HP[i, b, q], Xz[b], spans)
                _axpy(row, jac[i, b], Pz[b, q], spans)
            if closed:
                for b in range(n_u):
                    _axpy(row, jac[i, n_x + b], Puz[b, q], spans)
            for a in range(n_u):
                row[ucol + a] += HP[i, n_x + a, q]


@numba.njit(cache=True, error_model="numpy")
def _combine(base, c, h, rate, hz, dtc, spans, out):
    """out = base + c (h·rate + rate₀ ⊗ h_z) on the active columns, rows of (…, n_z) arrays;
    h_z has one non-zero column ``dtc``, and ``hz`` = rate₀ · h_z[dtc] per row."""
    for i in range(base.shape[0]):
        for r in range(2):
            for z in range(spans[r, 0], spans[r, 1]):
                d = h * rate[i, z]
                if z == dtc:
                    d += hz[i]
                out[i, z] = base[i, z] + c * d


@numba.njit(cache=True, error_model="numpy")
def _rk4_step(kv, jac, hess, x, P, Xz, Pz, Pu, Puz, Sel, ucol, t_z, h, h_z, dtc, spans, flags,
              work):
    """One RK4 sub-step of (x, Θ, x_z, Θ_z) from its four stage evaluations, in place."""
    want_pi, want_tan, second, closed = flags
    L, k_z, L_z = work[0], work[1], work[2]
    n_x, n_th, n_z = Xz.shape[0], P.shape[1], Xz.shape[1]
    hzv = h_z[dtc] if dtc >= 0 else 0.0
    x_new, P_new, xz_new, Pz_new = x.copy(), P.copy(), Xz.copy(), Pz.copy()
    P_s, Xz_s, Pz_s = P.copy(), Xz.copy(), Pz.copy()
    n_zt = Pz.shape[2]                # n_z with ∂Θ/∂z, else 0
    Pz2, Lz2 = Pz.reshape(n_x * n_th, n_zt), L_z.reshape(n_x * n_th, n_z)
    Pzs2, Pzn2 = Pz_s.reshape(n_x * n_th, n_zt), Pz_new.reshape(n_x * n_th, n_zt)
    k = kv[0]
    for j in range(4):
        c = NODES[j]
        if j > 0:
            P_s[:] = P + c * h * L
            if want_tan:
                _combine(Xz, c, h, k_z, k * hzv, dtc, spans, Xz_s)
            if second:
                _combine(Pz2, c, h, Lz2, L.reshape(n_x * n_th) * hzv, dtc, spans, Pzs2)
        k = kv[j]
        _stage_rates(jac[j], hess[j], P_s, Pu, Sel, Xz_s, Pz_s, Puz, ucol, t_z + c * h_z,
                     spans, flags, work)
        w = WEIGHTS[j] / 6.0
        x_new += w * h * k
        if want_pi:
            P_new += w * h * L
        if want_tan:
            _combine(xz_new, w, h, k_z, k * hzv, dtc, spans, xz_new)
        if second:
            _combine(Pzn2, w, h, Lz2, L.reshape(n_x * n_th) * hzv, dtc, spans, Pzn2)
    return x_new, P_new, xz_new, Pz_new


@numba.njit(cache=True, error_model="numpy")
def propagate(kv, jac, hess, state, gains, Sel, ucols, t0, h, h_z, z_dt, flags, rec):
    """Every sub-step of one mode: record (t, t_z, x, Θ, x_z, Θ_z, Θ_u, Θ_u,z) at every
    sub-step point and return (first non-finite interval or −1, final state, final t).

    ``state`` = (x, Θ, x_z, Θ_z, Θ_u, Θ_u,z, t_z), ``flags`` = (Θ?, ∂x/∂z?, ∂Θ/∂z?, closed loop?),
    ``rec`` = the record arrays in that order with the times first; absent parts are empty.
    Tangent columns of inputs after the current interval are zero (causality) and skipped;
    ``z_dt`` is the first δt column.
    """
    want_pi, want_tan, second, closed = flags
    x, P, Xz, Pz, Pu, Puz, t_z = state
    rec_t, rec_tz, rec_x, rec_P, rec_xz, rec_Pz, rec_Pu, rec_Puz = rec
    N, S = kv.shape[0], kv.shape[1]
    n_x, n_u, n_th, n_z = x.size, Pu.shape[0], P.shape[1], Xz.shape[1]
    n_y = jac.shape[4]
    work = (np.zeros((n_x, n_th)), np.zeros((n_x, n_z)), np.zeros((n_x, n_th, n_z)),
            np.zeros((n_y, n_th)), np.zeros((n_x, n_y, n_th)))
    dtc = -1
    for z in range(h_z.size):
        if h_z[z] != 0.0:
            dtc = z
    t = t0
    for kk in range(N):
        spans = np.zeros((2, 2), dtype=np.int64)
        if want_tan:                  # inputs up to this interval, and every δt
            spans[0, 1], spans[1, 0], spans[1, 1] = min(ucols[kk] + n_u, z_dt), z_dt, n_z
        for s in range(S + 1):
            if closed and s < S:
                K = np.ascontiguousarray(gains[kk, s])
                Pu = -(K @ P)
                if second:
                    Puz = -(K @ Pz.reshape(n_x, n_th * n_z)).reshape(n_u, n_th, n_z)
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
                                     Puz, Sel, ucols[kk], t_z, h, h_z, dtc, spans, flags, work)
            t = t + h
            t_z = t_z + h_z
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            return kk, (x, P, Xz, Pz, Pu, Puz, t_z), t
    return -1, (x, P, Xz, Pz, Pu, Puz, t_z), t
