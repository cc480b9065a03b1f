"""The accurate replay's event-driven step loop, compiled (numba): one sample at a time.

:func:`replay_mode` runs every sample of one planned mode from where it stands to the guard's
event, the end of the horizon or its failure, with the arithmetic and rules of the batched
NumPy loop in :mod:`sqp_robust.hybrid_sim` (``_attempt``, ``_complete``, ``_apply_step``,
``_monitor_checks``, ``_first_crossing``, ``_bracket_root``, ``_golden_min``,
``_record_points``, ``_new_piece``): the DOPRI5 step and its error control, the quartic dense
output on ``monitor_points`` + 1 points, the located first crossings of the guard (arming rule)
and of every checked constraint (with the golden-section dip search), the tie rule, the input
pieces of open- and closed-loop plans, the recording of grid points.  A sample never returns to
an earlier planned mode, so the modes can run one after the other; the reset map and the entry
into the next mode stay with the Python driver (``hybrid_sim._replay_accurate_compiled``).

Importing this module needs numba.  The NumPy loop stays the reference the tests compare with.
"""

from __future__ import annotations

import numba
import numpy as np

from sqp_robust._numba_kernels import _kkt_work, _rates_work, call_point

NO_FAILURE, NUMERICAL = -1, -2          # fail_code: else the position of the failing check
RUNNING, SWITCHED, STOPPED = 0, 1, 2    # status after replay_mode
GUARD, CHECK = 0, 1                     # which function an event search evaluates

_JIT = dict(cache=True, error_model="numpy")


@numba.njit(inline="always", **_JIT)
def _dense_state(x0, Qd, theta, out):
    """out = x0 + Qd (θ, θ², θ³, θ⁴) (dopri5.dense_state)."""
    theta2 = theta * theta
    p1, p2, p3, p4 = theta, theta2, theta2 * theta, theta2 * theta2
    for a in range(x0.size):
        out[a] = x0[a] + (Qd[a, 0] * p1 + Qd[a, 1] * p2 + Qd[a, 2] * p3 + Qd[a, 3] * p4)


@numba.njit(inline="always", **_JIT)
def _fill_y(y, x, u, p, t):
    n_x, n_u, n_p = x.size, u.size, p.size
    for a in range(n_x):
        y[a] = x[a]
    for a in range(n_u):
        y[n_x + a] = u[a]
    for a in range(n_p):
        y[n_x + n_u + a] = p[a]
    y[n_x + n_u + n_p] = t


@numba.njit(inline="always", **_JIT)
def _guard_or_checks(fns, dims, which, y, y_ext, xdot, cvals, work):
    """The guard (which = GUARD, into cvals[0]) or every constraint (into cvals) at y."""
    kind, n_q, n_l = dims[0], dims[1], dims[2]
    if which == GUARD:
        call_point(fns[6], y, cvals, 0)
        return
    if n_l > 0:
        w = work[0]
        _rates_work(kind, fns, n_q, n_l, y, xdot, w, work[1], work[2], work[3])
        n_y = y.size
        for a in range(n_y):
            y_ext[a] = y[a]
        for a in range(n_l):
            y_ext[n_y + a] = w[n_q + a]
        call_point(fns[5], y_ext, cvals, 0)
    else:
        call_point(fns[5], y, cvals, 0)


@numba.njit(inline="always", **_JIT)
def _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, theta, buf, work):
    """The guard or checked constraint column ``col`` on the dense output at step fraction θ."""
    x, y, y_ext, xdot, cvals = buf
    _dense_state(x0, Qd, theta, x)
    _fill_y(y, x, u, p, t0 + theta * h)
    _guard_or_checks(fns, dims, which, y, y_ext, xdot, cvals, work)
    return cvals[0] if which == GUARD else cvals[col]


@numba.njit(inline="always", **_JIT)
def _crossed(which, v):
    return v <= 0.0 if which == GUARD else v < 0.0


