"""The accurate replay's NumPy loop (the reference of the compiled loop): error-controlled
DOPRI5 per sample, guard and checked constraints monitored on the dense output of every
accepted step (see :mod:`sqp_robust.replays.engine` for the rules)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.replays import dopri5
from sqp_robust.replays.events import (
    ROOT_TOLERANCE,
    TIE_TOLERANCE,
    after_switch,
    first_crossing,
)
from sqp_robust.replays.margins import track_margins
from sqp_robust.replays.ops import check_impact, entry_input, guard_armed
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.outcome import NUMERICAL_FAILURE, History, Outcome
from sqp_robust.replays.plan import ReplayPlan


@dataclass
class AccurateState(Outcome):
    """Mutable per-sample state of an accurate replay in progress (internal)."""

    x: np.ndarray = None          # (B, n_x)
    t: np.ndarray = None          # (B,)
    mode: np.ndarray = None       # (B,) index into the planned sequence
    p: np.ndarray = None          # (B, n_p)
    u: np.ndarray = None          # (B, n_u) input of the current mode over the current piece
    h: np.ndarray = None          # (B,) proposed step length
    k_first: np.ndarray = None    # (B, n_x) field at (x, t) with u (FSAL), where valid
    k_valid: np.ndarray = None    # (B,)
    armed: np.ndarray = None      # (B,)
    piece_end: np.ndarray = None  # (B,) next input breakpoint of the current mode
    running: np.ndarray = None    # (B,)
    steps: np.ndarray = None      # (B,) attempted steps
    next_out: np.ndarray = None   # (B,) next grid point to record
    margin_value: Optional[np.ndarray] = None   # (B, C) running minimum of each check, or None
    margin_time: Optional[np.ndarray] = None    # (B, C) its time


def enter_mode(ops, plan: ReplayPlan, st: AccurateState, s, i: int) -> None:
    """Samples s (at st.x, st.t) enter planned mode i: input, breakpoint, guard arming."""
    x, p, t = st.x[s], st.p[s], st.t[s]
    st.mode[s] = i
    st.u[s] = entry_input(ops, plan, i, x, p, t)
    st.piece_end[s] = plan.next_break(i, t)
    st.armed[s] = guard_armed(ops[i], x, st.u[s], p, t)
    st.k_valid[s] = False


def switch_mode(ops, plan: ReplayPlan, st: AccurateState, s, i: int) -> None:
    """Samples s, at their guard event (st.x, st.t) in planned mode i, switch to mode i+1:
    x⁺ = T(x⁻, u⁻, p, t), the switch time recorded, the new mode entered."""
    check_impact(ops[i], st, s, i, st.x[s], st.u[s], st.p[s], st.t[s])
    st.x[s] = ops[i].reset(st.x[s], st.u[s], st.p[s], st.t[s])
    st.switch_times[s, i] = st.t[s]
    enter_mode(ops, plan, st, s, i + 1)


def new_piece(ops, plan: ReplayPlan, st: AccurateState, s, i: int) -> None:
    """Samples s of mode i at an input breakpoint: the next piece's input (closed loop: the law
    at this sub-step point, unless past the mode's planned end, where it is held)."""
    t = st.t[s]
    if plan.closed_loop:
        sampled = np.nonzero((t < plan.mode_starts[i + 1] - 1e-12) | (i == plan.n_modes - 1))[0]
        st.u[s[sampled]] = plan.applied_inputs(i, t[sampled], st.x[s[sampled]])
    else:
        st.u[s] = plan.applied_inputs(i, t, st.x[s])
    st.piece_end[s] = plan.next_break(i, t)
    st.k_valid[s] = False


def replay_accurate(ops, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                    hist: Optional[History], progress, follow, margins=None) -> AccurateState:
    """The accurate replay (module docstring): one DOPRI5 attempt per running sample per pass."""
    M = plan.n_modes
    t0, t_end = plan.replay_start, plan.replay_end
    span = max(t_end - t0, 1e-300)
    st = start_accurate(ops, plan, P, X0, hist, margins)
    while True:
        idx = np.nonzero(st.running)[0]
        if not idx.size:
            break
        h = np.minimum(st.h[idx], st.piece_end[idx] - st.t[idx])
        groups = [(i, np.nonzero(st.mode[idx] == i)[0]) for i in range(M)]
        for i, pos in groups:         # grouped before any sample switches in this pass
            if pos.size:
                attempt_step(ops, plan, st, i, idx[pos], h[pos], options, hist, follow)
        if progress is not None:
            progress(float(np.mean(np.where(st.running, (st.t - t0) / span, 1.0))))
    return st


