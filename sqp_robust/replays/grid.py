"""The plan-grid replay (``integrator="plan"``, for diagnosis): RK4 on the plan's own sub-step
grid, crossings located from sign changes between step ends only — what the plan can see."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.replays.events import ROOT_TOLERANCE, TIE_TOLERANCE, bracket_root
from sqp_robust.replays.ops import ModeOps, check_impact, entry_input, guard_armed
from sqp_robust.replays.outcome import NUMERICAL_FAILURE, History, Outcome
from sqp_robust.replays.plan import ReplayPlan


@dataclass
class GridState(Outcome):
    """Mutable per-sample state of a plan-grid replay in progress (internal)."""

    x: np.ndarray = None        # (B, n_x)
    mode: np.ndarray = None     # (B,) index into the planned sequence
    p: np.ndarray = None        # (B, n_p)
    armed: np.ndarray = None    # (B,) the current mode's guard has been > 0 since entry
    U: np.ndarray = None        # (M, B, n_u) input each planned mode applies to each sample
    plan: "ReplayPlan" = None


def switch_on_grid(ops: Sequence[ModeOps], st: GridState, samples, i: int, x_minus, t):
    """Switch ``samples`` from planned mode i to i+1 at time(s) t: x⁺ = T(x⁻, u⁻, p, t).

    Closed loop, the new mode's input is sampled at once from x⁺; the new guard is armed if
    it is > 0 at x⁺.
    """
    if not samples.size:
        return
    check_impact(ops[i], st, samples, i, x_minus, st.U[i, samples], st.p[samples], t)
    st.x[samples] = ops[i].reset(x_minus, st.U[i, samples], st.p[samples], t)
    st.mode[samples] = i + 1
    st.switch_times[samples, i] = t
    if st.plan.closed_loop:
        st.U[i + 1, samples] = entry_input(ops, st.plan, i + 1, st.x[samples], st.p[samples], t)
    st.armed[samples] = guard_armed(ops[i + 1], st.x[samples], st.U[i + 1, samples], st.p[samples],
                               np.broadcast_to(t, samples.shape))


def check_instant(ops, st: GridState, idx, t) -> None:
    """Fail live samples whose current mode has a checked constraint < 0 at time t (n,)."""
    for i, op in enumerate(ops):
        pos = np.nonzero((st.mode[idx] == i) & st.alive[idx])[0]
        if not pos.size or not op.check_index.size:
            continue
        s = idx[pos]
        bad = op.checks(st.x[s], st.U[i, s], st.p[s], t[pos]) < 0
        hit = np.nonzero(bad.any(axis=1))[0]
        if not hit.size:
            continue
        col = np.argmax(bad[hit], axis=1)
        values = op.checks(st.x[s[hit]], st.U[i, s[hit]], st.p[s[hit]], t[pos][hit])
        st.fail(s[hit], op.check_labels[col], t[pos][hit], i, op.check_names[col],
                values[np.arange(hit.size), col])


def check_segment(op: ModeOps, st: GridState, u, s, x0, t0, H, theta_end, x_end):
    """Locate the first checked-constraint crossing in [t0, t0 + θ_end·H] of live samples s.

    Constraints were ≥ 0 at t0 (checked there); each constraint < 0 at the segment end is
    bracketed and its crossing located on the partial RK4 step; the earliest wins, with
    crossings within TIE_TOLERANCE going to the constraint listed first.
    """
    live = st.alive[s]
    if not op.check_index.size or not live.any():
        return
    c_end = op.checks(x_end, u, st.p[s], t0 + theta_end * H)
    rows, cols = np.nonzero((c_end < 0) & live[:, None])
    if not rows.size:
        return
    c_start = op.checks(x0[rows], u[rows], st.p[s[rows]], t0[rows])[np.arange(rows.size), cols]

    def phi(sel, theta):
        r = rows[sel]
        h = theta * H[r]
        x = op.flow(x0[r], u[r], st.p[s[r]], t0[r], h)
        return op.checks(x, u[r], st.p[s[r]], t0[r] + h)[np.arange(sel.size), cols[sel]]

    _, hi = bracket_root(phi, np.zeros(rows.size), theta_end[rows], c_start,
                          c_end[rows, cols], lambda f: f < 0, ROOT_TOLERANCE / H[rows])
    times = np.full(c_end.shape, np.inf)
    times[rows, cols] = t0[rows] + hi * H[rows]
    values = np.full(c_end.shape, np.nan)
    values[rows, cols] = phi(np.arange(rows.size), hi)
    hit = np.unique(rows)
    first = np.argmax(times[hit] <= times[hit].min(axis=1, keepdims=True) + TIE_TOLERANCE, axis=1)
    st.fail(s[hit], op.check_labels[first], times[hit, first], st.mode[s[hit]],
            op.check_names[first], values[hit, first])


def advance_on_grid(ops, st: GridState, idx, t0, H) -> None:
    """Advance samples idx from times t0 (n,) by H (n,) in their actual modes.

    At t0: switch samples whose watched guard is armed and already ≤ 0 (an input jump put it
    there), then check constraints.  Over the step: RK4 per mode group; an armed guard's
    crossing from above is located, the constraints are checked up to just before it, the
    reset applied, and the rest of the step advanced recursively in the new mode.
    """
    for i, op in enumerate(ops[:-1]):
        pos = np.nonzero(st.mode[idx] == i)[0]
        if pos.size:
            s = idx[pos]
            g = op.guard(st.x[s], st.U[i, s], st.p[s], t0[pos])
            now = np.nonzero((g <= 0) & st.armed[s])[0]
            switch_on_grid(ops, st, s[now], i, st.x[s[now]], t0[pos][now])
    check_instant(ops, st, idx, t0)
    rest = []
    groups = [(i, np.nonzero(st.mode[idx] == i)[0]) for i in range(len(ops))]
    for i, pos in groups:
        if not pos.size:
            continue
        op, s, ts, Hs = ops[i], idx[pos], t0[pos], H[pos]
        x_start, p, u = st.x[s], st.p[s], st.U[i, s]
        x_end = op.flow(x_start, u, p, ts, Hs)
        theta_end, x_check = np.ones(pos.size), x_end.copy()
        cross = np.zeros(0, dtype=int)
        if op.transition is not None:
            g_end = op.guard(x_end, u, p, ts + Hs)
            cross = np.nonzero((g_end <= 0) & st.armed[s])[0]
            st.armed[s] |= g_end > 0
        if cross.size:
            g_start = op.guard(x_start[cross], u[cross], p[cross], ts[cross])

            def phi(sel, theta):
                r = cross[sel]
                h = theta * Hs[r]
                return op.guard(op.flow(x_start[r], u[r], p[r], ts[r], h), u[r], p[r], ts[r] + h)

            lo, hi = bracket_root(phi, np.zeros(cross.size), np.ones(cross.size), g_start,
                                   g_end[cross], lambda f: f <= 0, ROOT_TOLERANCE / Hs[cross])
            theta_end[cross] = lo
            x_check[cross] = op.flow(x_start[cross], u[cross], p[cross], ts[cross], lo * Hs[cross])
        check_segment(op, st, u, s, x_start, ts, Hs, theta_end, x_check)
        st.x[s] = x_end
        if cross.size:
            h_switch = hi * Hs[cross]
            x_minus = op.flow(x_start[cross], u[cross], p[cross], ts[cross], h_switch)
            switch_on_grid(ops, st, s[cross], i, x_minus, ts[cross] + h_switch)
            rest.append((s[cross], ts[cross] + h_switch, Hs[cross] - h_switch))
    if rest:
        samples, times, lengths = (np.concatenate(a) for a in zip(*rest))
        advance_on_grid(ops, st, samples, times, lengths)


def replay_on_grid(ops, plan: ReplayPlan, P, X0, hist: Optional[History], progress
                    ) -> GridState:
    """The plan-grid replay: RK4 over the plan's sub-step grid (module docstring)."""
    B, M = len(P), plan.n_modes
    st = GridState(**Outcome.empty(B, M), x=X0, mode=np.zeros(B, dtype=int), p=P,
                      U=np.zeros((M, B, ops[0].model.n_u)), plan=plan)
    grid = plan.grid
    steps = len(grid) - 1
    everyone = np.arange(B)
    st.U[0] = entry_input(ops, plan, 0, st.x, P, grid[0])
    st.armed = guard_armed(ops[0], st.x, st.U[0], P, np.full(B, grid[0]))
    if hist is not None:
        hist.x[0], hist.mode[0] = st.x, st.mode
    for j in range(steps):
        if plan.closed_loop:
            # sample every mode's law on the grid; past a mode's planned end its last
            # applied input is held (PROBLEMS.md "Open-loop replay", per sample)
            ends = plan.mode_starts[1:]
            for i in range(M):
                if i == M - 1 or grid[j] < ends[i] - 1e-12:
                    st.U[i] = plan.applied_inputs(i, grid[j], st.x)
        else:
            st.U[:] = plan.inputs_at(0.5 * (grid[j] + grid[j + 1]))[:, None, :]
        advance_on_grid(ops, st, everyone, np.full(B, grid[j]), np.full(B, grid[j + 1] - grid[j]))
        bad = np.nonzero(~np.isfinite(st.x).all(axis=1))[0]
        st.fail(bad, NUMERICAL_FAILURE, grid[j + 1], st.mode[bad])
        if hist is not None:
            hist.x[j + 1], hist.mode[j + 1] = st.x, st.mode
        if progress is not None:
            progress((j + 1) / steps)
    return st
