"""One real-time iteration (RTI) as acados takes it: the NLP linearised once at the warm start
z₀, one QP (paper eqs. 21–25: the same elastic QP as every SQP iteration), and the **full
step** z₁ = z₀ + d — no line search, no second evaluation with derivatives.

The safeguard: z₁ is evaluated once without derivatives (the plan simulated with its tubes,
no tangents) and its largest constraint violation compared with z₀'s, **row by row in the
merit function's scaling** (:func:`scaled_violation`: each row's violation |g_i| or
(ρ_i − c_i)⁺ times the row scale 1 / max(1, ‖∂c_i/∂z · s_z‖∞) of
:class:`~sqp_robust.solver.records.Scaling`, s_z the variables' ranges).  A row's floor is
therefore :data:`VIOLATION_FLOOR` of what a change of its variables by their full range
moves it — for the quadruped's contact-force rows (row scales 5–38 measured) 0.005–0.04 N
instead of the absolute 10⁻³ that made ~15 % of its closed-loop periods fall back; alone it
removed 2 of 9 fallbacks on 6 samples (docs/notes/2026-12-25-mpc-closed-loop.md).  And, as
acados' RTI takes every full step and lets the next period's QP repair what it left, a
violation that is only the linearisation's remainder is accepted: at most
:data:`LINEAR_MODEL_ERROR` (½) of the largest change of a row the QP's linear model
predicts for the step, max |A d| (:func:`predicted_change`, same scaling) — a ratio test
like a trust region's; measured on the quadruped's closed loop (6 samples) the remainder
was 0.4–4 % of the predicted change.  When the step explodes — non-finite, the simulation
fails, or the scaled violation at z₁ exceeds :data:`VIOLATION_GROWTH` × the scaled
violation at z₀, :data:`VIOLATION_FLOOR` and ½ max |A d| (the linear model no longer
predicts the rows) — it falls back to the solver's line search along the same direction
(the merit line search of :meth:`~sqp_robust.solver.iteration.SQPIteration.line_search`),
and :class:`RTIStep` says so (``full_step`` False, the reason in ``note``; the period's
record carries it).

The ℓ1 penalty ν of the elastic QP starts at ``penalty`` (the controller passes the largest
one its plans needed so far, :class:`~sqp_robust.control.replan.PlanSolvers`): with ν above
every multiplier the elastic QP is the plain QP, which DAQP solves exactly in a few ms; a
fresh ν below a multiplier sends the step to the elastic QP by OSQP (0.1–3 s on the
quadruped, the p99 of the 2026-12-24 RTI).  Without a line search ν weighs nothing else.

This lives in the control layer: it uses the solver's building blocks (``begin``,
``starting_point``, ``linearise``, ``direction``, ``line_search``) without changing them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.records import Scaling
from sqp_robust.solver.sqp import SQPSolver

VIOLATION_GROWTH = 10.0    # the full step's violation may grow to this × z₀'s …
VIOLATION_FLOOR = 1e-3     # … or to this (scaled rows: scaled_violation), …
LINEAR_MODEL_ERROR = 0.5   # … or to this × the rows' predicted change, whichever is largest
NUMERICAL = (ArithmeticError, ValueError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class RTIStep:
    """One real-time iteration: its result (status ``solved`` when z₀ already met the
    stopping test, else ``max_iterations``; ``failed`` when no step was found), whether the
    full step was taken, and what the safeguard saw (``note``)."""

    result: SolveResult
    full_step: bool
    note: str = ""
    qp_solves: tuple = ()     # "backend:status" of each QP solved (daqp: exact, osqp: elastic)
    penalty: float = float("nan")    # ν the QP step ended with


def _failed(solver: SQPSolver, z, message: str, seconds: float) -> SolveResult:
    return SolveResult("failed", message, solver.problem, solver.formulation,
                       np.asarray(z, dtype=float), float("nan"), 1, seconds, float("nan"),
                       None, (), ())


def scaled_violation(values, scaling: Scaling) -> float:
    """The largest constraint violation of ``values`` (an NLP evaluation: ``guards`` g = 0,
    ``tightened`` c − ρ ≥ 0) row by row in ``scaling``'s row scales (the merit function's,
    :meth:`Scaling.violation` sums them; this takes the largest)."""
    rows = np.concatenate([np.abs(scaling.eq_rows * values.guards),
                           np.maximum(0.0, -scaling.in_rows * values.tightened)])
    return float(np.max(rows, initial=0.0))        # NaN propagates: a NaN row explodes


def predicted_change(direction) -> float:
    """The largest change of a constraint row the QP's linear model predicts for the full
    step, max |A d| over the guard and inequality rows (scaled as :func:`scaled_violation`)."""
    rows = np.concatenate([direction.A_eq @ direction.d, direction.A_in @ direction.d])
    return float(np.max(np.abs(rows), initial=0.0))


def explodes(before: float, after: float, moved: float = 0.0) -> bool:
    """The safeguard's test: the full step's largest scaled violation ``after`` against the
    warm start's ``before`` (both :func:`scaled_violation`) and the step's predicted change
    of the rows ``moved`` (:func:`predicted_change`; module docstring)."""
    limit = max(VIOLATION_GROWTH * before, VIOLATION_FLOOR, LINEAR_MODEL_ERROR * moved)
    return not np.isfinite(after) or after > limit


@limited_blas_threads
def real_time_iteration(solver: SQPSolver, z0, penalty: float = 0.0) -> RTIStep:
    """One RTI of ``solver`` (set up for the remaining problem) from the warm start ``z0``:
    linearise, one QP (ν at least ``penalty``), the full step unless the safeguard rejects it
    (module docstring)."""
    start = time.perf_counter()
    state = solver.begin()
    state.penalty = max(state.penalty, float(penalty))
    z = solver.starting_point(z0, state.data)
    try:
        values = solver.linearise(z, state)
    except NUMERICAL as exc:
        return RTIStep(_failed(solver, z, f"RTI: the warm start does not evaluate: {exc}",
                               time.perf_counter() - start), False)
    state.values = values
    scaling = Scaling.at(values, state.lower, state.upper).with_cost(values)
    direction = solver.direction(state, values, scaling, state.penalty)
    if not direction.qp.ok:
        return RTIStep(_failed(solver, z, f"RTI: the QP failed ({direction.qp.status})",
                               time.perf_counter() - start), False)
    converged = solver.stopping(values, direction)
    before, moved = scaled_violation(values, scaling), predicted_change(direction)
    try:
        trial = solver.nlp.evaluate(z + direction.step, state.gains, state.frozen_radii,
                                    data=state.data)
        after = scaled_violation(trial, scaling)
    except NUMERICAL as exc:
        trial, after, reason = None, float("nan"), f"the full step does not evaluate ({exc})"
    else:
        reason = (f"the full step's scaled violation {after:.3g} (at the warm start "
                  f"{before:.3g}, the rows' predicted change {moved:.3g}; unscaled "
                  f"{trial.max_violation():.3g})")
    full = trial is not None and not explodes(before, after, moved)
    note = ""
    if not full:
        try:
            trial, alpha, _ = solver.line_search(state, direction, scaling)
        except NUMERICAL:
            trial, alpha = None, 0.0
        note = (f"{reason}: the line search's step (α = {alpha:g})" if trial is not None
                else f"{reason}: the line search found no step")
        if trial is None:
            return RTIStep(_failed(solver, z, f"RTI: {note}", time.perf_counter() - start),
                           False, note)
    status = "solved" if converged else "max_iterations"
    message = "one real-time iteration: " + ("the full step" if full else note)
    result = SolveResult(status, message, state.data.problem, solver.formulation, trial.z,
                         trial.cost, 1, time.perf_counter() - start, trial.max_violation(),
                         trial.trajectory, trial.constraints, (), state.gains,
                         backoff=dict(state.data.backoff) or None)
    return RTIStep(result, full, note, state.qp.take_solves(), direction.penalty)
