"""Model-predictive control on the true hybrid system (issue 36): the controller re-plans the
contact-robust plan at the nominal parameters from the state the true system reaches, every
period, over the remaining modes; the plant is the accurate replay at each sample's own
parameters.

:mod:`.closed_loop` (:func:`mpc`, :class:`MPCResult`) runs :mod:`.loop` (one sample's closed loop)
with :mod:`.plant` (one period of the true system, a segment replay), :mod:`.horizon` (the
remaining problem, the held plan, the shifted warm start) and :mod:`.replan` (one re-solve,
full or RTI: :mod:`.rti`, the safeguarded full step).  ``docs/mpc.md``.
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".closed_loop": ("mpc", "MPCResult", "controller", "initial_plan"),
    ".loop": ("run_sample", "SampleRun", "PeriodRecord", "Controller"),
    ".horizon": ("remaining_problem", "shifted_guess", "replanning", "HeldPlan"),
    ".plant": ("advance", "PlantStep"),
    ".replan": ("resolve", "PlanSolvers", "Resolve"),
    ".rti": ("real_time_iteration", "RTIStep"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
