"""The accurate replay with every sample's steps in compiled code (:mod:`._numba_replay`):
the planned modes one after the other, resets and mode entries here, in NumPy."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from sqp_robust.model import kernels as compiled_kernels
from sqp_robust.replays import dopri5
from sqp_robust.replays.accurate import AccurateState, start_accurate, switch_mode
from sqp_robust.replays.events import (
    GOLDEN_ITERATIONS,
    ROOT_ITERATIONS,
    ROOT_TOLERANCE,
    TIE_TOLERANCE,
)
from sqp_robust.replays.ops import ModeOps
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.outcome import NUMERICAL_FAILURE, History
from sqp_robust.replays.plan import ReplayPlan


def replay_kernel():
    """The compiled accurate replay (:mod:`sqp_robust.replays._numba_replay`), or None (numba missing,
    or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return _replay_module() if compiled_kernels.available() else None


@functools.lru_cache(maxsize=1)
def _replay_module():
    try:
        from sqp_robust.replays import _numba_replay as _numba_replay
    except ImportError:
        return None
    # compiled on its first call (no explicit signatures): say so now if that will take long
    replay_cache_was_cold()
    return _numba_replay


@functools.lru_cache(maxsize=1)
def replay_cache_was_cold() -> bool:
    """Whether numba's cache held no compiled replay loop when this process first needed it
    (said on stderr then: :func:`sqp_robust.model.kernels.notice_if_cold`)."""
    from sqp_robust.replays import _numba_replay as _numba_replay

    return compiled_kernels.notice_if_cold(Path(_numba_replay.__file__),
                                           "the Monte Carlo replay loop")


def compiled_replay_usable(ops: Sequence[ModeOps]) -> bool:
    """The compiled accurate replay can run: numba, and jitted field, checked constraints and
    guard functions for every planned mode (else the NumPy loop, the reference, runs)."""
    if replay_kernel() is None:
        return False
    return all(op.kernels is not None
               and (op.kernels.constraints_point is not None or not op.check_index.size)
               and (op.transition is None or op.guard_point is not None) for op in ops)


def replay_accurate_compiled(ops, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                             hist: Optional[History], progress, follow, margins=None
                             ) -> AccurateState:
    """The accurate replay with every sample's steps in compiled code (:mod:`sqp_robust.
    _numba_replay`, the rules of :func:`replay_accurate`): the planned modes one after the
    other, the reset and the entry into the next mode here."""
    nr = replay_kernel()
    B, M, n_x = len(P), plan.n_modes, X0.shape[1]
    st = start_accurate(ops, plan, P, X0, hist, margins)
    track = st.margin_value is not None
    minima = (st.margin_value, st.margin_time) if track else (np.zeros((1, 1)), np.zeros((1, 1)))
    status = np.where(st.running, nr.RUNNING, nr.STOPPED).astype(np.int64)
    over = np.zeros(B, dtype=bool)
    code, when = np.full(B, nr.NO_FAILURE, dtype=np.int64), np.full(B, np.nan)
    value, where_mode = np.full(B, np.nan), np.full(B, -1, dtype=np.int64)
    outcome = (code, when, value, where_mode)
    state = (st.x, st.t, st.p, st.u, st.h, st.k_first, st.k_valid, st.armed, st.piece_end,
             st.steps, st.next_out, np.ascontiguousarray(follow, dtype=bool), status, over)
    tableau = (dopri5.TABLEAU[0], np.ascontiguousarray(dopri5.TABLEAU[1]), dopri5.TABLEAU[2],
               dopri5.ERROR_WEIGHTS, np.ascontiguousarray(dopri5.DENSE),
               np.linspace(0.0, 1.0, options.monitor_points + 1))
    history = ((hist.grid, hist.x, hist.mode) if hist is not None else
               (np.zeros(1), np.zeros((1, 1, n_x)), np.zeros((1, 1), dtype=np.int64)))
    empty4, empty3 = np.zeros((0, 0, 0, 0)), np.zeros((0, 0, 0))
    starts, end = plan.mode_starts, plan.mode_starts[-1]

    def fail_numerical(samples, mode):
        new = samples[code[samples] == nr.NO_FAILURE]
        code[new], when[new], where_mode[new] = nr.NUMERICAL, st.t[new], mode
        status[samples] = nr.STOPPED

    for i, op in enumerate(ops):
        rows = np.nonzero((status == nr.RUNNING) & (st.mode == i))[0]
        if rows.size:
            k = op.kernels
            N, S = plan.intervals[i], plan.substeps
            dims = np.array([k.n_q, k.n_l, op.transition is not None, plan.closed_loop, N, S,
                             i == M - 1, options.monitor_points, options.max_steps,
                             hist is not None, i, ROOT_ITERATIONS, GOLDEN_ITERATIONS,
                             k.n_c, track], dtype=np.int64)
            reals = np.array([starts[i], starts[i + 1], plan.dts[i], end, options.rtol,
                              options.atol, ROOT_TOLERANCE, TIE_TOLERANCE])
            plan_arrays = ((np.ascontiguousarray(plan.inputs[i]),
                            np.ascontiguousarray(plan.gains[i]),
                            np.ascontiguousarray(plan.reference[i])) if plan.closed_loop else
                           (np.ascontiguousarray(plan.inputs[i]), empty4, empty3))
            unused = k.fns[0]                # a valid address where a mode has no such function
            nr.replay_mode(k.fns, unused if k.constraints_point is None else k.constraints_point,
                           unused if op.guard_point is None else int(op.guard_point.address),
                           dims, reals, plan_arrays, tableau,
                           np.ascontiguousarray(op.check_index, dtype=np.int64), rows, state,
                           outcome, history, minima + (op.check_slots,))
        ev = rows[status[rows] == nr.SWITCHED] if rows.size else rows
        if ev.size:
            switch_mode(ops, plan, st, ev, i)
            status[ev] = nr.RUNNING
            fail_numerical(ev[~np.isfinite(st.x[ev]).all(axis=1)], i + 1)
            status[ev[st.t[ev] >= end]] = nr.STOPPED
            fail_numerical(ev[over[ev]], i + 1)
            status[ev[(code[ev] != nr.NO_FAILURE) & ~follow[ev]]] = nr.STOPPED
        if progress is not None:
            progress((i + 1) / M)
    numerical = np.nonzero(code == nr.NUMERICAL)[0]
    st.fail(numerical, NUMERICAL_FAILURE, when[numerical], where_mode[numerical])
    for i, op in enumerate(ops):
        s = np.nonzero((code >= 0) & (where_mode == i))[0]
        if s.size:
            st.fail(s, op.check_labels[code[s]], when[s], i, op.check_names[code[s]], value[s])
    st.running[:] = False
    return st
