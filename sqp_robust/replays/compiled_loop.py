"""The accurate replay with every sample's steps in compiled code
(:func:`sqp_robust.kernels.replay_loop`): the planned modes one after the other, resets and
mode entries here, in NumPy."""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

import numpy as np

from sqp_robust import kernels as compiled_kernels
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

# the compiled loop's arguments (``replay_mode`` of :func:`sqp_robust.kernels.replay_loop`), named


class ModeSettings(NamedTuple):
    """The scalars of one planned mode's replay (numba passes a tuple of scalars by value)."""

    n_q: int                 # generalised coordinates of a Lagrangian mode
    n_l: int                 # contact forces λ
    has_guard: bool          # a watched guard (not the last mode)
    closed_loop: bool
    intervals: int           # N_i, the mode's planned intervals
    substeps: int            # S, sub-steps per interval (closed-loop pieces)
    last_mode: bool
    monitor_points: int
    max_steps: int
    record: bool
    mode_index: int
    root_iterations: int
    golden_iterations: int
    n_c: int                 # the mode's constraints, checked or not (all are written)
    track: bool              # lower the running minima of the checked constraints
    start: float             # T_i
    end: float               # T_{i+1}
    dt: float                # δt_i
    horizon_end: float
    rtol: float
    atol: float
    root_tolerance: float
    tie_tolerance: float


class Tableau(NamedTuple):
    """DOPRI5 with its FSAL stage as the last row, the dense output and the monitor points."""

    nodes: np.ndarray          # (7,)
    A: np.ndarray              # (7, 7)
    weights: np.ndarray        # (7,)
    error_weights: np.ndarray  # (7,)
    dense: np.ndarray          # (7, 4)
    thetas: np.ndarray         # (monitor_points + 1,)


class PlanInputs(NamedTuple):
    """The mode's planned inputs (N, n_u), gains (N, S, n_u, n_x) and reference states
    (N, S + 1, n_x) (empty for an open-loop plan)."""

    inputs: np.ndarray
    gains: np.ndarray
    reference: np.ndarray


class SampleState(NamedTuple):
    """The per-sample state of the replay (replays.accurate.AccurateState's arrays), updated in
    place, with ``follow`` (replay on after a failure), ``status`` and ``over`` (the step
    budget ran out on the switching step)."""

    x: np.ndarray
    t: np.ndarray
    p: np.ndarray
    u: np.ndarray
    h: np.ndarray
    k_first: np.ndarray
    k_valid: np.ndarray
    armed: np.ndarray
    piece_end: np.ndarray
    steps: np.ndarray
    next_out: np.ndarray
    follow: np.ndarray
    status: np.ndarray
    over: np.ndarray


class Failures(NamedTuple):
    """Per sample: the failing check's position (or NO_FAILURE, NUMERICAL), when, its value and
    the planned mode."""

    code: np.ndarray
    time: np.ndarray
    value: np.ndarray
    mode: np.ndarray


class Recording(NamedTuple):
    """The recorded grid (G,), states (G, B, n_x) and planned modes (G, B)."""

    grid: np.ndarray
    x: np.ndarray
    mode: np.ndarray


class Minima(NamedTuple):
    """The running minimum of every checked constraint per sample (B, n_slots), its time, and
    the slot of each of the mode's checked constraints (n_checks,)."""

    value: np.ndarray
    time: np.ndarray
    slots: np.ndarray



def replay_kernel():
    """The compiled accurate replay (:func:`sqp_robust.kernels.replay_loop`), or None (numba
    missing, or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return compiled_kernels.replay_loop()


def replay_cache_was_cold() -> bool:
    """Whether numba's cache held no compiled replay loop when this process first needed it
    (:func:`sqp_robust.kernels.replay_cache_was_cold`)."""
    return compiled_kernels.replay_cache_was_cold()


def compiled_replay_usable(ops: Sequence[ModeOps]) -> bool:
    """The compiled accurate replay can run: numba, and jitted field, checked constraints and
    guard functions for every planned mode (else the NumPy loop, the reference, runs)."""
    if replay_kernel() is None:
        return False
    return all(op.kernels is not None
               and (op.kernels.constraints_point is not None or not op.check_index.size)
               and (op.transition is None or op.guard_point is not None) for op in ops)


def mode_settings(op: ModeOps, plan: ReplayPlan, options: IntegratorOptions, i: int,
                  record: bool, track: bool) -> ModeSettings:
    """The scalars of planned mode i's replay (types fixed: one compiled signature)."""
    k, starts = op.kernels, plan.mode_starts
    return ModeSettings(
        n_q=int(k.n_q), n_l=int(k.n_l), has_guard=bool(op.transition is not None),
        closed_loop=bool(plan.closed_loop), intervals=int(plan.intervals[i]),
        substeps=int(plan.substeps), last_mode=bool(i == plan.n_modes - 1),
        monitor_points=int(options.monitor_points), max_steps=int(options.max_steps),
        record=bool(record), mode_index=int(i), root_iterations=int(ROOT_ITERATIONS),
        golden_iterations=int(GOLDEN_ITERATIONS), n_c=int(k.n_c), track=bool(track),
        start=float(starts[i]), end=float(starts[i + 1]), dt=float(plan.dts[i]),
        horizon_end=float(plan.replay_end), rtol=float(options.rtol), atol=float(options.atol),
        root_tolerance=float(ROOT_TOLERANCE), tie_tolerance=float(TIE_TOLERANCE))


