"""What is done with plans: Monte Carlo replay, sampling, predictions against the truth, sweeps.

:mod:`.montecarlo` (:func:`monte_carlo`, :class:`MonteCarloResult`) runs :mod:`.chunks` over
the samples of :mod:`.sampling` and reports :mod:`.statistics` and :mod:`.coverage`;
:mod:`.model_ref` names the model a worker loads.  :mod:`.prediction` is eqs. 12 and 18–20
against the perturbed truth (``sqp-robust sensitivity``); :mod:`.sweep` solves and replays
over uncertainty scales and problem fields.  :mod:`.verify` searches the uncertainty set for
a plan's worst case on the true system (``sqp-robust verify``: starts from :mod:`.worst_case`,
local refinement by :mod:`.pattern_search`, the report :mod:`.verify_report`);
:mod:`.refinement` turns its worst cases into scenario rows (``tube.scenarios``).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".montecarlo": ("monte_carlo", "MonteCarloResult"),
    ".sampling": ("sample_parameters", "sample_initial_states", "SAMPLINGS"),
    ".statistics": ("clopper_pearson", "upper_bound", "certification_samples", "CONFIDENCE"),
    ".prediction": ("sensitivity_report", "SensitivityReport"),
    ".verify_report": ("VerifyResult",),
    ".refinement": ("solve_refined", "scenario_verifier"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