def start_accurate(ops, plan: ReplayPlan, P, X0, hist: Optional[History], margins=None
                   ) -> AccurateState:
    """Every sample at the start of the replay (the horizon, or the window), entering planned mode 0 (``margins``: the
    number of checks whose running minima are tracked, or None)."""
    B, M, n_x = len(P), plan.n_modes, X0.shape[1]
    t0, t_end = plan.replay_start, plan.replay_end
    span = max(t_end - t0, 1e-300)
    st = AccurateState(**Outcome.empty(B, M), x=np.array(X0, dtype=float, order="C"),
                    t=np.full(B, t0), mode=np.zeros(B, dtype=np.int64),
                    p=np.ascontiguousarray(P, dtype=float), u=np.zeros((B, ops[0].model.n_u)),
                    h=np.full(B, min(1e-3, span) * 1e-2), k_first=np.zeros((B, n_x)),
                    k_valid=np.zeros(B, dtype=bool), armed=np.zeros(B, dtype=bool),
                    piece_end=np.zeros(B), running=np.ones(B, dtype=bool),
                    steps=np.zeros(B, dtype=np.int64), next_out=np.ones(B, dtype=np.int64))
    if margins is not None:
        st.margin_value = np.full((B, margins), np.inf)
        st.margin_time = np.full((B, margins), np.nan)
    enter_mode(ops, plan, st, np.arange(B), 0)
    if hist is not None:
        hist.x[0], hist.mode[0] = st.x, 0
    return st


def attempt_step(ops, plan, st: AccurateState, i: int, s, h, options, hist, follow) -> None:
    """One DOPRI5 attempt for samples s of mode i; accepted steps are monitored and applied."""
    op, x, u, p, t = ops[i], st.x[s], st.u[s], st.p[s], st.t[s]
    k0 = np.where(st.k_valid[s][:, None], st.k_first[s], 0.0)
    fresh = np.nonzero(~st.k_valid[s])[0]
    if fresh.size:
        k0[fresh] = op.field(x[fresh], u[fresh], p[fresh], t[fresh])
    x_new, error, K = op.dopri5_step(x, u, p, t, h, k0)
    norm = dopri5.error_norm(error, x, x_new, options.rtol, options.atol)
    tiny = h <= 1e-14 * np.maximum(1.0, np.abs(t))
    ok = (norm <= 1.0) | tiny
    clipped = h < st.h[s]
    proposal = h * dopri5.step_factor(norm, ok)
    st.h[s] = np.where(ok & clipped, np.maximum(st.h[s], proposal), proposal)
    st.k_first[s], st.k_valid[s] = k0, True
    st.steps[s] += 1
    done = np.nonzero(ok)[0]
    if done.size:
        complete_step(ops, plan, st, i, s[done], x[done], x_new[done], K[done], h[done], hist,
                  options.monitor_points)
    over = s[(st.steps[s] >= options.max_steps) | ~np.isfinite(st.h[s])
             | (tiny & ~np.isfinite(norm))]
    st.fail(over, NUMERICAL_FAILURE, st.t[over], st.mode[over])
    st.running[over] = False
    stopped = s[~st.alive[s] & ~follow[s]]
    st.running[stopped] = False


def complete_step(ops, plan: ReplayPlan, st: AccurateState, i: int, s, x0, x1, K, h, hist,
              monitor_points: int) -> None:
    """Samples s of mode i took an accepted step (x0 → x1 over h): monitor it, then apply it
    (up to the guard's event, where the reset is applied), record grid points, move on."""
    op, u, p, t0 = ops[i], st.u[s], st.p[s], st.t[s]
    n, thetas = len(s), np.linspace(0.0, 1.0, monitor_points + 1)
    Q = dopri5.dense_coefficients(K, h)
    X = dopri5.dense_grid(x0, Q, thetas)
    X[:, 0], X[:, -1] = x0, x1
    T = t0[:, None] + thetas[None] * h[:, None]
    tol = ROOT_TOLERANCE / np.maximum(h, 1e-300)

    def state_at(rows, theta):
        return dopri5.dense_state(x0[rows], Q[rows], theta)

    theta_end, event = np.ones(n), np.zeros(n, dtype=bool)
    if op.transition is not None:
        g = op.guard(X, u[:, None], p[:, None], T)
        positive = g > 0
        start = np.where(st.armed[s], 0, np.where(positive.any(axis=1),
                                                  np.argmax(positive, axis=1), thetas.size))

        def guard_at(rows, theta):
            return op.guard(state_at(rows, theta), u[rows], p[rows], t0[rows] + theta * h[rows])

        theta_g = first_crossing(g, thetas, start, lambda v: v <= 0, guard_at, tol)
        event = np.isfinite(theta_g)
        theta_end = np.where(event, theta_g, 1.0)
        st.armed[s] |= positive.any(axis=1)
    live = np.nonzero(st.alive[s])[0]
    if op.check_index.size and live.size:
        monitor_checks(op, st, i, s, live, X, T, thetas, state_at, theta_end, event, h, tol)
    if st.margin_value is not None and op.check_index.size:
        track_margins(op, st, s, X, T, thetas, state_at, theta_end, event, h)
    if hist is not None:
        record_points(st, hist, i, s, x0, Q, t0, h, t0 + theta_end * h, hist.grid)
    apply_step(ops, plan, st, i, s, x1, K, h, state_at, theta_end, event)


