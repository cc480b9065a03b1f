"""The accurate replay's event-driven step loop, compiled (numba): one sample at a time.

:func:`replay_mode` runs every sample of one planned mode from where it stands to the guard's
event, the end of the horizon or its failure, with the arithmetic and rules of the batched
NumPy loop in :mod:`sqp_robust.replays.accurate` (``attempt_step``, ``complete_step``,
``apply_step``, ``monitor_checks``, ``first_crossing``, ``bracket_root``, ``golden_min``,
``record_points``, ``new_piece``, ``track_margins``): the DOPRI5 step and its error control,
the quartic dense output on ``monitor_points`` + 1 points, the located first crossings of the
guard (arming rule) and of every checked constraint (with the golden-section dip search), the
tie rule, the input pieces of open- and closed-loop plans, the recording of grid points and
the running minima of the checked constraints.  A sample never returns to an earlier planned
mode, so the modes can run one after the other; the reset map and the entry into the next mode
stay with the Python driver (``replays.compiled_loop.replay_accurate_compiled``).

Performance: the common step — no sampled crossing, no near-zero dip — runs inline in
:func:`replay_mode`; only a step with something to locate calls :func:`first_crossing`.
(A jitted call that takes arrays costs their reference counting at every pass.)

Importing this module needs numba.  The NumPy loop stays the reference the tests compare with.
"""

from __future__ import annotations

import numba
import numpy as np

from sqp_robust.model._numba_point import call_point, contact_forces, kkt_work, rates
from sqp_robust.replays._numba_events import (CHECK, GUARD, _dense_state, _first_crossing,
                                              _scan, _track_margins, _value)

NO_FAILURE, NUMERICAL = -1, -2          # fail_code: else the position of the failing check
RUNNING, SWITCHED, STOPPED = 0, 1, 2    # status after replay_mode

_JIT = dict(cache=True, error_model="numpy")


@numba.njit(inline="always", **_JIT)
def _applied_input(plan_arrays, closed, N, S, T, dt, t, x, u):
    """u ← the input of the mode at t for state x (ReplayPlan.applied_inputs, one sample)."""
    inputs, gains, reference = plan_arrays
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
def _next_break(closed, N, S, T, dt, end, t):
    """The next input breakpoint after t (ReplayPlan.next_break, one sample)."""
    length, count = (dt / S, N * S) if closed else (dt, N)
    k = max(np.floor((t - T) / length + 1e-9) + 1, 1.0)
    return min(T + k * length, end) if k < count else end


@numba.njit(**_JIT)
def _fail_numerical(outcome, s, t, mode_index):
    """Sample s fails ``numerical`` at t unless it has failed before.  (Not inlined: inlined,
    numba lost these writes — the step-budget test in tests/test_kernels.py saw it.)"""
    fail_code, fail_time, fail_value, fail_mode = outcome
    if fail_code[s] == NO_FAILURE:
        fail_code[s], fail_time[s], fail_mode[s], fail_value[s] = NUMERICAL, t, mode_index, np.nan


