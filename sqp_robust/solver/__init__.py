"""The robust SQP: the NLP, its QP, the iteration, and the solve strategies around it.

:class:`~.sqp.SQPSolver` is the method — set up once, :meth:`~.sqp.SQPSolver.update` without
rebuilding, :meth:`~.sqp.SQPSolver.solve` runs the model checks, the strategy and the
second-order back-off; :func:`~.api.solve` is its one-line convenience.  Inside:
:mod:`.iteration` (one SQP run), :mod:`.records` (what an iteration records), :mod:`.nlp`
(the NLP of one formulation, pure in z, its rows by kind), :mod:`.qp` (one elastic QP per
iteration, DAQP or OSQP set up once and updated), :mod:`.screening` (exact derivatives
where rows can bind), :mod:`.curvature` (the secant correction of the Gauss–Newton
Hessian), :mod:`.backoff` (the second-order back-off inside the iteration),
:mod:`.globalisation` (continuation from the nominal plan), :mod:`.sanity` (model checks
before and after), :mod:`.progress` (per-iteration lines on stderr).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".api": ("solve",),
    ".sqp": ("SQPSolver",),
    ".iteration": ("SQPIteration",),
    ".records": ("IterationRecord",),
    ".nlp": ("PlanningNLP", "NLPValues", "evaluate_plan", "FORMULATIONS"),
    ".globalisation": ("decision_from_init", "STRATEGIES"),
    ".sanity": ("ModelSanityError", "check_start"),
    ".progress": ("IterationLog", "progress_line"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
