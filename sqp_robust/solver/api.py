"""``solve()``: the whole method for one problem and formulation.

The SQP from the starting point (:class:`~sqp_robust.solver.sqp.SQPSolver`), the fallback
strategies of :mod:`~sqp_robust.solver.globalisation` (continuation from the nominal plan in
the uncertainty scale), the second-order back-off rounds of :mod:`~sqp_robust.solver.backoff`,
scenario refinement (:mod:`~sqp_robust.solver.refinement`, with a verifier from the analysis
layer) and the model checks of :mod:`~sqp_robust.solver.sanity` before and after.
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.problem.loading import load_problem
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.backoff import solve_second_order
from sqp_robust.solver.globalisation import decision_from_init, solve_globalised
from sqp_robust.solver.progress import IterationLog
from sqp_robust.solver.refinement import solve_with_scenarios
from sqp_robust.solver.sanity import ModelSanityError, check_guards, check_start
from sqp_robust.solver.sqp import SQPSolver


@limited_blas_threads
def solve(problem, formulation: str = "robust", z0: Optional[np.ndarray] = None,
          verbose: Optional[bool] = None, callback=None, mode: Optional[str] = None,
          init=None, strategy: str = "auto", check_model: bool = True,
          verifier=None) -> SolveResult:
    """Solve the planning problem (a :class:`Problem`, a built-in name or a JSON path).

    ``formulation`` is ``nominal`` (c ≥ 0), ``robust`` (c ≥ ρ_c) or ``zero_order`` (c ≥ ρ_c
    with ρ frozen in each QP).  Starts from the problem's initial guess, or from ``z0``, or
    from ``init`` — an earlier result of the same problem (a :class:`SolveResult` or a result
    JSON dict), e.g. the nominal plan.  ``strategy`` (:mod:`sqp_robust.solver.globalisation`):
    ``auto`` falls back on a continuation from the nominal plan in the uncertainty scale
    when the robust solve from the starting point does not succeed; ``continuation`` always
    does; ``direct`` never.  ``check_model``: the plan is checked by
    :mod:`sqp_robust.solver.sanity` at the start and on the solution (a model that cannot make the
    planned switches raises :class:`~sqp_robust.solver.sanity.ModelSanityError`).  ``verbose``
    logs one line per iteration on stderr (default: the problem's ``solver.verbose``).
    ``mode=`` is the deprecated name of ``formulation``.  With ``tube.scenarios`` the solved
    plan is refined by scenario rows from ``verifier`` (:mod:`sqp_robust.solver.refinement`;
    :func:`sqp_robust.analysis.refinement.solve_refined` supplies the worst-case search of
    ``sqp-robust verify``); without a verifier the plan is returned unrefined, with a warning.
    """
    if mode is not None:
        warnings.warn("solve(mode=...) is deprecated; use formulation=", DeprecationWarning,
                      stacklevel=2)
        formulation = mode
    problem = load_problem(problem)
    if init is not None:
        if z0 is not None:
            raise ValueError("give z0 or init, not both")
        z0 = decision_from_init(problem, init)
    if verbose is None:
        verbose = problem.solver.verbose
    if verbose and callback is None:
        callback = IterationLog()
    if check_model:
        check_start(problem, formulation, z0)

    def run(stage_problem, stage_formulation, start):
        if stage_problem.tube_options.second_order and stage_formulation != "nominal":
            return solve_second_order(stage_problem, stage_formulation, start,
                                      callback=callback)
        return SQPSolver(stage_problem, stage_formulation).solve(start, callback)

    result = solve_globalised(run, problem, formulation, z0, strategy)
    if problem.tube_options.scenarios and formulation != "nominal" and result.success:
        if verifier is None:
            warnings.warn("tube.scenarios: no verifier given, the plan is not refined (use "
                          "sqp_robust.solve_refined or sqp-robust solve)", stacklevel=2)
        else:
            result = solve_with_scenarios(problem, formulation, result, verifier,
                                          callback=callback)
    if check_model and result.success and result.trajectory is not None:
        try:
            check_guards(problem.compiled_model(), result.trajectory, "solution")
        except ModelSanityError as exc:
            exc.result = result
            raise
    return result
