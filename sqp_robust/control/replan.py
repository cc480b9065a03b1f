"""One re-solve of the controller: the remaining problem from the measured state, warm-started,
full (SQP to convergence) or one real-time iteration (RTI as acados': the full step of one
SQP iteration with a safeguard, :mod:`~sqp_robust.control.rti`; or, with
``rti_line_search``, one SQP iteration with its line search), and whether its plan is taken.

:func:`resolve` is the one place a re-solve runs, with the solver :class:`PlanSolvers` gives.
By default (``reuse``) one solver per remaining mode sequence (per first mode) is set up
once and re-solved from each new state with ``SQPSolver.update(x0=…, dt_bounds=…,
input_weights=…)`` — the state, the current mode's δt bound and the time-consistent input
weights of :mod:`~sqp_robust.control.horizon`, the NLP and QP structure unchanged.  Its row
context (which robust constraints vanish at a mode's entry, the event windows' and the guard
clearance's constraints: :func:`~sqp_robust.solver.nlp.row_context`) is that of the first
period's remaining problem; it is a property of the model's constraints and guards, not of
the state (sampled around x₀, it is the same at every state of the closed loops measured,
docs/notes/2026-12-25-mpc-rates-3.md), so the re-solves are bit for bit those of a solver
set up every period (``reuse=False``; tests/control/test_mpc.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.control.rti import real_time_iteration
from sqp_robust.problem.description import Problem
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.sqp import SQPSolver

TAKEN_STATUSES = ("solved",)                    # a full re-solve's plan is taken when solved
RTI_TAKEN_STATUSES = ("solved", "max_iterations")   # RTI: the one iteration's plan


@dataclass(frozen=True)
class Resolve:
    """What one re-solve gave: the result, its wall and process CPU time, and whether its
    plan is taken."""

    result: SolveResult
    seconds: float
    taken: bool
    cpu_seconds: float = float("nan")
    rti_step: str = ""        # RTI: "full" (the full step) or "line_search" (the fallback)
    note: str = ""            # RTI: why the full step was not taken

    @property
    def status(self) -> str:
        return self.result.status

    @property
    def iterations(self) -> int:
        return int(self.result.iterations)


class PlanSolvers:
    """The controller's solvers: formulation, full or RTI, a fixed back-off (of the initial
    plan, keyed by the original mode indices), an iteration cap per full re-solve, and
    whether one solver per first mode is kept and updated (``reuse``, the default; False: a
    solver set up every period; module docstring);
    ``rti_line_search``: an RTI is one SQP iteration with its line search (the 2026-12-24
    RTI) instead of the safeguarded full step."""

    def __init__(self, formulation: str, rti: bool, backoff: Optional[dict] = None,
                 max_iterations: int = 20, reuse: bool = True, rti_line_search: bool = False):
        self.formulation, self.rti = formulation, bool(rti)
        self.full_step = self.rti and not rti_line_search
        self.backoff = backoff
        self.max_iterations = 1 if rti else int(max_iterations)
        self.reuse = bool(reuse)
        self._kept: dict[int, SQPSolver] = {}
        self.penalty = 0.0      # RTI: the largest ℓ1 penalty a step needed (control.rti)

    def solver(self, problem: Problem, first_mode: int) -> SQPSolver:
        """A solver of ``problem`` (the remaining problem from ``first_mode``), with this
        controller's options: a new one, or (``reuse``) the one kept for ``first_mode``
        updated to the problem's x₀, δt bounds and input weights."""
        from sqp_robust.control.horizon import rekeyed_backoff

        kept = self._kept.get(first_mode) if self.reuse else None
        if kept is not None:
            return kept.update(x0=problem.x0, dt_bounds=[m.dt_bounds for m in problem.modes],
                               input_weights=[m.input_weights for m in problem.modes])
        problem = problem.with_solver(max_iterations=self.max_iterations, verbose=False)
        solver = SQPSolver(problem, self.formulation, rekeyed_backoff(self.backoff, first_mode),
                           strategy="direct", check_model=False)
        if self.reuse:
            self._kept[first_mode] = solver
        return solver


def resolve(solvers: PlanSolvers, problem: Problem, first_mode: int, z0) -> Resolve:
    """Re-solve ``problem`` (remaining from ``first_mode``) from the warm start z0."""
    started, cpu = time.perf_counter(), time.process_time()
    step, note = "", ""
    try:
        solver = solvers.solver(problem, first_mode)
        if solvers.full_step:
            rti = real_time_iteration(solver, z0, solvers.penalty)
            result, note = rti.result, rti.note
            if np.isfinite(rti.penalty):
                solvers.penalty = max(solvers.penalty, rti.penalty)
            step = "full" if rti.full_step else "line_search"
        else:
            result = solver.solve(z0=z0)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        result = SolveResult("failed", f"re-solve raised: {exc}", problem, solvers.formulation,
                             np.asarray(z0, dtype=float), float("nan"), 0, 0.0, float("nan"),
                             None, (), ())
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    statuses = RTI_TAKEN_STATUSES if solvers.rti else TAKEN_STATUSES
    taken = (result.status in statuses and np.all(np.isfinite(result.z))
             and np.isfinite(result.cost))
    return Resolve(result, seconds, bool(taken), cpu, step, note)
