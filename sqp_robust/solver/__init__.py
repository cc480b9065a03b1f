"""The robust SQP: the NLP, its QP, the iteration, and the solve strategies around it.

:func:`~sqp_robust.solver.api.solve` runs the whole method; :class:`~.sqp.SQPSolver` is the
iteration (:mod:`.nlp`: the NLP of one formulation, pure in z; :mod:`.qp`: one elastic QP per
iteration, DAQP or OSQP set up once and updated); :mod:`.globalisation` (continuation from
the nominal plan), :mod:`.backoff` (second-order back-off rounds), :mod:`.sanity` (model
checks before and after), :mod:`.progress` (per-iteration lines on stderr).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".api": ("solve",),
    ".sqp": ("SQPSolver", "IterationRecord"),
    ".nlp": ("PlanningNLP", "NLPValues", "evaluate_plan", "FORMULATIONS"),
    ".globalisation": ("decision_from_init", "STRATEGIES"),
    ".sanity": ("ModelSanityError", "check_start"),
    ".progress": ("IterationLog", "progress_line"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
