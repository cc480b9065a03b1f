"""``solve()``: the one-line convenience for :class:`~sqp_robust.solver.sqp.SQPSolver`.

``solve(problem, formulation)`` is ``SQPSolver(problem, formulation).solve()``: the whole
method — model checks, the strategy (continuation from the nominal plan), the second-order
back-off inside the iteration — lives in the solver object (issue 22, item 2).
"""

from __future__ import annotations

import warnings
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.records import as_callbacks
from sqp_robust.solver.sqp import SQPSolver


@limited_blas_threads
def solve(problem, formulation: str = "robust", z0: Optional[np.ndarray] = None,
          verbose: Optional[bool] = None, callback=None, mode: Optional[str] = None,
          init=None, strategy: str = "auto", check_model: bool = True,
          verifier=None, callbacks: Sequence[Callable] = ()) -> SolveResult:
    """``SQPSolver(problem, formulation, strategy=…, check_model=…, verifier=…).solve(z0,
    callback, init=…, verbose=…)`` (a :class:`Problem`, a built-in name or a JSON path).

    ``formulation`` is ``nominal`` (c ≥ 0), ``robust`` (c ≥ ρ_c) or ``zero_order`` (c ≥ ρ_c
    with ρ frozen in each QP); ``strategy`` ``auto`` (continuation from the nominal plan when
    the solve from the start fails), ``continuation`` or ``direct``
    (:mod:`~sqp_robust.solver.globalisation`); ``check_model``: the plan is checked by
    :mod:`~sqp_robust.solver.sanity` at the start and on the solution.  With
    ``tube.scenarios`` the solved plan is refined by scenario rows from ``verifier``
    (:mod:`~sqp_robust.solver.refinement`; :func:`sqp_robust.analysis.refinement.
    solve_refined` supplies the worst-case search of ``sqp-robust verify``); without a
    verifier the plan is returned unrefined, with a warning.  ``callbacks``: each called with
    every :class:`~sqp_robust.solver.records.IterationRecord` and
    :class:`~sqp_robust.solver.records.StageRecord` (``callback=`` is the deprecated 0.2
    form).  ``mode=`` is the deprecated name of ``formulation``.
    """
    if mode is not None:
        warnings.warn("solve(mode=...) is deprecated; use formulation=", DeprecationWarning,
                      stacklevel=2)
        formulation = mode
    return SQPSolver(problem, formulation, strategy=strategy, check_model=check_model,
                     verifier=verifier).solve(z0, as_callbacks(callback, callbacks, 4), init=init,
                                              verbose=verbose)
