"""The planning problem: what is fixed.

:mod:`~sqp_robust.problem.description` (the frozen dataclasses), :mod:`~.schema` and
:mod:`~.fields` (reading a problem file: every error names its field), :mod:`~.loading`
(built-in names, paths), :mod:`~.layout` (the decision vector z, its bounds, the initial
guess) and :mod:`~.uncertainty` (the uncertainty set, the sensitivity directions θ).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".description": ("Problem", "ProblemError", "SolverOptions", "ModeSpec", "ConstraintSpec",
                     "TubeOptions", "FeedbackSpec", "TUBE_NORMS", "FORMULATIONS",
                     "MAX_INTERVALS", "MAX_SUBSTEPS", "MAX_PLAN_BYTES"),
    ".loading": ("load_problem", "builtin_problems", "PROBLEM_DIR"),
    ".schema": ("problem_from_dict", "available_qp_solvers", "check_qp_solver"),
    ".layout": ("PlanLayout", "plan_layout", "initial_guess", "decision_bounds"),
    ".uncertainty": ("UncertaintySet", "SensitivitySpec", "uncertainty_of", "tube_radius",
                     "tube_radius_jacobian"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(
    __name__, {n: m for m, names in _NAMES.items() for n in names},
    deprecated={"check_result": ("sqp_robust.results", "sqp_robust.results.check_result"),
                "SOLVE_MODES": ("sqp_robust.problem.description",
                                "sqp_robust.problem.FORMULATIONS")})
