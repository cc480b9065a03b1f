"""The accurate replay's event-driven step loop, compiled (numba): one sample at a time.

:func:`replay_mode` runs every sample of one planned mode from where it stands to the guard's
event, the end of the horizon or its failure, with the arithmetic and rules of the batched
NumPy loop in :mod:`sqp_robust.replays.accurate`: one DOPRI5 attempt and its error control
(:func:`_attempt_step`, :func:`_next_length`; ``attempt_step``); on an accepted step the
quartic dense output on ``monitor_points`` + 1 points, the guard's located first crossing
after the arming rule and every checked constraint's, dips included, with the tie rule, and
the running minima of the checked constraints (a guard fired at once by an input jump: the
switch, its constraints' values < 0 there counted 0) (:func:`_accepted_events` — :func:`_monitor`,
:func:`_guard_event`, :func:`_check_crossings`, the searches in :mod:`._numba_events`;
``complete_step``, ``monitor_checks``, ``track_margins``), the grid points recorded
(:func:`_record_points`; ``record_points``), the step applied and the input pieces of open- and
closed-loop plans (:func:`_apply_step`; ``apply_step``, ``new_piece``); the step budget
(:func:`_end_attempt`).  A sample never returns to an earlier planned mode, so the modes can
run one after the other; the reset map and the entry into the next mode stay with the Python
driver (:func:`sqp_robust.replays.compiled_loop.replay_accurate_compiled`), which also names
the arguments (``ModeSettings``, ``SampleState``, …).

Performance.  The step helpers are inlined (``inline="always"``) and work on *borrowed*
arrays (:func:`sqp_robust.model._numba_point.borrowed`, taken once per mode in
:func:`_replay_rows`): numba reference counts an array wherever a variable binds it, two
atomic operations per array at every call of an inlined helper whose body is too large for its
pruning; a borrowed array's compile to nothing.  Only a step with something to locate calls
:func:`._numba_events._first_crossing`.

Correctness.  An inlined helper writes only into arrays it receives as arguments (or their
items and named fields), never into one it unpacked from a tuple (``a, b = pack``): numba's
dead-code elimination of an inlined function drops a write into an array that is neither live
afterwards nor known to alias an argument (an inlined ``_fail_numerical`` once lost its
writes; the step-budget test in tests/model/test_kernels.py saw it).  Every loop is bounded by a
local counter (the step budget, the size of the recorded grid), not only by a written status:
a numba whose dead-code elimination dropped a write into a borrowed array (the alias rule of
:func:`~sqp_robust.model._numba_point.borrowed` is a numba-internal hook) gives numbers the
sample-for-sample tests against the NumPy loop reject, never a replay that does not end.

Importing this module needs numba.  The NumPy loop stays the reference the tests compare with.
"""

from __future__ import annotations

import numba
import numpy as np

from sqp_robust.model._numba_point import borrowed, call_point, contact_forces, kkt_work, rates
from sqp_robust.replays._numba_events import (CHECK, GUARD, _dense_state, _first_crossing,
                                              _scan, _track_margins, _value)

NO_FAILURE, NUMERICAL = -1, -2          # fail_code: else the position of the failing check
RUNNING, SWITCHED, STOPPED = 0, 1, 2    # status after replay_mode

_JIT = dict(cache=True, error_model="numpy")
_STEP = dict(inline="always", **_JIT)   # the step helpers (module docstring)


@numba.njit(**_STEP)
def _stages(fns, n_q, n_l, nodes, A, first, t0, h, x0, K, y, acc_x, xdot, work, forces_start,
            forces_end):
    """The stages ``first``… of one DOPRI5 attempt from (x0, t0) over h into K (dopri5.step
    on the 7-stage tableau; stage 0 is the previous step's last where it is valid, FSAL), the
    contact forces at the first and the last stage into forces_start and forces_end."""
    n_x, n_stages = x0.size, nodes.size
    n_y = y.size - n_l
    for i in range(first, n_stages):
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


@numba.njit(**_STEP)
def _error_norm(weights, err_w, K, h, x0, x1, rtol, atol):
    """x1 = x0 + h Σ_j b_j k_j and the RMS norm of the error estimate h Σ_j e_j k_j scaled by
    atol + rtol max(|x0|, |x1|) (replays.accurate.attempt_step)."""
    n_x, n_stages = x0.size, K.shape[0]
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
    return np.sqrt(norm / n_x)


