"""One SQP run over inputs and per-mode time steps (METHOD.md; paper eqs. 21–25).

:class:`SQPIteration` is built once from a problem and a formulation (the NLP of
:mod:`sqp_robust.solver.nlp`, its row structure, the QP); :meth:`SQPIteration.iterate` runs

* :meth:`~SQPIteration.direction` — linearise cost (Gauss–Newton on the least-squares
  residuals, regularised, with the secant correction of :mod:`~.curvature` on the
  contact-robust tube), guards and ρ-tightened path constraints; one elastic QP
  (:mod:`~.qp`), raising the penalty while its slacks stay non-zero; rows whose derivatives
  were interpolated (:mod:`~.screening`) and that the QP finds active get exact ones and the
  QP is solved again;
* :meth:`~SQPIteration.stopping` — the scaled step and the constraint violation below
  tolerance (and, with the second-order back-off, β at the plan within its tolerance of the
  imposed one: :class:`~.backoff.BackoffSchedule`);
* :meth:`~SQPIteration.line_search` — backtracking on the ℓ1 merit function
  φ = J/J_s + ν (Σ|g| + Σ max(0, −(c − ρ − β))) with one second-order correction,

in the spirit of Crocoddyl's ``SolverAbstract``; every record (also in ``history``) goes to
the callbacks, with per-phase timings.  The front door is :class:`~.sqp.SQPSolver`.

What is fixed lives on the object (the NLP, its row structure, the QP structure, the options,
and :attr:`SQPIteration.data`, which only ``SQPSolver.update`` replaces); everything one run
computes or accumulates is its own :class:`~.records.Iterate` (made by :meth:`begin`) and is
passed to every step, so that runs through one object — interleaved, or nested in a
callback — do not see each other.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.problem.layout import decision_bounds, initial_guess, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES
from sqp_robust.solver.backoff import BackoffSchedule, StencilReplays
from sqp_robust.solver.curvature import curvature_for
from sqp_robust.solver.filter import filter_line_search
from sqp_robust.solver.trust_region import (at_radius, initial_radius, search as step_search,
                                            stalled_trust_region, switch_to_trust_region)
from sqp_robust.solver.nlp import NLPData, NLPValues, PlanningNLP
from sqp_robust.solver.qp_steps import ElasticQP, hinted, penalty_steered_solve
from sqp_robust.solver.records import (Direction, Iterate, IterationRecord, Scaling, announce,
                                       as_callbacks, carry, linearisation_s, settle_accounts)
from sqp_robust.solver.screening import Screening
from sqp_robust.solver.termination import (  # noqa: F401  (the names scripts import from here)
    INFEASIBLE_PROGRESS, INFEASIBLE_WINDOW, PENALTY_CAP, STATIONARY_COST, STATIONARY_WINDOW,
    crawled_feasible, exact_stationary, exact_steps, failed_search_reason, kkt_converged,
    stagnated, stalled_reason, stationary, termination, warm_start_reason)

GAIN_FREEZE_STEP = 1e-3    # scaled SQP step below which time-varying LQR gains are frozen
PENALTY_RETRIES = 6        # QP re-solves with a 10× penalty while the slacks stay non-zero
QP_EPS_MIN = 1e-7          # the QP tolerance is tightened (×1e-2) down to this when steps stall
BACKOFF_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)


class SQPIteration:
    """The SQP for one problem and formulation (``nominal``, ``robust`` or ``zero_order``).

    ``backoff`` fixes the second-order back-off {(mode index, constraint, kind): β}; without
    it, a problem with ``tube.second_order`` updates β inside the iteration.  ``scenarios``:
    scenario rows (:mod:`sqp_robust.tubes.scenarios`).
    """

    def __init__(self, problem, formulation: str = "robust", backoff: Optional[dict] = None,
                 scenarios=()):
        problem = load_problem(problem)
        self.formulation = formulation
        self.options = problem.solver
        self.nlp = PlanningNLP(problem, formulation, backoff, scenarios)
        self.data: NLPData = self.nlp.data   # what runs start from (SQPSolver.update)
        self.fixed_backoff = backoff is not None
        self.layout = plan_layout(problem)
        self.lower, self.upper = decision_bounds(problem)
        opts = self.options
        self.qp = ElasticQP(self.layout.n_z, self.nlp.structure.eq_mask,
                            self.nlp.structure.in_mask, opts.qp_solver, opts.osqp_eps,
                            opts.osqp_max_iter, opts.osqp_eps_fallback)
        # accept a trial point already linearised, unless that changes the problem (LQR gains
        # follow the iterate; zero_order radii are frozen at the linearisation point)
        self.linearise_trials = formulation != "zero_order" and not self.nlp.updates_gains
        self.screening = Screening(self.nlp)
        self.stencil_replays = StencilReplays()   # the converged β check's, for the tube check

    @property
    def problem(self):
        """The problem runs solve (the one built for, as :meth:`SQPSolver.update` left it)."""
        return self.data.problem

    def begin(self, data: Optional[NLPData] = None) -> Iterate:
        """Fresh state of one run for ``data`` (default: :attr:`data`): the QP at the
        options' tolerance with no warm start, no secant pair, the β schedule when the
        problem has the second-order back-off (β then starts at 0), no sticky points."""
        data = self.data if data is None else data
        problem = data.problem
        schedule = None
        checked = any(c.tightened and c.failure for c in problem.constraints)
        if (problem.tube_options.second_order and self.formulation != "nominal"
                and not self.fixed_backoff and checked):
            structure = self.nlp.structure
            schedule = BackoffSchedule(problem, structure.blocks, structure.context,
                                       replays=self.stencil_replays)
            data = data.with_backoff({})
        lower, upper = decision_bounds(problem)
        return Iterate(None, self.options.penalty, None, None, data=data, qp=self.qp.fresh(),
                       curvature=curvature_for(problem, self.formulation), schedule=schedule,
                       lower=lower, upper=upper, radius=initial_radius(self.options))

    # -- building blocks ---------------------------------------------------------------
    def starting_point(self, z0=None, data: Optional[NLPData] = None) -> np.ndarray:
        """z0 (default: the problem's initial guess), checked and clipped to the bounds."""
        problem = (self.data if data is None else data).problem
        lower, upper = decision_bounds(problem)
        if z0 is None:
            z = initial_guess(problem)
        else:
            z = np.asarray(z0, dtype=float).reshape(-1)
            if z.size != self.layout.n_z:
                raise ValueError(f"z0 has {z.size} entries; problem {problem.name} has "
                                 f"{self.layout.n_z} decision variables ({self.layout.n_inputs}"
                                 f" inputs and {self.layout.n_modes} time steps)")
            if not np.all(np.isfinite(z)):
                raise ValueError("z0 must be finite")
        return np.clip(z, lower, upper)

    def linearise(self, z: np.ndarray, state: Iterate) -> NLPValues:
        """Evaluate with Jacobians at z, updating the gains that follow the iterate."""
        started = time.perf_counter()
        if state.gains is None or (self.nlp.updates_gains and not state.freeze_gains):
            state.gains = self.nlp.feedback_gains(z, state.data)
        gains_time = time.perf_counter() - started
        values = self.screening.evaluate(z, state.gains, state.data, state.sticky)
        values.timings["gains_s"] = gains_time
        if self.formulation == "zero_order":
            # ρ frozen at the linearisation point (acados' zoRO): the line search then
            # measures the problem the QP models and the iteration converges to the
            # zero-order fixed point; the result reports the true ρ at that point
            state.frozen_radii = values.radii
        return values

    def direction(self, state: Iterate, values: NLPValues, scaling: Scaling, penalty: float,
                  restoration: bool = False) -> Direction:
        """The elastic QP step at ``values`` (:meth:`qp_step`); rows with interpolated
        derivatives that it finds active get exact ones, and the QP is solved again."""
        step = self.qp_step(state, values, scaling, penalty, restoration)
        for _ in range(self.screening.MAX_REFINEMENTS):
            refined = self.screening.refine_active(values, step, scaling, state.data)
            if refined is None:
                break
            values = refined
            step = self.qp_step(state, values, scaling, penalty, restoration, step.qp)
        state.sticky = self.screening.remember(step, state.sticky)
        return step

    def qp_step(self, state: Iterate, values: NLPValues, scaling: Scaling, penalty: float,
                restoration: bool = False, hint=None) -> Direction:
        """One elastic QP step at ``values`` (the penalty is raised while slacks persist).

        ``restoration``: the feasibility-restoration step instead — the cost replaced by
        ½‖d‖², so that the QP minimises the linearised violation with the smallest step; its
        predicted decrease is that of the violation alone (its line search measures the
        violation alone: the cost scale set to ∞).  ``hint``: a DAQP working set to start from."""
        opts = self.options
        n_z = self.layout.n_z
        if restoration:
            H, g = np.eye(n_z), np.zeros(n_z)
        else:
            Jr = values.residual_z * scaling.variables
            H = 2.0 * Jr.T @ Jr / scaling.cost
            regularization = max(opts.regularization, 1e-6 * np.trace(H) / n_z)
            H += regularization * np.eye(n_z)
            g = 2.0 * Jr.T @ values.residual / scaling.cost
        A_eq = scaling.eq_rows[:, None] * values.guards_z * scaling.variables
        A_in = scaling.in_rows[:, None] * values.tightened_z * scaling.variables
        if state.curvature is not None and not restoration:
            H = state.curvature.corrected(H, scaling, A_eq, A_in)
        c_eq, c_in = scaling.eq_rows * values.guards, scaling.in_rows * values.tightened
        viol0 = float(np.abs(c_eq).sum() + np.maximum(0.0, -c_in).sum())
        z = values.z
        lo, hi = (state.lower - z) / scaling.variables, (state.upper - z) / scaling.variables
        radius = opts.trust_region if state.radius is None else state.radius
        if radius > 0:                      # the ℓ∞ box (fixed, or the trust region's)
            # clipped, not intersected: an iterate outside its bounds by more than the radius
            # (an inexact QP's step) gets the box's edge, never lower > upper
            lo, hi = np.clip(lo, -radius, radius), np.clip(hi, -radius, radius)
        sol, slack, penalty, inconsistent = penalty_steered_solve(
            hinted(state.qp, hint, H, g, c_eq, A_eq, c_in, A_in, lo, hi), penalty,
            viol0, retries=1 if restoration else PENALTY_RETRIES, cap=PENALTY_CAP)
        d = sol.step
        if sol.ok and not restoration:
            multipliers = np.concatenate([np.abs(sol.dual_eq), np.abs(sol.dual_in)])
            if multipliers.size:
                penalty = max(penalty, 1.5 * float(multipliers.max()))
        lin_viol = float(np.abs(c_eq + A_eq @ d).sum()
                         + np.maximum(0.0, -(c_in + A_in @ d)).sum())
        predicted = penalty * (viol0 - lin_viol)
        if not restoration:
            predicted -= g @ d + 0.5 * d @ H @ d
        return Direction(d, d * scaling.variables, sol, penalty, slack, predicted, H, g, A_eq,
                         A_in, lo, hi, restoration, values, inconsistent)

    def stopping(self, values: NLPValues, direction: Direction) -> bool:
        """Converged: the scaled step (or :func:`kkt_converged`) and the violation small."""
        return ((direction.norm < self.options.tolerance or kkt_converged(direction, self.options))
                and values.max_violation() <= self.options.constraint_tolerance)

    def merit(self, values: NLPValues, scaling: Scaling, penalty: float) -> float:
        return values.cost / scaling.cost + penalty * scaling.violation(values)

    def _trial(self, z: np.ndarray, state: Iterate, linearise: bool) -> NLPValues:
        if linearise:
            return self.screening.evaluate(z, state.gains, state.data, state.sticky)
        return self.nlp.evaluate(z, state.gains, state.frozen_radii, data=state.data)

    def _second_order_correction(self, state: Iterate, trial: NLPValues,
                                 direction: Direction, scaling: Scaling
                                 ) -> Optional[np.ndarray]:
        """The QP with the linearised constraints re-centred on their values at the full
        step (against the Maratos effect); its step in z units, or None."""
        d = direction.d
        sol = state.qp.solve(direction.hessian, direction.gradient,
                            scaling.eq_rows * trial.guards - direction.A_eq @ d, direction.A_eq,
                            scaling.in_rows * trial.tightened - direction.A_in @ d,
                            direction.A_in, direction.d_lower, direction.d_upper,
                            direction.penalty)
        return sol.step * scaling.variables if sol.ok else None

    def line_search(self, state: Iterate, direction: Direction, scaling: Scaling
                    ) -> tuple[Optional[NLPValues], float, bool]:
        """Backtracking on the ℓ1 merit function with one second-order correction.

        Accepts z + α·step when φ ≤ φ₀ − η α·(predicted decrease).  Returns (accepted
        evaluation or None, α, whether the correction was taken).  ``globalisation:
        "filter"``: :mod:`~.filter`'s instead (not for a restoration step)."""
        opts = self.options
        if opts.globalisation == "filter" and np.isfinite(scaling.cost):
            return filter_line_search(self, state, direction, scaling)
        z, penalty = state.values.z, direction.penalty
        decrease = opts.armijo * max(direction.predicted, 0.0)
        target = self.merit(state.values, scaling, penalty) - decrease
        alpha = 1.0
        for attempt in range(opts.line_search_steps):
            try:
                trial = self._trial(z + alpha * direction.step, state,
                                    attempt == 0 and self.linearise_trials)
                value = self.merit(trial, scaling, penalty)
                if np.isfinite(value) and value <= target + (1.0 - alpha) * decrease:
                    return trial, alpha, False
                if attempt == 0 and np.isfinite(value):
                    corrected = self._second_order_correction(state, trial, direction,
                                                              scaling)
                    if corrected is not None:
                        # linearised (where trials may be): accepted, it is the next iterate
                        trial = self._trial(z + corrected, state, self.linearise_trials)
                        if self.merit(trial, scaling, penalty) <= target:
                            return trial, alpha, True
            except NUMERICAL_FAILURES:
                pass
            alpha *= 0.5
        return None, alpha, False

    def recover(self, state: Iterate, direction: Direction, scaling: Scaling
                ) -> tuple[Optional[NLPValues], float, bool, Direction]:
        """After a failed line search, in turn (each followed by a line search):

        1. a more accurate QP — its tolerance ×1e-2 (down to :data:`QP_EPS_MIN`), kept for
           the rest of the solve: an inexact QP step may predict a decrease it does not give
           (not for an exact active-set step, which a tolerance would not change);
        2. at a feasible point, the penalty reset to its initial value (the multipliers raise
           it again as far as needed): a penalty grown large on the way blocks the small
           violations that a decrease of the cost along the constraints needs;
        3. at an infeasible point, a feasibility-restoration step (:meth:`direction`);
        4. ``globalisation: "auto"``: trust-region steps for the rest of the run
           (:func:`~.trust_region.switch_to_trust_region`).

        Returns (accepted evaluation or None, α, correction taken, the direction used).
        """
        values, opts = state.values, self.options
        attempts = []
        if state.qp.eps > QP_EPS_MIN and not direction.qp.exact:
            state.qp.set_tolerance(max(QP_EPS_MIN, 1e-2 * state.qp.eps))
            attempts.append((direction.penalty, False))
        if values.max_violation() <= opts.constraint_tolerance:
            attempts.append((opts.penalty, False))
        else:
            attempts.append((direction.penalty, True))
        for penalty, restoration in attempts:
            retry = self.direction(state, values, scaling, penalty, restoration)
            if not retry.qp.ok:
                continue
            measure = replace(scaling, cost=np.inf) if restoration else scaling
            accepted, alpha, corrected = self.line_search(state, retry, measure)
            if accepted is not None and restoration and state.filter is not None:
                # the filter forbids returning to the iterate restoration left (W&B, A-9)
                state.filter = state.filter.augmented(scaling.violation(values),
                                                      values.cost / scaling.cost)
            if accepted is not None:
                return accepted, alpha, corrected, retry
        return switch_to_trust_region(self, state, direction, scaling)

    # -- the loop ----------------------------------------------------------------------
    @limited_blas_threads
    def _search(self, state: Iterate, direction: Direction, scaling: Scaling, iteration: int,
                converged: bool, direction_s: float = 0.0):
        """Line search (and recovery when it fails) from the current iterate; returns
        (accepted evaluation or None, the direction finally used, the IterationRecord, whose
        times take what earlier steps carried over: :attr:`Iterate.unrecorded`)."""
        values = state.values
        searched = time.perf_counter()
        accepted, alpha, corrected, direction = (None, 0.0, False, direction) if converged \
            else step_search(self, state, direction, scaling)
        if accepted is None and not converged and not stalled_trust_region(state, direction,
                                                                           self.options):
            accepted, alpha, corrected, direction = self.recover(state, direction, scaling)
            state.penalty = direction.penalty
        searched = time.perf_counter() - searched
        state.timed += searched
        if accepted is not None and accepted.linearised:
            # the linearisation of the accepted point is the next iteration's simulation
            # and tubes time (its record reports them): not counted twice
            searched -= accepted.timings["simulation_s"] + accepted.timings["tubes_s"]
        state.unreported = accepted if accepted is not None and accepted.linearised else None
        record = IterationRecord(
            iteration, values.cost, values.max_violation(), direction.norm, alpha, corrected,
            self.merit(values, scaling, direction.penalty), direction.penalty,
            direction.qp.status, direction.qp.iterations, direction.qp.time_s,
            values.timings["simulation_s"], values.timings["tubes_s"],
            values.timings.get("gains_s", 0.0), searched,
            direction_time_s=direction_s + state.unrecorded.pop("direction_s", 0.0),
            backoff_time_s=state.unrecorded.pop("backoff_s", 0.0),
            other_time_s=state.unrecorded.pop("other_s", 0.0),
            qp_solves=state.qp.take_solves())
        state.reported = values
        return accepted, direction, record

    def _backoff_settled(self, state: Iterate, iteration: int, callback=None) -> bool:
        """At a converged iterate: β at the plan itself within tolerance of the imposed one
        (else the new β is imposed and the iteration goes on).  A replay that breaks down
        keeps the imposed β (the log says why)."""
        if state.schedule is None:
            return True
        return not self._update_backoff(state, iteration, callback, final=True)

    def _update_backoff(self, state: Iterate, iteration: int, callback=None,
                        final: bool = False) -> bool:
        """β at the current iterate (``final``: a converged one); when the imposed β
        changes, the rows follow."""
        schedule, started = state.schedule, time.perf_counter()
        try:
            changed = schedule.update(state.values.z, state.values.cost, iteration, final)
        except BACKOFF_ERRORS as exc:
            schedule.log.append({"round": len(schedule.log), "iteration": iteration,
                                 "skipped": f"replay: {exc}"})
            return False
        finally:
            elapsed = time.perf_counter() - started
            carry(state, "backoff_s", elapsed)
            state.timed += elapsed
        if changed:
            state.data = state.data.with_backoff(schedule.beta)
            state.values = self.nlp.with_backoff(state.values, state.data)
            largest = max((float(np.max(b)) for b in schedule.beta.values()), default=0.0)
            first = sum(1 for e in schedule.log if e.get("applied")) == 1
            announce(callback, "second-order back-off" if first else
                     "second-order back-off updated",
                     f"β imposed at iteration {iteration}, largest {largest:.3g}"
                     + ("; the iteration goes on with the tightened rows" if first else ""),
                     restarts=False)
        return changed

    def _advance(self, state: Iterate, accepted: NLPValues, direction: Direction,
                 scaling: Scaling, iteration: int, callback=None) -> None:
        """Move to the accepted point: its linearisation, the secant pair, β.  Its time goes
        to the next record: the linearisation as that iterate's, the back-off as its own
        (:attr:`Iterate.unrecorded`), the rest with the loop's other seconds."""
        old, state.unreported = state.values, None
        state.values = accepted if accepted.linearised else self.linearise(accepted.z, state)
        if not accepted.linearised:
            state.timed += linearisation_s(state.values)
        if state.curvature is not None:
            state.curvature.update(old, direction, state.values, scaling)
        if state.schedule is not None and state.schedule.due(direction.norm):
            self._update_backoff(state, iteration, callback)

    @limited_blas_threads
    def iterate(self, z0=None, callback: Optional[Callable[[IterationRecord], None]] = None,
                data: Optional[NLPData] = None, fallback=False, warm_start=False) -> SolveResult:
        """One SQP run from z0 (default: the problem's initial guess) for ``data`` (default:
        :attr:`data`; e.g. the uncertainty set scaled).  Never raises on numerical trouble:
        the status says; the result holds the last iterate evaluated successfully.
        ``callback``: the solve's :class:`~.records.Callbacks`; ``fallback``: a crawl ends the
        run (``stagnated``); ``warm_start``: its first stationary window does (its plan only
        starts another stage: :func:`~.termination.settled_for_warm_start`)."""
        start = time.perf_counter()
        callback = as_callbacks(callback, stacklevel=4)   # the caller of the wrapper
        state = self.begin(data)
        state.stop_on_stagnation, state.warm_start = fallback, warm_start
        problem = state.data.problem
        z = self.starting_point(z0, state.data)
        try:
            state.values = self.linearise(z, state)
        except NUMERICAL_FAILURES as exc:
            status, message = termination("initial_guess", 0, None, self.options, str(exc))
            return SolveResult(status, message, problem, self.formulation, z, float("nan"),
                               0, time.perf_counter() - start, float("nan"), None, (), ())
        reason, detail, direction, iteration, history = self._loop(state, callback)
        settle_accounts(history, state)
        values = state.values
        status, message = termination(reason, iteration, values, self.options, detail,
                                      direction)
        schedule = state.schedule
        message += schedule.summary() if schedule else ""
        backoff = dict(state.data.backoff)
        return SolveResult(status, message, problem, self.formulation, values.z,
                           values.cost, iteration, time.perf_counter() - start,
                           values.max_violation(), values.trajectory, values.constraints,
                           tuple(history), state.gains,
                           backoff=backoff if backoff else None,
                           backoff_upper=None if schedule is None else schedule.upper,
                           backoff_rounds=() if schedule is None else tuple(schedule.log))

    def _loop(self, state: Iterate, callback):
        """The iterations of :meth:`iterate`: (reason, detail, direction, iterations, history)."""
        scaling = Scaling.at(state.values, state.lower, state.upper)
        reason, detail, direction, iteration = "iteration_limit", "", None, 0
        history: list[IterationRecord] = []
        tightened_at = 0         # history index of the last stationary-triggered QP tightening
        while iteration < self.options.max_iterations:
            began, state.timed = time.perf_counter(), 0.0
            try:
                iteration += 1
                values = state.values
                scaling = scaling.with_cost(values)
                started = time.perf_counter()
                direction = self.direction(state, values, scaling, state.penalty)
                direction_s = time.perf_counter() - started
                state.timed += direction_s
                state.penalty = direction.penalty
                if not direction.qp.ok:
                    reason = "qp_failed"
                    carry(state, "direction_s", direction_s)
                    break
                converged = (self.stopping(values, direction)
                             and not at_radius(state.radius, direction))
                if converged and not self._backoff_settled(state, iteration, callback):
                    iteration -= 1               # a new β: the same point, another problem
                    tightened_at = len(history)
                    carry(state, "direction_s", direction_s)
                    continue
                accepted, direction, record = self._search(state, direction, scaling,
                                                           iteration, converged, direction_s)
                history.append(record)
                if callback is not None:
                    callback(record)
                if direction.norm < GAIN_FREEZE_STEP:
                    # near convergence the LQR gains are frozen, so that the last iterations
                    # solve one fixed problem (the gains are not differentiated)
                    state.freeze_gains = True
                if converged:
                    reason = "converged"
                    break
                if why := warm_start_reason(history[tightened_at:], self.options, state.warm_start):
                    reason = why
                    break
                if stationary(history[tightened_at:], self.options):
                    if state.qp.eps <= QP_EPS_MIN or exact_stationary(history, self.options):
                        reason = "stationary"
                        break
                    # the drift may be the QP's inexactness: a more accurate QP first (not
                    # where every step of the window was exact: a tolerance changes nothing)
                    state.qp.set_tolerance(max(QP_EPS_MIN, 1e-2 * state.qp.eps))
                    tightened_at = len(history)
                if accepted is None:
                    reason = failed_search_reason(values, direction, self.options)
                    break
                if why := stalled_reason(history, direction, self.options):
                    reason = why
                    break
                if state.stop_on_stagnation and stagnated(history, self.options):
                    reason = "stagnated"
                    break
                if state.stop_on_stagnation and crawled_feasible(history, self.options):
                    reason = "crawled_feasible"
                    break
                try:
                    self._advance(state, accepted, direction, scaling, iteration, callback)
                except NUMERICAL_FAILURES as exc:
                    reason, detail = "numerical", str(exc)
                    break
            finally:
                # the rest of the iteration (bookkeeping, the secant update, the
                # callback) to the next record (issue 33: every second accounted)
                carry(state, "other_s", time.perf_counter() - began - state.timed)
        return reason, detail, direction, iteration, history

