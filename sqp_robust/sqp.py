"""Robust SQP over inputs and per-mode time steps (METHOD.md; paper eqs. 21–25).

Decision variables z = (inputs of every interval, δt per mode).  States and sensitivities come
from single-shooting simulation (:mod:`sqp_robust.simulate`).  Each iteration linearises

* the cost (Gauss–Newton on the least-squares residuals, regularised → PSD Hessian),
* the guard equalities g_m(x_{m,N}) = 0 of every planned switch,
* the path constraints c − ρ_c ≥ 0 at every RK4 sub-step point (c ≥ 0 for ``nominal``), with
  ∂ρ_c/∂z from second-order sensitivities (frozen within the QP for ``zero_order``),

solves one elastic QP (:mod:`sqp_robust.qp`) and globalises with a backtracking line search on
the ℓ1 merit function φ = J + ν (Σ|g| + Σ max(0, −(c − ρ))).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from sqp_robust.compiled import CompiledModel
from sqp_robust.problem import Problem, SOLVE_MODES
from sqp_robust.qp import ElasticQP
from sqp_robust.simulate import (PlanLayout, PlannedTrajectory, SensitivitySpec,
                                 SimulationError, simulate_plan)
from sqp_robust.feedback import feedback_gains
from sqp_robust.sanity import ModelSanityError, check_guards, check_plan
from sqp_robust.tubes import (PathConstraint, UncertaintySet, evaluate_input_tubes,
                              evaluate_path_constraints)


_NUMERICAL_FAILURES = (SimulationError, FloatingPointError, np.linalg.LinAlgError)
GAIN_FREEZE_STEP = 1e-3    # scaled SQP step below which time-varying LQR gains are frozen


@dataclass(frozen=True)
class Evaluated:
    """The NLP functions at one z (and their Jacobians when linearised)."""

    z: np.ndarray
    traj: PlannedTrajectory
    cost: float
    residual: np.ndarray
    guards: np.ndarray
    path: list[PathConstraint]
    tightened: np.ndarray              # c − ρ (robust) or c (nominal), all points stacked
    residual_z: Optional[np.ndarray] = None
    guards_z: Optional[np.ndarray] = None
    tightened_z: Optional[np.ndarray] = None

    def violation(self) -> float:
        """ℓ1 constraint violation Σ|g| + Σ max(0, −(c − ρ))."""
        return float(np.abs(self.guards).sum() + np.maximum(0.0, -self.tightened).sum())

    def max_violation(self) -> float:
        parts = [np.abs(self.guards), np.maximum(0.0, -self.tightened)]
        return float(max((p.max() for p in parts if p.size), default=0.0))


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :func:`solve`, in the spirit of ``scipy.optimize.OptimizeResult``."""

    status: str                 # solved | max_iterations | infeasible | failed
    message: str
    problem: Problem
    mode: str                   # nominal | robust | zero_order
    z: np.ndarray
    cost: float
    iterations: int
    solve_time_s: float
    max_violation: float
    trajectory: Optional[PlannedTrajectory]    # None when the initial guess failed to simulate
    constraints: list[PathConstraint]
    history: list[dict] = field(default_factory=list)
    gains: Optional[list] = None    # feedback gains per mode (N, S, n_u, n_x), closed loop only

    @property
    def success(self) -> bool:
        return self.status == "solved"

    @property
    def robust(self) -> bool:
        return self.mode != "nominal"

    def inputs_and_dts(self):
        return layout_of(self.problem).unpack(self.z)

    def to_json(self) -> dict:
        """The result JSON of METHOD.md."""
        problem = self.problem
        inputs, dts = self.inputs_and_dts()
        modes = []
        starts = layout_of(problem).switch_times(dts)
        for i, (u, dt) in enumerate(zip(inputs, dts)):
            entry = {"name": problem.modes[i].name, "dt": float(dt), "u": u.tolist(),
                     "t": (starts[i] + dt * np.arange(len(u) + 1)).tolist()}
            if self.trajectory is not None:
                mt = self.trajectory.modes[i]
                entry.update(t=mt.node_times.tolist(), x=mt.nodes.tolist(),
                             t_points=mt.t.reshape(-1).tolist(),
                             x_points=mt.x.reshape(-1, mt.x.shape[-1]).tolist())
                if mt.theta is not None:
                    entry["Pi_points"] = mt.theta.reshape((-1,) + mt.theta.shape[2:]).tolist()
            modes.append(entry)
        constraints = [{"name": c.name, "mode": c.mode, "t": c.t.tolist(),
                        "value": c.value.tolist(), "radius": c.radius.tolist(),
                        "margin": (c.value - c.radius).tolist(),
                        "robust": _spec(problem, c.mode, c.name).robust}
                       for c in self.constraints if c.kind == "constraint"]
        input_tubes = [{"name": c.name, "mode": c.mode, "t": c.t.tolist(),
                        "value": c.value.tolist(), "radius": c.radius.tolist()}
                       for c in self.constraints if c.kind == "input"]
        return {
            "status": self.status, "message": self.message, "problem": problem.name,
            "model": problem.model, "robust": self.robust, "mode": self.mode,
            "cost": self.cost, "iterations": self.iterations, "solve_time_s": self.solve_time_s,
            "max_violation": self.max_violation,
            "parameters": {"names": list(problem.compiled_model().parameter_names),
                           "nominal": problem.p_nominal.tolist(),
                           "delta_max": problem.delta_max.tolist()},
            "tube": problem.tube, "substeps": problem.substeps, "x0": problem.x0.tolist(),
            "state_names": list(problem.compiled_model().state_names),
            "input_names": list(problem.compiled_model().input_names),
            "modes": modes, "constraints": constraints,
            "switch_times": layout_of(problem).switch_times(dts).tolist(),
            "history": self.history,
            "input_tubes": input_tubes,
            "feedback": None if self.gains is None else {
                "law": "u = u_ff + K (x_ref - x), sampled at every RK4 sub-step point",
                "gains": [K.tolist() for K in self.gains]},
            "problem_definition": problem.to_json(),
        }