@numba.njit(inline="always", **_JIT)
def _bracket_root(fns, dims, which, col, x0, Qd, u, p, t0, h, lo, hi, f_lo, f_hi, tol, buf,
                  work, root_iterations):
    """Illinois regula falsi on [lo, hi] (hybrid_sim._bracket_root, one bracket): returns hi."""
    last = 0
    if not hi - lo > tol:
        return hi
    for _ in range(root_iterations):
        width = hi - lo
        theta = lo + width * f_lo / (f_lo - f_hi)
        if not np.isfinite(theta):
            theta = lo + 0.5 * width
        theta = min(max(theta, lo + 0.5 * tol), hi - 0.5 * tol)
        f = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, theta, buf, work)
        if _crossed(which, f):
            if last == 1:
                f_lo *= 0.5
            hi, f_hi, last = theta, f, 1
        else:
            if last == -1:
                f_hi *= 0.5
            lo, f_lo, last = theta, f, -1
        if not hi - lo > tol:
            break
    return hi


@numba.njit(inline="always", **_JIT)
def _golden_min(fns, dims, which, col, x0, Qd, u, p, t0, h, a, b, buf, work, iterations):
    """Golden-section search for the minimum on [a, b] (hybrid_sim._golden_min, one row)."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, c, buf, work)
    fd = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, d, buf, work)
    for _ in range(iterations):
        if fc < fd:
            b = d
            new = b - ratio * (b - a)
            f_new = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, new, buf, work)
            c, d, fc, fd = new, c, f_new, fc
        else:
            a = c
            new = a + ratio * (b - a)
            f_new = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, new, buf, work)
            c, d, fc, fd = d, new, fd, f_new
    if fc < fd:
        return c, fc
    return d, fd


@numba.njit(**_JIT)
def _first_crossing(fns, dims, which, col, values, thetas, start, x0, Qd, u, p, t0, h, tol,
                    buf, work, search):
    """First θ ≥ θ_start where the function crosses, inf if none (hybrid_sim._first_crossing
    for one row): the sampled crossing located, every near-zero local minimum before it
    refined and, if it crosses, its crossing located; the earliest wins."""
    root_iterations, golden_iterations = search
    m = values.size
    first = m
    for q in range(start, m):
        if _crossed(which, values[q]):
            first = q
            break
    out = np.inf
    if first < m:
        if first == start:
            out = thetas[first]
        else:
            out = _bracket_root(fns, dims, which, col, x0, Qd, u, p, t0, h, thetas[first - 1],
                                thetas[first], values[first - 1], values[first], tol, buf,
                                work, root_iterations)
    for q in range(start, first):
        v = values[q]
        left = values[q - 1] if q > start else np.inf
        right = values[q + 1] if q < m - 1 else np.inf
        spread = 0.0
        if np.isfinite(left):
            spread = abs(left - v)
        if np.isfinite(right):
            spread = max(spread, abs(right - v))
        if not (v <= left and v <= right and v - spread <= 0.0):
            continue
        a, b = thetas[max(q - 1, start)], thetas[min(q + 1, m - 1)]
        theta_min, f_min = _golden_min(fns, dims, which, col, x0, Qd, u, p, t0, h, a, b, buf,
                                       work, golden_iterations)
        if _crossed(which, f_min):
            f_a = _value_at(fns, dims, which, col, x0, Qd, u, p, t0, h, a, buf, work)
            th = _bracket_root(fns, dims, which, col, x0, Qd, u, p, t0, h, a, theta_min, f_a,
                               f_min, tol, buf, work, root_iterations)
            out = min(out, th)
    return out


@numba.njit(inline="always", **_JIT)
def _applied_input(plan_arrays, dims, reals, t, x, u):
    """u ← the input of the mode at t for state x (ReplayPlan.applied_inputs, one sample)."""
    inputs, gains, reference = plan_arrays
    closed, N, S = dims[4], dims[5], dims[6]
    T, dt = reals[0], reals[2]
    raw = np.floor((t - T) / (dt / S) + 1e-9)
    step = int(min(max(raw, 0.0), N * S - 1))
    k, sub = step // S, step % S
    for a in range(u.size):
        u[a] = inputs[k, a]
    if closed:
        ref_sub = S if raw >= N * S else sub
        for a in range(u.size):
            acc = 0.0
            for c in range(x.size):
                acc += gains[k, sub, a, c] * (reference[k, ref_sub, c] - x[c])
            u[a] += acc


@numba.njit(inline="always", **_JIT)
def _next_break(dims, reals, t):
    """The next input breakpoint after t (ReplayPlan.next_break, one sample)."""
    closed, N, S = dims[4], dims[5], dims[6]
    T, dt, end = reals[0], reals[2], reals[3]
    length, count = (dt / S, N * S) if closed else (dt, N)
    k = max(np.floor((t - T) / length + 1e-9) + 1, 1.0)
    return min(T + k * length, end) if k < count else end


@numba.njit(**_JIT)
def replay_mode(fns, dims, reals, plan_arrays, tableau, check_cols, rows, state, outcome,
                history):
    """Run samples ``rows`` of one planned mode until their event, the horizon end or a stop.

    ``fns`` = addresses (int64) of the point functions (f, M, Q, J, J̇q̇, constraints, guard);
    ``dims`` = (kind, n_q, n_l, has_guard, closed, N, S, last_mode, monitor_points, max_steps,
    record, mode index, root iterations, golden iterations); ``reals`` = (T_i, T_{i+1}, δt_i,
    horizon end, rtol, atol, root tolerance, tie tolerance); ``tableau`` = (nodes, A, weights,
    error weights, dense (7, 4), monitor thetas); ``state`` = (x, t, p, u, h, k_first,
    k_valid, armed, piece_end, steps, next_out, follow, status, over); ``outcome`` =
    (fail_code, fail_time, fail_value, fail_mode); ``history`` = (grid, x (G, B, n_x),
    mode (G, B)).  On return ``status[s]`` is SWITCHED (x, t are the state just before the
    guard's event: the driver applies the reset), or STOPPED; ``over[s]`` says the step budget
    ran out on the switching step.
    """
    kind, n_q, n_l, has_guard = dims[0], dims[1], dims[2], dims[3]
    closed, last_mode = dims[4], dims[7]
    monitor_points, max_steps, record, mode_index = dims[8], dims[9], dims[10], dims[11]
    search = (dims[12], dims[13])
    T_next, t_end, rtol, atol = reals[1], reals[3], reals[4], reals[5]
    root_tolerance, tie_tolerance = reals[6], reals[7]
    nodes, A, weights, err_w, dense, thetas = tableau
    X, Tt, P, U, H, Kf, k_valid, armed, piece_end, steps, next_out, follow, status, over = state
    fail_code, fail_time, fail_value, fail_mode = outcome
    grid, hist_x, hist_mode = history
    n_x, n_u, n_p = X.shape[1], U.shape[1], P.shape[1]
    n_y = n_x + n_u + n_p + 1
    n_stages, m = nodes.size, monitor_points + 1
    n_checks = check_cols.size
    n_c = 1
    for c in range(n_checks):
        n_c = max(n_c, check_cols[c] + 1)
    work = _kkt_work(n_q, n_l)
    K = np.empty((n_stages, n_x))
    y, y_ext = np.empty(n_y), np.empty(n_y + max(n_l, 1))
    x0, x1, xs, xdot = np.empty(n_x), np.empty(n_x), np.empty(n_x), np.empty(n_x)
    cvals = np.empty(max(n_c, 1))
    Qd = np.empty((n_x, 4))
    g_vals = np.empty(m)
    C = np.empty((n_checks, m))
    theta_c = np.empty(max(n_checks, 1))
    buf = (xs, y, y_ext, xdot, cvals)
    for r in range(rows.size):
        s = rows[r]
        u, p = U[s], P[s]
        while status[s] == RUNNING:
            t0 = Tt[s]
            h = min(H[s], piece_end[s] - t0)
            for a in range(n_x):
                x0[a] = X[s, a]
            if not k_valid[s]:
                _fill_y(y, x0, u, p, t0)
                _rates_work(kind, fns, n_q, n_l, y, Kf[s], work[0], work[1],
                            work[2], work[3])
            for a in range(n_x):
                K[0, a] = Kf[s, a]
            # -- one DOPRI5 step (hybrid_sim._attempt, dopri5.step on the 7-stage tableau)
            for a in range(n_u):
                y[n_x + a] = u[a]
            for a in range(n_p):
                y[n_x + n_u + a] = p[a]
            for i in range(1, n_stages):
                for a in range(n_x):
                    acc = 0.0
                    for j in range(i):
                        if A[i, j] != 0.0:
                            acc += A[i, j] * K[j, a]
                    y[a] = x0[a] + acc * h
                y[n_y - 1] = t0 + nodes[i] * h
                _rates_work(kind, fns, n_q, n_l, y, K[i], work[0], work[1], work[2],
                            work[3])
            norm = 0.0
            for a in range(n_x):
                acc = 0.0
                for j in range(n_stages):
                    if weights[j] != 0.0:
                        acc += weights[j] * K[j, a]
                x1[a] = x0[a] + h * acc
                err = 0.0
                for j in range(n_stages):
                    err += err_w[j] * K[j, a]
                scale = atol + rtol * max(abs(x0[a]), abs(x1[a]))
                norm += (h * err / scale) ** 2
            norm = np.sqrt(norm / n_x)
            tiny = h <= 1e-14 * max(1.0, abs(t0))
            ok = norm <= 1.0 or tiny
            factor = 0.9 * norm ** (-1.0 / 5.0)
            if np.isnan(factor):
                factor = 0.2
            factor = min(max(factor, 0.2), 5.0 if ok else 1.0)
            proposal = h * factor
            H[s] = max(H[s], proposal) if (ok and h < H[s]) else proposal
            k_valid[s] = True
            steps[s] += 1
            if ok:
                _complete(fns, dims, reals, plan_arrays, tableau, check_cols, s, x0, x1, K, h,
                          u, p, state, outcome, history, buf, work, Qd, g_vals, C, theta_c,
                          search)
            if (steps[s] >= max_steps or not np.isfinite(H[s])
                    or (tiny and not np.isfinite(norm))):
                if status[s] == SWITCHED:
                    over[s] = True          # recorded in the next mode, after the reset
                else:
                    if fail_code[s] == NO_FAILURE:
                        fail_code[s], fail_time[s], fail_mode[s] = NUMERICAL, Tt[s], mode_index
                        fail_value[s] = np.nan
                    status[s] = STOPPED
            if status[s] == RUNNING and fail_code[s] != NO_FAILURE and not follow[s]:
                status[s] = STOPPED


@numba.njit(**_JIT)
def _complete(fns, dims, reals, plan_arrays, tableau, check_cols, s, x0, x1, K, h, u, p,
              state, outcome, history, buf, work, Qd, g_vals, C, theta_c, search):
    """An accepted step of sample s: guard event, constraint crossings, grid points, then the
    step applied (hybrid_sim._complete and _apply_step)."""
    has_guard, closed, last_mode = dims[3], dims[4], dims[7]
    record, mode_index = dims[10], dims[11]
    T_next, t_end = reals[1], reals[3]
    root_tolerance, tie_tolerance = reals[6], reals[7]
    nodes, A, weights, err_w, dense, thetas = tableau
    X, Tt, P, U, H, Kf, k_valid, armed, piece_end, steps, next_out, follow, status, over = state
    fail_code, fail_time, fail_value, fail_mode = outcome
    grid, hist_x, hist_mode = history
    xs, y, y_ext, xdot, cvals = buf
    n_x, n_stages, m = x0.size, K.shape[0], thetas.size
    n_checks = check_cols.size
    t0 = Tt[s]
    for a in range(n_x):
        for c in range(4):
            acc = 0.0
            for j in range(n_stages):
                acc += K[j, a] * dense[j, c]
            Qd[a, c] = h * acc
    tol = root_tolerance / max(h, 1e-300)
    live = fail_code[s] == NO_FAILURE
    for q in range(m):
        if q == 0:
            for a in range(n_x):
                xs[a] = x0[a]
        elif q == m - 1:
            for a in range(n_x):
                xs[a] = x1[a]
        else:
            _dense_state(x0, Qd, thetas[q], xs)
        _fill_y(y, xs, u, p, t0 + thetas[q] * h)
        if has_guard:
            _guard_or_checks(fns, dims, GUARD, y, y_ext, xdot, cvals, work)
            g_vals[q] = cvals[0]
        if live and n_checks:
            _guard_or_checks(fns, dims, CHECK, y, y_ext, xdot, cvals, work)
            for c in range(n_checks):
                C[c, q] = cvals[check_cols[c]]
    theta_end, event = 1.0, False
    if has_guard:
        first_positive = m
        for q in range(m):
            if g_vals[q] > 0.0:
                first_positive = q
                break
        start = 0 if armed[s] else first_positive
        theta_g = np.inf
        if start < m:
            theta_g = _first_crossing(fns, dims, GUARD, 0, g_vals, thetas, start, x0, Qd, u, p,
                                      t0, h, tol, buf, work, search)
        event = np.isfinite(theta_g)
        if event:
            theta_end = theta_g
        if first_positive < m:
            armed[s] = True
    if live and n_checks:
        any_hit = False
        for c in range(n_checks):
            th = _first_crossing(fns, dims, CHECK, check_cols[c], C[c], thetas, 0, x0, Qd, u,
                                 p, t0, h, tol, buf, work, search)
            theta_c[c] = np.inf if th > theta_end else th
            any_hit = any_hit or np.isfinite(theta_c[c])
        if any_hit:
            earliest = np.inf
            for c in range(n_checks):
                earliest = min(earliest, t0 + theta_c[c] * h)
            for c in range(n_checks):
                if t0 + theta_c[c] * h <= earliest + tie_tolerance:
                    fail_code[s], fail_time[s], fail_mode[s] = c, t0 + theta_c[c] * h, mode_index
                    fail_value[s] = _value_at(fns, dims, CHECK, check_cols[c], x0, Qd, u, p,
                                              t0, h, theta_c[c], buf, work)
                    break
    t_stop = t0 + theta_end * h
    if record:
        last = grid.size - 1
        while next_out[s] <= last and grid[next_out[s]] <= t_stop + 1e-12:
            j = next_out[s]
            theta = min(max((grid[j] - t0) / h, 0.0), 1.0)
            _dense_state(x0, Qd, theta, hist_x[j, s])
            hist_mode[j, s] = mode_index
            next_out[s] += 1
    # -- apply the step (hybrid_sim._apply_step)
    if event:
        _dense_state(x0, Qd, theta_end, X[s])
        Tt[s] = t_stop
        status[s] = SWITCHED
        return
    for a in range(n_x):
        X[s, a] = x1[a]
        Kf[s, a] = K[n_stages - 1, a]
    Tt[s] = t_stop
    if t0 + h >= piece_end[s] - 1e-12 * max(1.0, abs(t0)):
        Tt[s] = piece_end[s]
        t = Tt[s]
        if not closed or t < T_next - 1e-12 or last_mode:
            _applied_input(plan_arrays, dims, reals, t, X[s], U[s])
        piece_end[s] = _next_break(dims, reals, t)
        k_valid[s] = False
    finite = True
    for a in range(n_x):
        finite = finite and np.isfinite(X[s, a])
    if not finite:
        if fail_code[s] == NO_FAILURE:
            fail_code[s], fail_time[s], fail_mode[s] = NUMERICAL, Tt[s], mode_index
            fail_value[s] = np.nan
        status[s] = STOPPED
    elif Tt[s] >= t_end:
        status[s] = STOPPED
