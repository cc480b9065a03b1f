"""The numba kernels behind :mod:`sqp_robust.model.kernels` (importing this module needs numba).

All loops of one mode of the planned simulation; the arithmetic of
:func:`sqp_robust.simulation.planned.rk4_step` (RK4 on x, on the variational system of Θ, eq. 4, and
forward-mode in z with the exact second derivatives).  Shapes as in
:class:`sqp_robust.simulation.planned.ModeTrajectory`.  The model enters as the addresses of its
generated point functions (:func:`point`, :func:`call_point`); :func:`rates` is the field
(explicit, or from the contact KKT system) that every loop here and in
:mod:`sqp_robust.replays._numba_replay` evaluates.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import errors
from numba.extending import intrinsic, overload

# a generated point function compiled as a C callable, void f(const double *y, double *out)
POINT_SIGNATURE = types.void(types.CPointer(types.float64), types.CPointer(types.float64))
NODES = (0.0, 0.5, 0.5, 1.0)
WEIGHTS = (1.0, 2.0, 2.0, 1.0)


def point(fn):
    """Compile a generated ``<group>_point(y, out)`` function as a C callable (cached next to
    its module; NumPy floating-point semantics: x/0 is inf, as in the reference).  The kernels
    take its ``address`` (an int64) and call it with :func:`call_point`: a first-class numba
    function value would cost ≈ 30 ns more per call once passed on to a helper."""
    return numba.cfunc(POINT_SIGNATURE, cache=True, error_model="numpy")(fn)


def _require_contiguous(name, *arrays):
    for arr in arrays:
        if not (isinstance(arr, types.Array) and arr.dtype == types.float64
                and arr.layout == "C"):
            raise errors.TypingError(f"{name} needs contiguous float64 arrays, got {arr}")


def _call_by_address(context, builder, signature, args, arrays, fn_args):
    """Call the C function at address args[0] with the data pointers of the array arguments
    at positions ``arrays`` (each shifted by the int64 argument after it, or not) followed by
    the int64 arguments at positions ``fn_args``."""
    double_ptr = ir.DoubleType().as_pointer()
    pointers = []
    for position, offset in arrays:
        data = context.make_array(signature.args[position])(context, builder,
                                                            args[position]).data
        pointers.append(data if offset is None else builder.gep(data, [args[offset]]))
    fn_type = ir.FunctionType(ir.VoidType(), [double_ptr] * len(pointers)
                              + [ir.IntType(64)] * len(fn_args))
    fn = builder.inttoptr(args[0], fn_type.as_pointer())
    builder.call(fn, pointers + [args[i] for i in fn_args])
    return context.get_dummy_value()


@intrinsic
def call_point(typingctx, address, y, out, offset):
    """Call the point function at ``address`` (from :func:`point`) on contiguous y, writing
    from out[offset] on.  (An intrinsic, not a helper taking views: a jitted call with array
    arguments in a per-point loop costs reference counting at every pass even when not taken.)
    """
    _require_contiguous("call_point", y, out)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, None), (2, 3)], [])

    return types.void(types.int64, y, out, types.int64), codegen


@intrinsic
def call_point_at(typingctx, address, y, y_offset, out, out_offset):
    """:func:`call_point` on y from y[y_offset] on: rows of a C-contiguous batch without taking
    a view of each (a view is reference counted)."""
    _require_contiguous("call_point_at", y, out)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, 2), (3, 4)], [])

    return types.void(types.int64, y, types.int64, out, types.int64), codegen


# the pivoted KKT solve as a C callable: void f(const double *y, double *work, int64 size of
# y, int64 n_q, int64 n_λ, int64 M, int64 Q, int64 J, int64 J̇q̇) — see :func:`rates`
PIVOTED_SIGNATURE = types.void(types.CPointer(types.float64), types.CPointer(types.float64),
                               *([types.int64] * 7))


@intrinsic
def call_pivoted(typingctx, address, y, work, n_y, n_q, n_l, m_fn, q_fn, j_fn, b_fn):
    """Call the pivoted KKT solve at ``address`` (:data:`PIVOTED_SIGNATURE`) on contiguous y
    and work, like :func:`call_point`: no reference counting of the arrays."""
    _require_contiguous("call_pivoted", y, work)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, None), (2, None)],
                                list(range(3, 10)))

    return types.void(types.int64, y, work, *([types.int64] * 7)), codegen


@numba.njit(cache=True, error_model="numpy")
def _solve_in_place(work, k0, n):
    """work[0:n] ← K⁻¹ work[0:n], K the n × n matrix stored row-major from work[k0] (and
    overwritten: its diagonal holds the pivots' reciprocals), by Gaussian elimination with
    partial pivoting.  Unlike numba's ``np.linalg.solve`` it does not raise on a non-finite
    K: NaN and inf propagate, as in NumPy's batched solve, and the replay classifies the
    sample as ``numerical``."""
    for k in range(n):
        pivot_row, best = k, abs(work[k0 + k * n + k])
        for i in range(k + 1, n):
            if abs(work[k0 + i * n + k]) > best:
                pivot_row, best = i, abs(work[k0 + i * n + k])
        if pivot_row != k:         # columns < k are eliminated and never read again
            for j in range(k, n):
                a, b = k0 + k * n + j, k0 + pivot_row * n + j
                work[a], work[b] = work[b], work[a]
            work[k], work[pivot_row] = work[pivot_row], work[k]
        # one division per pivot (a division costs ~10 multiplications; 0 → inf, NaN as before)
        inverse = 1.0 / work[k0 + k * n + k]
        work[k0 + k * n + k] = inverse
        for i in range(k + 1, n):
            factor = work[k0 + i * n + k] * inverse
            if factor != 0.0:
                for j in range(k + 1, n):
                    work[k0 + i * n + j] -= factor * work[k0 + k * n + j]
                work[i] -= factor * work[k]
    for k in range(n - 1, -1, -1):
        acc = work[k]
        for j in range(k + 1, n):
            acc -= work[k0 + k * n + j] * work[j]
        work[k] = acc * work[k0 + k * n + k]


@numba.njit(cache=True, error_model="numpy")
def kkt_work(n_q, n_l):
    """The flat work array of :func:`rates`: w = (q̈, λ) (n), then the KKT matrix (n²), M
    (n_q²) and J (n_λ n_q), n = n_q + n_λ."""
    n = n_q + n_l
    return np.empty(n + n * n + n_q * n_q + n_l * n_q)


@numba.cfunc(PIVOTED_SIGNATURE, cache=True, error_model="numpy")
def _pivoted_kkt(y_ptr, work_ptr, y_size, n_q, n_l, m_fn, q_fn, j_fn, b_fn):
    """work[:n_q + n_λ] ← (q̈, λ) of [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇) at y, assembled
    from the point functions and solved with partial pivoting (the work layout of
    :func:`kkt_work`)."""
    n = n_q + n_l
    y = numba.carray(y_ptr, y_size)
    work = numba.carray(work_ptr, n + n * n + n_q * n_q + n_l * n_q)
    k0 = n
    m0 = k0 + n * n
    j0 = m0 + n_q * n_q
    call_point(m_fn, y, work, m0)
    call_point(q_fn, y, work, 0)
    for i in range(n_q):
        for j in range(n_q):
            work[k0 + i * n + j] = work[m0 + i * n_q + j]
    if n_l > 0:
        call_point(j_fn, y, work, j0)
        call_point(b_fn, y, work, n_q)
        for i in range(n_l):
            work[n_q + i] = -work[n_q + i]
            for j in range(n_q):
                work[k0 + (n_q + i) * n + j] = work[j0 + i * n_q + j]
                work[k0 + j * n + n_q + i] = -work[j0 + i * n_q + j]
            for j in range(n_l):
                work[k0 + (n_q + i) * n + n_q + j] = 0.0
    _solve_in_place(work, k0, n)


def pivoted_kkt_address() -> int:
    """The address of the pivoted KKT solve, entry 5 of a Lagrangian ``fns``."""
    return int(_pivoted_kkt.address)


def rates(fns, n_q, n_l, y, out, work):
    """ẋ at one point y into out: the explicit field (``fns`` = (f,)) or, for a Lagrangian mode
    (``fns`` = (M, Q, J, J̇q̇, D, pivoted, F)), (q̇, q̈) from the contact KKT system
    [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇) (compiled.py), λ left in work[n_q:n_q + n_λ].
    D, where its address is not 0, is the generated ``<mode>_dynamics_point``
    (codegen/kkt.py): the solve in straight-line code without pivoting, which says whether its
    pivots passed their checks; where they did not (or without D) :func:`_pivoted_kkt` assembles
    the system and solves it with partial pivoting.  Both are called by address: a jitted call
    taking arrays here would cost their reference counting at every point.  The mode kind is
    the length of the ``fns`` tuple, so each kind compiles to its own straight-line code."""


@overload(rates, inline="always")
def _rates_overload(fns, n_q, n_l, y, out, work):
    if isinstance(fns, types.UniTuple) and fns.count == 1:
        def explicit(fns, n_q, n_l, y, out, work):
            call_point(fns[0], y, out, 0)
        return explicit

    def lagrangian(fns, n_q, n_l, y, out, work):
        n = n_q + n_l
        if fns[4] != 0:
            call_point(fns[4], y, work, 0)
        if fns[4] == 0 or work[n] != 1.0:
            call_pivoted(fns[5], y, work, y.size, n_q, n_l, fns[0], fns[1], fns[2],
                         fns[3])
        for i in range(n_q):
            out[i] = y[n_q + i]
            out[n_q + i] = work[i]
    return lagrangian


def contact_forces(fns, n_q, n_l, y, work):
    """The contact forces λ of a Lagrangian mode with contacts at y into
    work[n_q:n_q + n_λ] (what the constraints need): the generated ``<mode>_forces_point`` F,
    the last entry of ``fns``, where its address is not 0 and its pivots passed, else
    the pivoted solve, as in :func:`rates`.  Does nothing for an explicit mode."""


@overload(contact_forces, inline="always")
def _contact_forces_overload(fns, n_q, n_l, y, work):
    if isinstance(fns, types.UniTuple) and fns.count == 1:
        def explicit(fns, n_q, n_l, y, work):
            pass
        return explicit

    def lagrangian(fns, n_q, n_l, y, work):
        if fns[6] != 0:
            call_point(fns[6], y, work, 0)
        if fns[6] == 0 or work[n_q + n_l] != 1.0:
            call_pivoted(fns[5], y, work, y.size, n_q, n_l, fns[0], fns[1], fns[2],
                         fns[3])
    return lagrangian


EXPLICIT_FNS = types.UniTuple(types.int64, 1)      # (f,)
LAGRANGIAN_FNS = types.UniTuple(types.int64, 7)    # (M, Q, J, J̇q̇, D or 0, pivoted, F or 0)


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