def _spec(problem: Problem, mode: str, name: str):
    for c in problem.constraints:
        if c.mode == mode and c.name == name:
            return c
    raise KeyError((mode, name))


def layout_of(problem: Problem) -> PlanLayout:
    model = problem.compiled_model()
    return PlanLayout(problem.mode_names, tuple(m.intervals for m in problem.modes), model.n_u,
                      problem.substeps)


def initial_guess(problem: Problem) -> np.ndarray:
    return layout_of(problem).pack([m.guess_u for m in problem.modes],
                                   [m.guess_dt for m in problem.modes])


def bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    layout = layout_of(problem)
    lo = np.concatenate([np.tile(m.u_lower, m.intervals) for m in problem.modes]
                        + [np.array([m.dt_bounds[0] for m in problem.modes])])
    hi = np.concatenate([np.tile(m.u_upper, m.intervals) for m in problem.modes]
                        + [np.array([m.dt_bounds[1] for m in problem.modes])])
    assert lo.size == layout.n_z
    return lo, hi


def _causal_mask(layout: PlanLayout, blocks) -> np.ndarray:
    """Structural non-zeros in z of constraint rows: a row at interval k of mode i depends on
    the inputs up to interval k and on the time steps of modes 0…i (causality)."""
    rows = []
    for mode_index, intervals in blocks:
        for k in intervals:
            row = np.zeros(layout.n_z, dtype=bool)
            row[:layout.input_index(mode_index, k).stop] = True
            row[layout.n_inputs:layout.n_inputs + mode_index + 1] = True
            rows.append(row)
    return np.array(rows, dtype=bool).reshape(-1, layout.n_z)