@numba.njit(**_STEP)
def _attempt_step(fns, settings, tableau, Kf, X, s, fresh, t0, h, x0, x1, K, y, acc_x, xdot,
                  work, forces_start, forces_end):
    """One DOPRI5 attempt of sample s over h (replays.accurate.attempt_step): x0 = X[s], the
    stages — stage 0 from the previous step (FSAL, Kf[s]) unless ``fresh`` — x1, and the
    error norm returned."""
    for a in range(x0.size):
        x0[a] = X[s, a]
    if not fresh:
        for a in range(x0.size):
            K[0, a] = Kf[s, a]
    _stages(fns, settings.n_q, settings.n_l, tableau.nodes, tableau.A, 0 if fresh else 1, t0, h,
            x0, K, y, acc_x, xdot, work, forces_start, forces_end)
    if fresh:
        for a in range(x0.size):
            Kf[s, a] = K[0, a]
    return _error_norm(tableau.weights, tableau.error_weights, K, h, x0, x1, settings.rtol,
                       settings.atol)


@numba.njit(**_STEP)
def _next_length(h, proposed, norm, ok):
    """The next proposed step length after an attempt of length h (replays.accurate's rule:
    0.9 ‖e‖^(−1/5) within [0.2, 5] — at most 1 after a rejection — and an accepted step cut
    short by a breakpoint does not shrink the proposal)."""
    factor = 0.9 * norm ** (-1.0 / 5.0)
    if np.isnan(factor):
        factor = 0.2
    factor = min(max(factor, 0.2), 5.0 if ok else 1.0)
    length = h * factor
    return max(proposed, length) if (ok and h < proposed) else length


@numba.njit(**_STEP)
def _dense_coefficients(K, dense_w, h, Qd):
    """Qd = h Kᵀ P: the quartic dense output's coefficients (dopri5.dense_coefficients)."""
    for a in range(Qd.shape[0]):
        for c in range(4):
            acc = 0.0
            for j in range(K.shape[0]):
                acc += K[j, a] * dense_w[j, c]
            Qd[a, c] = h * acc


@numba.njit(**_STEP)
def _monitor(fns, c_fn, g_fn, settings, checked, check_cols, thetas, t0, h, x0, x1, Qd, y,
             cvals, work, forces_start, forces_end, V):
    """The watched guard (row 0 of V) and, where ``checked``, each checked constraint (rows
    1…) on the dense output at the monitor points (replays.accurate.monitor_checks).  The
    contact forces at the step's ends are its first and last stage's."""
    n_q, n_l = settings.n_q, settings.n_l
    n_x, n_checks, m = x0.size, check_cols.size, V.shape[1]
    n_y = y.size - n_l
    for q in range(m):
        if q == 0:
            for a in range(n_x):
                y[a] = x0[a]
        elif q == m - 1:
            for a in range(n_x):
                y[a] = x1[a]
        else:
            _dense_state(x0, Qd, thetas[q], y)
        y[n_y - 1] = t0 + thetas[q] * h
        if settings.has_guard:
            call_point(g_fn, y, cvals, 0)
            V[0, q] = cvals[0]
        if checked and n_checks:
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


@numba.njit(**_STEP)
def _suspect(V, row, lo):
    """Can row V[row] cross or dip from sample lo on (:func:`._numba_events._scan`)?  A
    sampled crossing (v ≤ 0) or a dip (v ≤ a neighbouring variation) needs min v ≤ max |Δv|;
    the common step has min v > max |Δv| on every row and skips the scans."""
    smallest, widest = np.inf, 0.0
    for q in range(lo, V.shape[1]):
        smallest = min(smallest, V[row, q])
        if q > lo:
            widest = max(widest, abs(V[row, q] - V[row, q - 1]))
    return not smallest > widest


@numba.njit(**_STEP)
def _guard_event(fns, c_fn, g_fn, settings, armed, s, V, thetas, dense, bufs, tol):
    """(θ_end, event): the step fraction of the guard's first crossing once armed — a sample
    enters armed or arms at the first monitor point where the guard is positive, and crossings
    count from there — else (1, False) (replays.accurate.complete_step).  ``dense`` = (x0, Qd,
    u, p, t0, h), the step's dense output; ``bufs`` = (x, y, constraint values, KKT work);
    ``tol`` the root tolerance as a step fraction."""
    if not settings.has_guard:
        return 1.0, False
    m = V.shape[1]
    first_positive = m
    for q in range(m):
        if V[0, q] > 0.0:
            first_positive = q
            break
    start = 0 if armed[s] else first_positive
    theta_g = np.inf
    if start < m and _suspect(V, 0, start):
        first, dip = _scan(GUARD, V[0], start)
        if first < m or dip:
            theta_g = _first_crossing(fns, c_fn, g_fn, settings.n_q, settings.n_l, GUARD, 0,
                                      V[0], thetas, start, dense, bufs, tol,
                                      (settings.root_iterations, settings.golden_iterations))
    if first_positive < m:
        armed[s] = True
    if np.isfinite(theta_g):
        return theta_g, True
    return 1.0, False


