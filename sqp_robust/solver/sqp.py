"""The front door: one solver object that is the method (METHOD.md; issue 22, item 2).

:class:`SQPSolver` is set up once from a problem and a formulation — the NLP with its row
structure, the QP structure (:mod:`sqp_robust.solver.iteration`) — and then

* :meth:`SQPSolver.solve` runs the whole method: the model checks of
  :mod:`~sqp_robust.solver.sanity`, the strategy (``auto``: the robust solve from the
  starting point and, if it fails, the continuation from the nominal plan in the uncertainty
  scale, :mod:`~sqp_robust.solver.globalisation`), and the second-order back-off updated
  inside the iteration (:mod:`~sqp_robust.solver.backoff`);
* :meth:`SQPSolver.update` changes the uncertainty set or fixes the back-off without
  rebuilding the NLP or the QP structure — as osqp's setup/update/solve; the continuation's
  stages use it.

:func:`sqp_robust.solver.api.solve` is the one-line convenience
``SQPSolver(problem, formulation).solve()``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.problem.description import Problem
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.globalisation import (
    check_strategy,
    decision_from_init,
    solve_globalised,
    with_uncertainty_scale,
)
from sqp_robust.solver.iteration import (  # noqa: F401  (the names scripts import from here)
    GAIN_FREEZE_STEP,
    INFEASIBLE_PROGRESS,
    INFEASIBLE_WINDOW,
    PENALTY_CAP,
    PENALTY_RETRIES,
    QP_EPS_MIN,
    STATIONARY_COST,
    STATIONARY_WINDOW,
    SQPIteration,
)
from sqp_robust.solver.progress import IterationLog
from sqp_robust.solver.records import (  # noqa: F401  (the names scripts import from here)
    COST_RESCALE,
    Direction,
    Iterate,
    IterationRecord,
    Scaling,
)
from sqp_robust.solver.refinement import solve_with_scenarios
from sqp_robust.solver.sanity import ModelSanityError, check_guards, check_start

_Iterate = Iterate          # the earlier private name (tests and scripts)


class SQPSolver(SQPIteration):
    """The method for one problem and formulation (``nominal``, ``robust``, ``zero_order``).

    ``strategy`` (``auto``, ``continuation``, ``direct``; :mod:`~.globalisation`) and
    ``check_model`` (the plan is checked by :mod:`~.sanity` at the start and on the
    solution) are those of :func:`~.api.solve`; ``backoff`` fixes the second-order back-off
    {(mode index, constraint, kind): β} instead of updating it inside the iteration;
    ``scenarios`` adds scenario rows; ``verifier`` (with ``tube.scenarios``) refines the
    solved plan by scenario rows from the true system (:mod:`~.refinement`).
    """

    def __init__(self, problem, formulation: str = "robust", backoff: Optional[dict] = None,
                 scenarios=(), *, strategy: str = "auto", check_model: bool = True,
                 verifier=None):
        super().__init__(problem, formulation, backoff, scenarios)
        self.strategy = check_strategy(strategy)
        self.check_model = check_model
        self.verifier = verifier
        self._full = self.problem            # the uncertainty set at scale 1
        self._nominal: Optional[SQPIteration] = None

    # -- setup / update ------------------------------------------------------------------
    def update(self, delta_max=None, x0_delta=None, backoff: Optional[dict] = None
               ) -> "SQPSolver":
        """New half-widths of the uncertainty set (``delta_max`` per parameter, ``x0_delta``
        per state of an initial-state set) and/or a fixed back-off β, keeping the NLP's
        layout and row structure and the QP's structure.  Returns the solver."""
        changes = {}
        if delta_max is not None:
            changes["delta_max"] = self._half_widths(delta_max, self._full.delta_max,
                                                     "delta_max")
        if x0_delta is not None:
            if self._full.x0_delta is None:
                raise ValueError("x0_delta: the problem has no initial-state uncertainty set")
            changes["x0_delta"] = self._half_widths(x0_delta, self._full.x0_delta, "x0_delta")
        if changes:
            self._full = replace(self._full, **changes)
            self._set_problem(self._full)
        if backoff is not None:
            self.nlp.backoff = {k: np.asarray(v, dtype=float) for k, v in backoff.items()}
            self.fixed_backoff = True
        return self

    @staticmethod
    def _half_widths(values, current: np.ndarray, name: str) -> np.ndarray:
        out = np.asarray(values, dtype=float).reshape(-1)
        if out.shape != current.shape or not np.all(np.isfinite(out)) or np.any(out < 0):
            raise ValueError(f"{name}: expected {current.size} finite non-negative numbers, "
                             f"got {np.asarray(values).tolist()!r}")
        return out

    def _set_problem(self, problem: Problem) -> None:
        self.problem = problem
        self.nlp.set_problem(problem)

    # -- solve -------------------------------------------------------------------------
    @limited_blas_threads
    def solve(self, z0=None, callback: Optional[Callable[[IterationRecord], None]] = None,
              *, init=None, verbose: Optional[bool] = None) -> SolveResult:
        """Solve from z0 (default: the problem's initial guess), or from ``init`` — an
        earlier result of the same problem (a :class:`SolveResult` or a result JSON dict),
        e.g. the nominal plan.  ``verbose`` logs one line per iteration on stderr (default:
        the problem's ``solver.verbose``).  Never raises on numerical trouble (the status
        says); a model that cannot make the planned switches raises
        :class:`~sqp_robust.solver.sanity.ModelSanityError` (with ``check_model``)."""
        problem = self._full
        if init is not None:
            if z0 is not None:
                raise ValueError("give z0 or init, not both")
            z0 = decision_from_init(problem, init)
        if verbose is None:
            verbose = problem.solver.verbose
        if verbose and callback is None:
            callback = IterationLog()
        if self.check_model:
            check_start(problem, self.formulation, z0)
        result = solve_globalised(self, z0, callback)
        result = self._refine(result, callback)
        if self.check_model and result.success and result.trajectory is not None:
            try:
                check_guards(problem.compiled_model(), result.trajectory, "solution")
            except ModelSanityError as exc:
                exc.result = result
                raise
        return result

    def _refine(self, result: SolveResult, callback) -> SolveResult:
        """Scenario refinement of a solved plan (``tube.scenarios``, any formulation) by the verifier;
        without one, the plan as it is, with a warning."""
        if not (self._full.tube_options.scenarios and result.success):
            return result
        if self.verifier is None:
            warnings.warn("tube.scenarios: no verifier given, the plan is not refined (use "
                          "sqp_robust.solve_refined or sqp-robust solve)", stacklevel=3)
            return result
        return solve_with_scenarios(self._full, self.formulation, result, self.verifier,
                                    callback=callback)

    def stage(self, scale: float, z0, callback=None) -> SolveResult:
        """One run of this formulation with the uncertainty set scaled by ``scale``."""
        self._set_problem(with_uncertainty_scale(self._full, scale))
        try:
            return self.iterate(z0, callback)
        finally:
            self._set_problem(self._full)

    def nominal_stage(self, z0, callback=None) -> SolveResult:
        """One run of the nominal formulation (its own NLP: no tubes, no check points)."""
        if self.formulation == "nominal":
            return self.stage(1.0, z0, callback)
        if self._nominal is None or self._nominal.problem is not self._full:
            self._nominal = SQPIteration(self._full, "nominal", scenarios=self.nlp.scenarios)
        return self._nominal.iterate(z0, callback)

