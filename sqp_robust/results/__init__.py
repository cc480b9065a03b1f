"""A solve's result: the typed record (:mod:`.solve_result`), its JSON (:mod:`.result_json`),
the key names of older files (:mod:`.compat`, until 0.5), and the checks of result and report
files read back (:mod:`.checks`)."""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".solve_result": ("SolveResult", "as_result_json", "as_solve_result"),
    ".result_json": ("result_kind", "result_to_json", "fields_from_json"),
    ".compat": ("upgrade_result_keys", "RENAMED_KEYS", "RENAMED_MODE_KEYS"),
    ".checks": ("check_result", "check_result_arrays", "check_sensitivity_json",
                "check_montecarlo_json", "STATUSES", "DT_SLACK", "CHECK_POINT_KINDS"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(
    __name__, {n: m for m, names in _NAMES.items() for n in names},
    deprecated={"evaluate_plan": ("sqp_robust.solver.nlp", "sqp_robust.solver.nlp.evaluate_plan")})