@numba.njit(**_STEP)
def _check_crossings(fns, c_fn, g_fn, settings, check_cols, V, thetas, theta_c, theta_end,
                     event, fail_code, fail_time, fail_value, fail_mode, s, dense, bufs, tol):
    """The checked constraints' first crossings up to θ_end (dips refined), none at the guard's
    event itself (replays.events.after_switch); the earliest fails the sample, the first in
    check order among those within the tie tolerance of it."""
    m, n_checks = V.shape[1], check_cols.size
    t0, h = dense[4], dense[5]
    any_hit = False
    for c in range(n_checks):
        th = np.inf
        if _suspect(V, 1 + c, 0):
            first, dip = _scan(CHECK, V[1 + c], 0)
            if first < m or dip:
                th = _first_crossing(fns, c_fn, g_fn, settings.n_q, settings.n_l, CHECK,
                                     check_cols[c], V[1 + c], thetas, 0, dense, bufs, tol,
                                     (settings.root_iterations, settings.golden_iterations))
        at_switch = event and (theta_end - th) * h <= settings.tie_tolerance
        theta_c[c] = np.inf if th > theta_end or at_switch else th
        any_hit = any_hit or np.isfinite(theta_c[c])
    if not any_hit:
        return
    earliest = np.inf
    for c in range(n_checks):
        earliest = min(earliest, t0 + theta_c[c] * h)
    for c in range(n_checks):
        if t0 + theta_c[c] * h <= earliest + settings.tie_tolerance:
            fail_code[s], fail_mode[s] = c, settings.mode_index
            fail_time[s] = t0 + theta_c[c] * h
            fail_value[s] = _value(fns, c_fn, g_fn, settings.n_q, settings.n_l, CHECK,
                                   check_cols[c], dense, bufs, theta_c[c])
            return


@numba.njit(**_STEP)
def _accepted_events(fns, c_fn, g_fn, settings, tableau, check_cols, armed, outcome, margins,
                     s, t0, h, K, x0, x1, Qd, u, p, xs, y, cvals, work, forces_start,
                     forces_end, V, theta_c):
    """The accepted step's events (replays.accurate.complete_step): its dense output, the
    guard and the checked constraints at the monitor points, the guard's event, the
    constraints' first crossings before it (while the sample has not failed) and their running
    minima (when tracked).  Returns (θ_end, event)."""
    thetas = tableau.thetas
    _dense_coefficients(K, tableau.dense, h, Qd)
    live = outcome.code[s] == NO_FAILURE
    _monitor(fns, c_fn, g_fn, settings, live or settings.track, check_cols, thetas, t0, h, x0,
             x1, Qd, y, cvals, work, forces_start, forces_end, V)
    dense, bufs = (x0, Qd, u, p, t0, h), (xs, y, cvals, work)
    tol = settings.root_tolerance / max(h, 1e-300)
    theta_end, event = _guard_event(fns, c_fn, g_fn, settings, armed, s, V, thetas, dense, bufs,
                                    tol)
    if live and check_cols.size:
        _check_crossings(fns, c_fn, g_fn, settings, check_cols, V, thetas, theta_c, theta_end,
                         event, outcome.code, outcome.time, outcome.value, outcome.mode, s,
                         dense, bufs, tol)
    if settings.track and check_cols.size:
        _track_margins(fns, c_fn, g_fn, settings.n_q, settings.n_l, V, thetas, theta_end, event,
                       check_cols, dense, bufs, settings.golden_iterations, s, margins,
                       settings.tie_tolerance)
    return theta_end, event


@numba.njit(**_STEP)
def _record_points(history, next_out, s, t_stop, x0, Qd, t0, h, mode_index):
    """The grid points up to t_stop, on the step's dense output (replays.accurate.
    record_points)."""
    last = history.grid.size - 1
    for j in range(next_out[s], last + 1):      # a bounded loop (module docstring)
        if history.grid[j] > t_stop + 1e-12:
            break
        theta = min(max((history.grid[j] - t0) / h, 0.0), 1.0)
        _dense_state(x0, Qd, theta, history.x[j, s])
        history.mode[j, s] = mode_index
        next_out[s] = j + 1