def plan_inputs(plan: ReplayPlan, i: int) -> PlanInputs:
    """Planned mode i's inputs, and its gains and reference states in a closed-loop plan."""
    inputs = np.ascontiguousarray(plan.inputs[i])
    if not plan.closed_loop:
        return PlanInputs(inputs, np.zeros((0, 0, 0, 0)), np.zeros((0, 0, 0)))
    return PlanInputs(inputs, np.ascontiguousarray(plan.gains[i]),
                      np.ascontiguousarray(plan.reference[i]))


def dopri5_tableau(options: IntegratorOptions) -> Tableau:
    """The DOPRI5 tableau, its dense output and the monitor points of ``options``."""
    return Tableau(nodes=dopri5.TABLEAU[0], A=np.ascontiguousarray(dopri5.TABLEAU[1]),
                   weights=dopri5.TABLEAU[2], error_weights=dopri5.ERROR_WEIGHTS,
                   dense=np.ascontiguousarray(dopri5.DENSE),
                   thetas=np.linspace(0.0, 1.0, options.monitor_points + 1))


def replay_accurate_compiled(ops, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                             hist: Optional[History], progress, follow, margins=None
                             ) -> AccurateState:
    """The accurate replay with every sample's steps in compiled code (:func:`sqp_robust.
    kernels.replay_loop`, the rules of :func:`replay_accurate`): the planned modes one after the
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
    outcome = Failures(code=code, time=when, value=value, mode=where_mode)
    state = SampleState(x=st.x, t=st.t, p=st.p, u=st.u, h=st.h, k_first=st.k_first,
                        k_valid=st.k_valid, armed=st.armed, piece_end=st.piece_end,
                        steps=st.steps, next_out=st.next_out,
                        follow=np.ascontiguousarray(follow, dtype=bool), status=status,
                        over=over)
    tableau = dopri5_tableau(options)
    history = (Recording(grid=hist.grid, x=hist.x, mode=hist.mode) if hist is not None else
               Recording(grid=np.zeros(1), x=np.zeros((1, 1, n_x)),
                         mode=np.zeros((1, 1), dtype=np.int64)))
    end = plan.replay_end

    def fail_numerical(samples, mode):
        new = samples[code[samples] == nr.NO_FAILURE]
        code[new], when[new], where_mode[new] = nr.NUMERICAL, st.t[new], mode
        status[samples] = nr.STOPPED

    for i, op in enumerate(ops):
        rows = np.nonzero((status == nr.RUNNING) & (st.mode == i))[0]
        if rows.size:
            k = op.kernels
            unused = k.fns[0]                # a valid address where a mode has no such function
            nr.replay_mode(k.fns, unused if k.constraints_point is None else k.constraints_point,
                           unused if op.guard_point is None else int(op.guard_point.address),
                           mode_settings(op, plan, options, i, hist is not None, track),
                           plan_inputs(plan, i), tableau,
                           np.ascontiguousarray(op.check_index, dtype=np.int64), rows, state,
                           outcome, history, Minima(*minima, op.check_slots))
        ev = rows[status[rows] == nr.SWITCHED] if rows.size else rows
        if ev.size:
            # mode i's own failures first: an impact check at the switch comes after them
            s = ev[(code[ev] >= 0) & (where_mode[ev] == i)]
            st.fail(s, op.check_labels[code[s]], when[s], i, op.check_names[code[s]], value[s])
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