def apply_step(ops, plan, st: AccurateState, i: int, s, x1, K, h, state_at, theta_end, event):
    """Move samples s to the end of their accepted step (or its guard event)."""
    t0 = st.t[s]
    ev = np.nonzero(event)[0]
    x_end = x1.copy()
    if ev.size:
        x_end[ev] = state_at(ev, theta_end[ev])
    t_end = t0 + theta_end * h
    at_break = ~event & (t0 + h >= st.piece_end[s] - 1e-12 * np.maximum(1.0, np.abs(t0)))
    t_end[at_break] = st.piece_end[s[at_break]]
    st.x[s], st.t[s] = x_end, t_end
    st.k_first[s], st.k_valid[s] = K[:, 6], ~event
    if ev.size:
        switch_mode(ops, plan, st, s[ev], i)
    br = s[at_break]
    if br.size:
        new_piece(ops, plan, st, br, i)
    bad = s[~np.isfinite(st.x[s]).all(axis=1)]
    st.fail(bad, NUMERICAL_FAILURE, st.t[bad], st.mode[bad])
    st.running[bad] = False
    st.running[s[st.t[s] >= plan.replay_end]] = False


def monitor_checks(op, st: AccurateState, i: int, s, live, X, T, thetas, state_at, theta_end,
                   event, h, tol) -> None:
    """First crossing of any checked constraint over [0, θ_end] of the step, for live rows;
    on a step that ends at the guard's event, a crossing within ``TIE_TOLERANCE`` of it is the
    switch, not a failure (:func:`sqp_robust.replays.events.after_switch`)."""
    u, p, t0 = st.u[s], st.p[s], st.t[s]
    C = op.checks(X[live], u[live][:, None], p[live][:, None], T[live])     # (L, m, n_c)
    L, n_c = len(live), C.shape[-1]
    values = np.swapaxes(C, 1, 2).reshape(L * n_c, -1)
    row_s, row_c = np.repeat(live, n_c), np.tile(np.arange(n_c), L)

    def check_at(rows, theta):
        r = row_s[rows]
        c = op.checks(state_at(r, theta), u[r], p[r], t0[r] + theta * h[r])
        return c[np.arange(len(rows)), row_c[rows]]

    theta = first_crossing(values, thetas, np.zeros(L * n_c, dtype=int), lambda v: v < 0,
                            check_at, tol[row_s]).reshape(L, n_c)
    theta[after_switch(theta, theta_end[live][:, None], event[live][:, None],
                       h[live][:, None])] = np.inf
    hit = np.nonzero(np.isfinite(theta).any(axis=1))[0]
    if not hit.size:
        return
    times = t0[live][:, None] + theta * h[live][:, None]
    first = np.argmax(times[hit] <= times[hit].min(axis=1, keepdims=True) + TIE_TOLERANCE, axis=1)
    value = check_at(hit * n_c + first, theta[hit, first])
    st.fail(s[live[hit]], op.check_labels[first], times[hit, first], i, op.check_names[first],
            value)


def record_points(st: AccurateState, hist: History, i: int, s, x0, Q, t0, h, t_stop, grid):
    """Dense-output states at the plan's grid points in (t0, t_stop] of samples s (mode i)."""
    rows = np.arange(len(s))
    last = len(grid) - 1
    while rows.size:
        j = st.next_out[s[rows]]
        rows = rows[(j <= last) & (grid[np.minimum(j, last)] <= t_stop[rows] + 1e-12)]
        if not rows.size:
            return
        j = st.next_out[s[rows]]
        theta = np.clip((grid[j] - t0[rows]) / h[rows], 0.0, 1.0)
        hist.x[j, s[rows]] = dopri5.dense_state(x0[rows], Q[rows], theta)
        hist.mode[j, s[rows]] = i
        st.next_out[s[rows]] += 1