@numba.njit(**_STEP)
def _applied_input(settings, plan, t, x, u):
    """u ← the input of the mode at t for state x (ReplayPlan.applied_inputs, one sample)."""
    N, S = settings.intervals, settings.substeps
    raw = np.floor((t - settings.start) / (settings.dt / S) + 1e-9)
    step = int(min(max(raw, 0.0), N * S - 1))
    k, sub = step // S, step % S
    for a in range(u.size):
        u[a] = plan.inputs[k, a]
    if settings.closed_loop:
        ref_sub = S if raw >= N * S else sub
        for a in range(u.size):
            acc = 0.0
            for c in range(x.size):
                acc += plan.gains[k, sub, a, c] * (plan.reference[k, ref_sub, c] - x[c])
            u[a] += acc


@numba.njit(**_STEP)
def _next_break(settings, t):
    """The next input breakpoint after t (ReplayPlan.next_break, one sample)."""
    closed, N, S, T, dt = (settings.closed_loop, settings.intervals, settings.substeps,
                           settings.start, settings.dt)
    end = settings.horizon_end
    length, count = (dt / S, N * S) if closed else (dt, N)
    k = max(np.floor((t - T) / length + 1e-9) + 1, 1.0)
    return min(T + k * length, end) if k < count else end


@numba.njit(**_STEP)
def _apply_step(settings, plan, X, T, Kf, piece_end, k_valid, s, t0, h, t_stop, x1, K, u, y,
                forces_start, forces_end):
    """The whole accepted step applied (replays.accurate.apply_step, no event), then, at an
    input breakpoint, the next piece's input (closed loop: the law at this sub-step point,
    unless past the mode's planned end, where it is held; replays.accurate.new_piece) into u
    and y.  Returns whether the new state is finite."""
    last = K.shape[0] - 1
    for a in range(x1.size):
        X[s, a] = x1[a]
        Kf[s, a] = K[last, a]
    for a in range(forces_end.size):
        forces_start[a] = forces_end[a]
    T[s] = t_stop
    if t0 + h >= piece_end[s] - 1e-12 * max(1.0, abs(t0)):
        t = piece_end[s]
        T[s] = t
        if not settings.closed_loop or t < settings.end - 1e-12 or settings.last_mode:
            _applied_input(settings, plan, t, X[s], u)
            for a in range(u.size):
                y[x1.size + a] = u[a]
        piece_end[s] = _next_break(settings, t)
        k_valid[s] = False
    finite = True
    for a in range(x1.size):
        finite = finite and np.isfinite(X[s, a])
    return finite


@numba.njit(**_JIT)
def _fail_numerical(outcome, s, t, mode_index):
    """Sample s fails ``numerical`` at t unless it has failed before (rare: not inlined)."""
    fail_code, fail_time, fail_value, fail_mode = outcome
    if fail_code[s] == NO_FAILURE:
        fail_code[s], fail_time[s], fail_mode[s], fail_value[s] = NUMERICAL, t, mode_index, np.nan


@numba.njit(**_STEP)
def _end_attempt(settings, s, tiny, norm, state, outcome):
    """After an attempt: the step budget spent, a non-finite step length, or a non-finite
    error on a step that cannot shrink fails the sample ``numerical`` (a switching step's in
    the next mode, after the reset: ``over``); a failed sample not followed stops."""
    status = state.status
    if (state.steps[s] >= settings.max_steps or not np.isfinite(state.h[s])
            or (tiny and not np.isfinite(norm))):
        if status[s] == SWITCHED:
            state.over[s] = True        # recorded in the next mode, after the reset
        else:
            _fail_numerical(outcome, s, state.t[s], settings.mode_index)
            status[s] = STOPPED
    if status[s] == RUNNING and outcome.code[s] != NO_FAILURE and not state.follow[s]:
        status[s] = STOPPED