def _structure(layout: PlanLayout, blocks) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the guard equalities (one per switch) and of the inequality rows."""
    guards = [(i, [layout.intervals[i] - 1]) for i in range(layout.n_modes - 1)]
    return _causal_mask(layout, guards), _causal_mask(layout, blocks)


class _Objective:
    """Cost residuals r(z) with J = ‖r‖²: inputs √R u, terminal √Q (x_N − x_ref)."""

    def __init__(self, problem: Problem, layout: PlanLayout):
        self.sqrt_r = np.sqrt(np.concatenate([np.tile(m.input_weights, m.intervals)
                                              for m in problem.modes]))
        self.sqrt_q = np.sqrt(problem.terminal_weights)
        self.target = problem.terminal_target
        self.layout = layout

    def residual(self, z, traj) -> np.ndarray:
        return np.concatenate([self.sqrt_r * z[:self.layout.n_inputs],
                               self.sqrt_q * (traj.final_x - self.target)])

    def residual_z(self, traj) -> np.ndarray:
        n_in, n_z = self.layout.n_inputs, self.layout.n_z
        top = np.zeros((n_in, n_z))
        top[np.arange(n_in), np.arange(n_in)] = self.sqrt_r
        return np.vstack([top, self.sqrt_q[:, None] * traj.final_x_z])


class _Evaluator:
    """Simulate and evaluate the NLP functions of one problem in one solve mode.

    Inequality rows, in order: every path constraint at every sub-step point (c − ρ_c for a
    robust constraint in a robust solve, c otherwise), then — under feedback, in robust solves
    — the input tubes: (u − u_min) − ρ_u ≥ 0 and (u_max − u) − ρ_u ≥ 0 for finite bounds.
    """

    def __init__(self, problem: Problem, mode: str):
        self.problem, self.mode = problem, mode
        self.model: CompiledModel = problem.compiled_model()
        self.layout = layout_of(problem)
        self.objective = _Objective(problem, self.layout)
        self.selected = [(c.mode, c.name) for c in problem.constraints]
        self.robust_mask = None
        self.blocks = None
        self.spec, self.uncertainty = uncertainty_of(problem, self.model)
        self.gains = None          # feedback gains in use (fixed within one SQP iteration)
        self.freeze_gains = False  # set once the SQP has nearly converged
        self.frozen_radii = None   # zero_order: ρ of the last linearisation

    def __call__(self, z: np.ndarray, linearise: bool) -> Evaluated:
        # non-finite values are detected and reported by the simulation itself
        with np.errstate(all="ignore"):
            return self._evaluate(z, linearise)

    def _update_gains(self, z: np.ndarray) -> None:
        problem = self.problem
        if problem.feedback is None:
            return
        if self.gains is None or (problem.feedback.kind == "lqr" and not self.freeze_gains):
            nominal = simulate_plan(self.model, self.layout, problem.x0, problem.p_nominal, z)
            self.gains = feedback_gains(self.model, nominal, problem.feedback,
                                        problem.terminal_weights)

    def _evaluate(self, z: np.ndarray, linearise: bool) -> Evaluated:
        problem, mode = self.problem, self.mode
        if linearise or self.gains is None:
            self._update_gains(z)
        full = linearise and mode == "robust"
        traj = simulate_plan(self.model, self.layout, problem.x0, problem.p_nominal, z,
                             sensitivity=self.spec, tangents=full, gains=self.gains)
        if linearise and not full:
            # ∂Θ/∂z is not needed: propagate x-tangents without second-order terms
            traj_t = simulate_plan(self.model, self.layout, problem.x0, problem.p_nominal, z,
                                   tangents=True)
            for mt, mt_t in zip(traj.modes, traj_t.modes):
                mt.x_z = mt_t.x_z
            traj.final_x_z = traj_t.final_x_z
            for sw, sw_t in zip(traj.switches, traj_t.switches):
                sw.guard_z = sw_t.guard_z
        derivs = "none" if not linearise else ("full" if full else "value")
        path = evaluate_path_constraints(self.model, traj, self.selected, self.uncertainty,
                                         derivs)
        tight = mode != "nominal"
        inputs = evaluate_input_tubes(self.model, traj, self.uncertainty, derivs) \
            if (tight and problem.input_tubes and self.gains is not None) else []
        if self.robust_mask is None:
            self._layout_rows(path, inputs)
        if mode == "zero_order":
            # ρ frozen at the last linearisation point (acados' zoRO): the line search then
            # measures the same problem the QP models, and the iteration converges to the
            # zero-order fixed point; the result reports the true ρ at that point
            if linearise:
                self.frozen_radii = [c.radius for c in path]
            path_radii = self.frozen_radii
        else:
            path_radii = [c.radius for c in path]
        rows = [c.value - (radius if tight and robust else 0.0)
                for c, radius, robust in zip(path, path_radii, self.robust_mask)]
        rows_z = None
        if linearise:
            rows_z = [c.value_z - (c.radius_z if full and robust else 0.0)
                      for c, robust in zip(path, self.robust_mask)]
        for c, (lo, hi) in zip(inputs, self._input_bounds(inputs)):
            for sign, bound in ((1.0, lo), (-1.0, hi)):
                if np.isfinite(bound):
                    rows.append(sign * (c.value - bound) - c.radius)
                    if linearise:
                        rows_z.append(sign * c.value_z - c.radius_z)
        n_z = self.layout.n_z
        tightened = np.concatenate(rows) if rows else np.zeros(0)
        residual = self.objective.residual(z, traj)
        guards = np.array([sw.guard for sw in traj.switches])
        ev = dict(z=z, traj=traj, cost=float(residual @ residual), residual=residual,
                  guards=guards, path=path + inputs, tightened=tightened)
        if linearise:
            ev.update(residual_z=self.objective.residual_z(traj),
                      guards_z=np.array([sw.guard_z for sw in traj.switches]).reshape(-1, n_z),
                      tightened_z=np.vstack(rows_z) if rows_z else np.zeros((0, n_z)))
        return Evaluated(**ev)

    def _input_bounds(self, inputs):
        by_mode = {m.name: m for m in self.problem.modes}
        names = list(self.model.input_names)
        return [(by_mode[c.mode].u_lower[names.index(c.name)],
                 by_mode[c.mode].u_upper[names.index(c.name)]) for c in inputs]

    def _layout_rows(self, path, inputs) -> None:
        """Which path rows are robust, and the causal structure of every inequality row."""
        S = self.problem.substeps
        self.robust_mask = [_spec(self.problem, c.mode, c.name).robust for c in path]
        blocks = [(c.mode_index, np.repeat(np.arange(c.value.size // (S + 1)), S + 1))
                  for c in path]
        for c, (lo, hi) in zip(inputs, self._input_bounds(inputs)):
            per_point = (c.mode_index, np.repeat(np.arange(c.value.size // S), S))
            blocks += [per_point] * (int(np.isfinite(lo)) + int(np.isfinite(hi)))
        self.blocks = blocks


def uncertainty_of(problem: Problem, model: CompiledModel):
    """The sensitivity directions θ and the uncertainty set: p alone, or p and x₀ as two
    independent ellipsoids (boxes) whose radii add (Remark 2)."""
    if problem.x0_delta is None:
        return (SensitivitySpec.parameters(model.n_x, model.n_p),
                UncertaintySet(problem.delta_max, problem.tube))
    n_p = model.n_p
    return (SensitivitySpec.with_initial_state(model.n_x, n_p),
            UncertaintySet(np.concatenate([problem.delta_max, problem.x0_delta]), problem.tube,
                           (slice(0, n_p), slice(n_p, n_p + model.n_x))))


def _line_search(evaluate, z, step, merit, target, decrease, steps, soc_step, linearise_first):
    """Backtracking on the ℓ1 merit function with one second-order correction.

    Accepts z + α·step when merit ≤ merit₀ − η α·(predicted decrease) (``target`` is the
    α = 1 threshold, ``decrease`` the predicted η-decrease).  Returns (accepted evaluation or
    None, α, whether the correction was taken).
    """
    alpha = 1.0
    for attempt in range(steps):
        try:
            trial = evaluate(z + alpha * step, linearise=attempt == 0 and linearise_first)
            value = merit(trial)
            if np.isfinite(value) and value <= target + (1.0 - alpha) * decrease:
                return trial, alpha, False
            if attempt == 0 and np.isfinite(value):
                corrected = soc_step(trial)
                if corrected is not None:
                    trial = evaluate(z + corrected, linearise=False)
                    value = merit(trial)
                    if np.isfinite(value) and value <= target:
                        return trial, alpha, True
        except _NUMERICAL_FAILURES:
            pass
        alpha *= 0.5
    return None, alpha, False


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def solve(problem: Problem, mode: str = "robust", z0: Optional[np.ndarray] = None,
          verbose: Optional[bool] = None, check_model: bool = True) -> SolveResult:
    """Solve the planning problem; ``mode`` is ``nominal`` (c ≥ 0), ``robust`` (c ≥ ρ_c) or
    ``zero_order`` (c ≥ ρ_c with ρ frozen in each QP).  Starts from the problem's initial
    guess unless ``z0`` is given.  Never raises on numerical trouble: the status says.

    With ``check_model`` the plan is checked by :mod:`sqp_robust.sanity` at the start and on a
    converged solution; a model that cannot make the planned switches raises
    :class:`~sqp_robust.sanity.ModelSanityError` (on a solution it carries ``.result``).
    """
    if mode not in SOLVE_MODES:
        raise ValueError(f"mode must be one of {', '.join(SOLVE_MODES)}, got {mode!r}")
    if check_model:
        _check_start(problem, mode, z0)
    result = _solve(problem, mode, z0, verbose)
    if check_model and result.success and result.trajectory is not None:
        try:
            check_guards(problem.compiled_model(), result.trajectory, "solution")
        except ModelSanityError as exc:
            exc.result = result
            raise
    return result


def _check_start(problem: Problem, mode: str, z0: Optional[np.ndarray]) -> None:
    """Sanity of the plan at the starting point (skipped when it cannot be simulated: the
    solve then reports that itself)."""
    lb, ub = bounds(problem)
    z = np.clip(initial_guess(problem) if z0 is None else np.asarray(z0, float), lb, ub)
    try:
        with np.errstate(all="ignore"):
            traj = simulate_plan(problem.compiled_model(), layout_of(problem), problem.x0,
                                 problem.p_nominal, z)
    except _NUMERICAL_FAILURES:
        return
    check_plan(problem, traj, mode, "initial guess" if z0 is None else "starting point")


def _solve(problem: Problem, mode: str, z0: Optional[np.ndarray],
           verbose: Optional[bool]) -> SolveResult:
    opts = problem.solver
    verbose = opts.verbose if verbose is None else verbose
    start = time.perf_counter()
    evaluate = _Evaluator(problem, mode)
    layout = evaluate.layout
    lb, ub = bounds(problem)
    z = np.clip(initial_guess(problem) if z0 is None else np.asarray(z0, float), lb, ub)
    # an absent or absurdly wide bound (1e300 = a user's "unbounded") would overflow the
    # scaled Hessian: scale such variables by their magnitude instead
    width = ub - lb
    wide = ~np.isfinite(width) | (width > 1e6 * np.maximum(1.0, np.abs(z)))
    scale = np.where(wide, np.maximum(1.0, np.abs(z)), width)
    scale = np.where(scale > 0, scale, 1.0)
    penalty = opts.penalty
    history: list[dict] = []
    status, message = "max_iterations", f"reached {opts.max_iterations} iterations"
    iteration = 0
    try:
        current = evaluate(z, linearise=True)
    except _NUMERICAL_FAILURES as exc:
        current = None
        status, message = "failed", f"initial guess: {exc}"
    if verbose and current is not None:
        _log(f"{'it':>3} {'cost':>12} {'viol':>10} {'step':>9} {'alpha':>7} {'merit':>12} "
             f"{'penalty':>9} {'qp':>11} {'qp_ms':>7}")
    # fixed scalings for the whole solve (keep the merit function consistent): the cost by
    # its initial value, every constraint row by its initial Jacobian norm
    if current is not None:
        qp = ElasticQP(layout.n_z, *_structure(layout, evaluate.blocks), opts.qp_solver,
                       opts.osqp_eps, opts.osqp_max_iter, opts.osqp_eps_fallback)
        cost_scale = max(1.0, current.cost)
        row_eq = 1.0 / np.maximum(1.0, np.abs(current.guards_z * scale).max(axis=1, initial=0))
        row_in = 1.0 / np.maximum(1.0, np.abs(current.tightened_z * scale).max(axis=1, initial=0))
    while current is not None and iteration < opts.max_iterations:
        iteration += 1
        cost_scale = max(1.0, current.cost)
        Jr = current.residual_z * scale
        H = 2.0 * Jr.T @ Jr / cost_scale
        H += max(opts.regularization, 1e-6 * np.trace(H) / layout.n_z) * np.eye(layout.n_z)
        g = 2.0 * Jr.T @ current.residual / cost_scale
        A_eq = row_eq[:, None] * current.guards_z * scale
        A_in = row_in[:, None] * current.tightened_z * scale
        c_eq, c_in = row_eq * current.guards, row_in * current.tightened
        viol0 = float(np.abs(c_eq).sum() + np.maximum(0.0, -c_in).sum())
        lo, hi = (lb - z) / scale, (ub - z) / scale
        if opts.trust_region > 0:
            lo, hi = np.maximum(lo, -opts.trust_region), np.minimum(hi, opts.trust_region)
        for _ in range(6):
            sol = qp.solve(H, g, c_eq, A_eq, c_in, A_in, lo, hi, penalty)
            slack = float(sol.slack_eq.sum() + sol.slack_in.sum())
            if not sol.ok or slack <= 1e-8 * (1 + viol0) or penalty >= 1e8:
                break
            penalty *= 10.0
        if not sol.ok:
            status, message = "failed", f"QP subproblem: {sol.status} (iteration {iteration})"
            break
        multipliers = np.concatenate([np.abs(sol.dual_eq), np.abs(sol.dual_in)])
        if multipliers.size:
            penalty = max(penalty, 1.5 * float(multipliers.max()))
        d = sol.step
        step = d * scale

        def merit(ev):
            viol = np.abs(row_eq * ev.guards).sum() + np.maximum(0.0, -row_in * ev.tightened).sum()
            return ev.cost / cost_scale + penalty * float(viol)

        merit0 = merit(current)
        lin_viol = float(np.abs(c_eq + A_eq @ d).sum() + np.maximum(0.0, -(c_in + A_in @ d)).sum())
        predicted = -(g @ d + 0.5 * d @ H @ d) + penalty * (viol0 - lin_viol)
        step_norm = float(np.abs(d).max()) if d.size else 0.0
        converged = (step_norm < opts.tolerance
                     and current.max_violation() <= opts.constraint_tolerance)
        alpha, accepted, corrected = 0.0, None, False
        if not converged:
            def soc_step(trial):
                """Second-order correction (against the Maratos effect): the QP with the
                linearised constraints re-centred on their values at the full step."""
                sol_c = qp.solve(H, g, row_eq * trial.guards - A_eq @ d, A_eq,
                                 row_in * trial.tightened - A_in @ d, A_in, lo, hi, penalty)
                return sol_c.step * scale if sol_c.ok else None

            # linearise the full step right away (it is usually accepted and then needs no
            # second simulation) — not when that changes the problem (LQR gains, frozen ρ)
            linearise_trial = mode != "zero_order" and not (
                problem.feedback is not None and problem.feedback.kind == "lqr")
            accepted, alpha, corrected = _line_search(
                evaluate, z, step, merit, merit0 - opts.armijo * max(predicted, 0.0),
                opts.armijo * max(predicted, 0.0), opts.line_search_steps, soc_step,
                linearise_trial)
        entry = {"iteration": iteration, "cost": current.cost,
                 "violation": current.max_violation(), "step": step_norm, "alpha": alpha,
                 "second_order_correction": corrected,
                 "merit": merit0, "penalty": penalty, "qp_status": sol.status,
                 "qp_iterations": sol.iterations, "qp_time_s": sol.time_s}
        history.append(entry)
        if verbose:
            _log(f"{iteration:3d} {current.cost:12.6g} {current.max_violation():10.3e} "
                 f"{step_norm:9.2e} {alpha:7.4f} {merit0:12.6g} {penalty:9.3g} "
                 f"{sol.status:>11} {1e3 * sol.time_s:7.2f}")
        if step_norm < GAIN_FREEZE_STEP:
            # LQR gains follow the iterate; near convergence they are frozen, so that the
            # last iterations solve one fixed problem (the gains are not differentiated)
            evaluate.freeze_gains = True
        if converged:
            status, message = "solved", f"step {step_norm:.2e} and violation " \
                                        f"{current.max_violation():.2e} below tolerance"
            break
        if accepted is None:
            stalled = step_norm < 1e3 * opts.tolerance
            if current.max_violation() <= opts.constraint_tolerance and stalled:
                status, message = "solved", f"no further decrease at step {step_norm:.2e}"
            elif slack > 1e-6 and penalty >= 1e8:
                status, message = "infeasible", "the linearised constraints stay inconsistent " \
                                                f"(slack {slack:.3g}) at iteration {iteration}"
            else:
                status, message = "failed", f"line search could not decrease the merit " \
                                            f"function at iteration {iteration}"
            break
        z = accepted.z
        try:
            current = accepted if accepted.residual_z is not None else \
                evaluate(z, linearise=True)
        except _NUMERICAL_FAILURES as exc:
            status, message = "failed", f"iteration {iteration}: {exc}"
            break
    solve_time = time.perf_counter() - start
    if current is None:      # the initial guess itself could not be simulated
        return SolveResult(status, message, problem, mode, z, float("nan"), iteration,
                           solve_time, float("nan"), None, [], history)
    if status == "solved" and current.max_violation() > opts.constraint_tolerance:
        status, message = "infeasible", f"constraint violation {current.max_violation():.3g}"
    # the last iterate that was evaluated successfully
    return SolveResult(status, message, problem, mode, current.z, current.cost, iteration,
                       solve_time, current.max_violation(), current.traj, current.path, history,
                       evaluate.gains)