@numba.njit(**_JIT)
def replay_mode(fns, c_fn, g_fn, dims, reals, plan_arrays, tableau, check_cols, rows, state,
                outcome, history, margins):
    """Run samples ``rows`` of one planned mode until their event, the horizon end or a stop.

    ``fns`` = the mode's field functions (``_numba_kernels.rates``), ``c_fn``/``g_fn`` the
    addresses of its constraints and of its watched guard's point functions;
    ``dims`` = (n_q, n_λ, has_guard, closed, N, S, last_mode, monitor_points, max_steps,
    record, mode index, root iterations, golden iterations, number of the mode's constraints —
    checked or not, all are written —, track margins); ``reals`` = (T_i, T_{i+1}, δt_i,
    horizon end, rtol, atol, root tolerance, tie tolerance); ``tableau`` = (nodes, A, weights,
    error weights, dense (7, 4), monitor thetas); ``state`` = (x, t, p, u, h, k_first,
    k_valid, armed, piece_end, steps, next_out, follow, status, over); ``outcome`` =
    (fail_code, fail_time, fail_value, fail_mode); ``history`` = (grid, x (G, B, n_x),
    mode (G, B)); ``margins`` = (value (B, n_slots), time (B, n_slots), slot of each checked
    constraint (n_checks,)): the running minimum of every checked constraint and its time,
    lowered on every accepted step when tracked (:func:`_track_margins`).  On return
    ``status[s]`` is SWITCHED (x, t are the state just before the guard's event: the driver
    applies the reset), or STOPPED; ``over[s]`` says the step budget ran out on the switching
    step.
    """
    n_q, n_l, has_guard, closed, N, S = dims[0], dims[1], dims[2], dims[3], dims[4], dims[5]
    last_mode, monitor_points, max_steps, record, mode_index = (dims[6], dims[7], dims[8],
                                                                 dims[9], dims[10])
    search = (dims[11], dims[12])
    n_c, track = dims[13], dims[14] != 0
    T_i, T_next, dt, t_end, rtol, atol = (reals[0], reals[1], reals[2], reals[3], reals[4],
                                          reals[5])
    root_tolerance, tie_tolerance = reals[6], reals[7]
    nodes, A, weights, err_w, dense_w, thetas = tableau
    X, Tt, P, U, H, Kf, k_valid, armed, piece_end, steps, next_out, follow, status, over = state
    fail_code, fail_time, fail_value, fail_mode = outcome
    grid, hist_x, hist_mode = history
    n_x, n_u, n_p = X.shape[1], U.shape[1], P.shape[1]
    n_y = n_x + n_u + n_p + 1
    n_stages, m = nodes.size, monitor_points + 1
    n_checks = check_cols.size
    work = kkt_work(n_q, n_l)
    K = np.empty((n_stages, n_x))
    y = np.empty(n_y + n_l)
    x0, x1, xs, xdot = np.empty(n_x), np.empty(n_x), np.empty(n_x), np.empty(n_x)
    cvals = np.empty(max(n_c, 1))
    Qd = np.empty((n_x, 4))
    acc_x = np.empty(n_x)
    # the sampled values of the watched guard (row 0) and of each checked constraint (rows 1…)
    V = np.empty((1 + n_checks, m))
    suspect = np.empty(1 + n_checks, dtype=np.bool_)
    theta_c = np.empty(max(n_checks, 1))
    # contact forces at the step's ends, from its first and last stage: the constraints there
    # need no KKT solve of their own (the same point, the same numbers)
    forces_start, forces_end = np.empty(n_l), np.empty(n_l)
    bufs = (xs, y, cvals, work)
    for r in range(rows.size):
        s = rows[r]
        u, p = U[s], P[s]
        forces_known = False
        for a in range(n_u):
            y[n_x + a] = u[a]
        for a in range(n_p):
            y[n_x + n_u + a] = p[a]
        while status[s] == RUNNING:
            t0 = Tt[s]
            h = min(H[s], piece_end[s] - t0)
            for a in range(n_x):
                x0[a] = X[s, a]
            fresh = not k_valid[s] or (n_l > 0 and not forces_known)
            if not fresh:
                for a in range(n_x):
                    K[0, a] = Kf[s, a]
            # -- one DOPRI5 step (replays.accurate.attempt_step; dopri5.step on the 7-stage tableau;
            # stage 0 at (x0, t0) unless it is the previous step's last, FSAL)
            for i in range(0 if fresh else 1, n_stages):
                for a in range(n_x):
                    acc_x[a] = 0.0
                for j in range(i):
                    if A[i, j] != 0.0:
                        for a in range(n_x):
                            acc_x[a] += A[i, j] * K[j, a]
                for a in range(n_x):
                    y[a] = x0[a] + acc_x[a] * h
                y[n_y - 1] = t0 + nodes[i] * h
                rates(fns, n_q, n_l, y, xdot, work)
                for a in range(n_x):
                    K[i, a] = xdot[a]
                if i == 0:
                    for a in range(n_l):
                        forces_start[a] = work[n_q + a]
                elif i == n_stages - 1:
                    for a in range(n_l):
                        forces_end[a] = work[n_q + a]
            forces_known = True
            if fresh:
                for a in range(n_x):
                    Kf[s, a] = K[0, a]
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
                # -- the accepted step (replays.accurate.complete_step): dense output on the monitor
                # points, guard event, constraint crossings, grid points, then applied
                for a in range(n_x):
                    for c in range(4):
                        acc = 0.0
                        for j in range(n_stages):
                            acc += K[j, a] * dense_w[j, c]
                        Qd[a, c] = h * acc
                tol = root_tolerance / max(h, 1e-300)
                live = fail_code[s] == NO_FAILURE
                for q in range(m):
                    # (written out, not through the helpers: an inlined helper binding arrays
                    # costs their reference counting here, at every monitor point)
                    if q == 0:
                        for a in range(n_x):
                            y[a] = x0[a]
                    elif q == m - 1:
                        for a in range(n_x):
                            y[a] = x1[a]
                    else:
                        th = thetas[q]
                        th2 = th * th
                        for a in range(n_x):
                            y[a] = x0[a] + (Qd[a, 0] * th + Qd[a, 1] * th2 + Qd[a, 2] * (th2 * th)
                                            + Qd[a, 3] * (th2 * th2))
                    y[n_y - 1] = t0 + thetas[q] * h
                    if has_guard:
                        call_point(g_fn, y, cvals, 0)
                        V[0, q] = cvals[0]
                    if (live or track) and n_checks:
                        if n_l > 0:
                            if q == 0 or q == m - 1:
                                for a in range(n_l):
                                    y[n_y + a] = forces_start[a] if q == 0 else forces_end[a]
                            else:
                                contact_forces(fns, n_q, n_l, y, work)
                                for a in range(n_l):
                                    y[n_y + a] = work[n_q + a]
                        call_point(c_fn, y, cvals, 0)
                        for c in range(n_checks):
                            V[1 + c, q] = cvals[check_cols[c]]
                first_positive = m
                if has_guard:
                    for q in range(m):
                        if V[0, q] > 0.0:
                            first_positive = q
                            break
                start = 0 if armed[s] else first_positive
                # Which rows may cross or dip (_scan)?  A sampled crossing (v ≤ 0) or a dip
                # (v ≤ a neighbouring variation) needs min v ≤ max |Δv|; the common step has
                # min v > max |Δv| on every row and skips the scans (views of V handed to a
                # helper cost their reference counting at every step).
                for row in range(1 + n_checks):
                    suspect[row] = False
                    lo = start if row == 0 else 0
                    if (row == 0 and not has_guard) or (row > 0 and not live):
                        continue
                    smallest, widest = np.inf, 0.0
                    for q in range(lo, m):
                        smallest = min(smallest, V[row, q])
                        if q > lo:
                            widest = max(widest, abs(V[row, q] - V[row, q - 1]))
                    suspect[row] = not smallest > widest
                theta_end, event = 1.0, False
                if has_guard:
                    theta_g = np.inf
                    if start < m and suspect[0]:
                        first, dip = _scan(GUARD, V[0], start)
                        if first < m or dip:
                            theta_g = _first_crossing(fns, c_fn, g_fn, n_q, n_l, GUARD, 0,
                                                      V[0], thetas, start,
                                                      (x0, Qd, u, p, t0, h), bufs, tol, search)
                    event = np.isfinite(theta_g)
                    if event:
                        theta_end = theta_g
                    if first_positive < m:
                        armed[s] = True
                if live and n_checks:
                    any_hit = False
                    for c in range(n_checks):
                        th = np.inf
                        if suspect[1 + c]:
                            first, dip = _scan(CHECK, V[1 + c], 0)
                            if first < m or dip:
                                th = _first_crossing(fns, c_fn, g_fn, n_q, n_l, CHECK,
                                                     check_cols[c], V[1 + c], thetas, 0,
                                                     (x0, Qd, u, p, t0, h), bufs, tol, search)
                        # past the step, or at the guard's event: the switch itself
                        # (replays.events.after_switch)
                        at_switch = event and (theta_end - th) * h <= tie_tolerance
                        theta_c[c] = np.inf if th > theta_end or at_switch else th
                        any_hit = any_hit or np.isfinite(theta_c[c])
                    if any_hit:
                        earliest = np.inf
                        for c in range(n_checks):
                            earliest = min(earliest, t0 + theta_c[c] * h)
                        for c in range(n_checks):
                            if t0 + theta_c[c] * h <= earliest + tie_tolerance:
                                fail_code[s], fail_mode[s] = c, mode_index
                                fail_time[s] = t0 + theta_c[c] * h
                                fail_value[s] = _value(fns, c_fn, g_fn, n_q, n_l, CHECK,
                                                       check_cols[c], (x0, Qd, u, p, t0, h),
                                                       bufs, theta_c[c])
                                break
                if track and n_checks:
                    _track_margins(fns, c_fn, g_fn, n_q, n_l, V, thetas, theta_end, event,
                                   check_cols, (x0, Qd, u, p, t0, h), bufs, search[1], s,
                                   margins, tie_tolerance)
                t_stop = t0 + theta_end * h
                if record:
                    last = grid.size - 1
                    while next_out[s] <= last and grid[next_out[s]] <= t_stop + 1e-12:
                        j = next_out[s]
                        theta = min(max((grid[j] - t0) / h, 0.0), 1.0)
                        _dense_state(x0, Qd, theta, hist_x[j, s])
                        hist_mode[j, s] = mode_index
                        next_out[s] += 1
                # -- apply the step (replays.accurate.apply_step)
                if event:
                    _dense_state(x0, Qd, theta_end, X[s])
                    Tt[s] = t_stop
                    status[s] = SWITCHED
                else:
                    for a in range(n_x):
                        X[s, a] = x1[a]
                        Kf[s, a] = K[n_stages - 1, a]
                    for a in range(n_l):
                        forces_start[a] = forces_end[a]
                    Tt[s] = t_stop
                    if t0 + h >= piece_end[s] - 1e-12 * max(1.0, abs(t0)):
                        t = piece_end[s]
                        Tt[s] = t
                        if not closed or t < T_next - 1e-12 or last_mode:
                            _applied_input(plan_arrays, closed, N, S, T_i, dt, t, X[s], u)
                            for a in range(n_u):
                                y[n_x + a] = u[a]
                        piece_end[s] = _next_break(closed, N, S, T_i, dt, t_end, t)
                        k_valid[s] = False
                    finite = True
                    for a in range(n_x):
                        finite = finite and np.isfinite(X[s, a])
                    if not finite:
                        _fail_numerical(outcome, s, Tt[s], mode_index)
                        status[s] = STOPPED
                    elif Tt[s] >= t_end:
                        status[s] = STOPPED
            if (steps[s] >= max_steps or not np.isfinite(H[s])
                    or (tiny and not np.isfinite(norm))):
                if status[s] == SWITCHED:
                    over[s] = True          # recorded in the next mode, after the reset
                else:
                    _fail_numerical(outcome, s, Tt[s], mode_index)
                    status[s] = STOPPED
            if status[s] == RUNNING and fail_code[s] != NO_FAILURE and not follow[s]:
                status[s] = STOPPED