@numba.njit(**_JIT)
def _replay_rows(fns, c_fn, g_fn, settings, plan_inputs, tableau_arrays, check_cols, rows,
                 sample_state, failures, recording, minima, buffers):
    """:func:`replay_mode`'s loop over its samples and their steps, on borrowed arrays (the
    step helpers bind them without reference counts; ``buffers`` are replay_mode's)."""
    state = borrowed(sample_state)      # one per line: each the alias of its argument
    outcome = borrowed(failures)
    history = borrowed(recording)
    plan = borrowed(plan_inputs)
    tableau = borrowed(tableau_arrays)
    margins = borrowed(minima)
    K, Qd, V, y, x0, x1, xs, xdot, acc_x, cvals, theta_c, forces_start, forces_end, work = (
        borrowed(buffers))
    checks = borrowed(check_cols)
    X, T, H, Kf, k_valid, piece_end = (state.x, state.t, state.h, state.k_first, state.k_valid,
                                       state.piece_end)
    n_x, n_u, n_p, n_l = X.shape[1], state.u.shape[1], state.p.shape[1], settings.n_l
    for r in range(rows.size):
        s = rows[r]
        u, p = state.u[s], state.p[s]
        forces_known = False
        for a in range(n_u):
            y[n_x + a] = u[a]
        for a in range(n_p):
            y[n_x + n_u + a] = p[a]
        for _attempt in range(settings.max_steps + 1):    # bounded (module docstring)
            if state.status[s] != RUNNING:
                break
            t0 = T[s]
            h = min(H[s], piece_end[s] - t0)
            fresh = not k_valid[s] or (n_l > 0 and not forces_known)
            norm = _attempt_step(fns, settings, tableau, Kf, X, s, fresh, t0, h, x0, x1, K, y,
                                 acc_x, xdot, work, forces_start, forces_end)
            forces_known = True
            tiny = h <= 1e-14 * max(1.0, abs(t0))
            ok = norm <= 1.0 or tiny
            H[s] = _next_length(h, H[s], norm, ok)
            k_valid[s] = True
            state.steps[s] += 1
            if ok:
                theta_end, event = _accepted_events(
                    fns, c_fn, g_fn, settings, tableau, checks, state.armed, outcome, margins,
                    s, t0, h, K, x0, x1, Qd, u, p, xs, y, cvals, work, forces_start, forces_end,
                    V, theta_c)
                t_stop = t0 + theta_end * h
                if settings.record:
                    _record_points(history, state.next_out, s, t_stop, x0, Qd, t0, h,
                                   settings.mode_index)
                if event:                       # (replays.accurate.apply_step)
                    _dense_state(x0, Qd, theta_end, X[s])
                    T[s], state.status[s] = t_stop, SWITCHED
                elif not _apply_step(settings, plan, X, T, Kf, piece_end, k_valid, s, t0, h,
                                     t_stop, x1, K, u, y, forces_start, forces_end):
                    _fail_numerical(outcome, s, T[s], settings.mode_index)
                    state.status[s] = STOPPED
                elif T[s] >= settings.horizon_end:
                    state.status[s] = STOPPED
            _end_attempt(settings, s, tiny, norm, state, outcome)


@numba.njit(**_JIT)
def replay_mode(fns, c_fn, g_fn, settings, plan, tableau, check_cols, rows, state, outcome,
                history, margins):
    """Run samples ``rows`` of one planned mode until their event, the horizon end or a stop.

    ``fns`` = the mode's field functions (``_numba_point.rates``), ``c_fn``/``g_fn`` the
    addresses of its constraints and of its watched guard's point functions; the named tuples
    of :mod:`sqp_robust.replays.compiled_loop`: ``settings`` (``ModeSettings``, the mode's
    scalars), ``plan`` (``PlanInputs``), ``tableau`` (``Tableau``), ``state``
    (``SampleState``), ``outcome`` (``Failures``), ``history`` (``Recording``), ``margins``
    (``Minima``: the running minimum of every checked constraint and its time, lowered on
    every accepted step when ``settings.track``, :func:`._numba_events._track_margins`);
    ``check_cols`` the checked constraints' columns.  On return ``status[s]`` is SWITCHED (x,
    t are the state just before the guard's event: the driver applies the reset), or STOPPED;
    ``over[s]`` says the step budget ran out on the switching step.
    """
    n_x, n_l, n_checks = state.x.shape[1], settings.n_l, check_cols.size
    # the step's buffers: stages K, dense output Qd, the sampled values of the watched guard
    # (row 0 of V) and of each checked constraint (rows 1…), the point y = (x, u, p, t) with
    # room for the contact forces λ, x0, x1, a dense state, ẋ, a stage's sum, the constraint
    # values, the checks' crossings, the contact forces at the step's ends (from its first
    # and last stage: the constraints there need no KKT solve of their own), the KKT work
    buffers = (np.empty((tableau.nodes.size, n_x)), np.empty((n_x, 4)),
               np.empty((1 + n_checks, settings.monitor_points + 1)),
               np.empty(n_x + state.u.shape[1] + state.p.shape[1] + 1 + n_l),
               np.empty(n_x), np.empty(n_x), np.empty(n_x), np.empty(n_x), np.empty(n_x),
               np.empty(max(settings.n_c, 1)), np.empty(max(n_checks, 1)), np.empty(n_l),
               np.empty(n_l), kkt_work(settings.n_q, n_l))
    _replay_rows(fns, c_fn, g_fn, settings, plan, tableau, check_cols, rows, state, outcome,
                 history, margins, buffers)
