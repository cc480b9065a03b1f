"""Single-shooting simulation of a plan with its sensitivities Θ and their z-derivatives.

:func:`~sqp_robust.simulation.planned.simulate_plan` integrates the planned mode sequence
(eqs. 4, 12–15); :mod:`.flow` is one RK4 step of x, Θ and their tangents, :mod:`.reset` the
sensitivity reset of eq. 13 at a switch, :mod:`.trajectory` what is recorded, and
:mod:`.feedback` the tracking-law gains of a closed-loop plan.
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".planned": ("simulate_plan",),
    ".trajectory": ("PlannedTrajectory", "ModeTrajectory", "SwitchRecord", "SimulationError",
                    "TransversalityError", "NonFiniteStateError", "NUMERICAL_FAILURES"),
    ".flow": ("rk4", "flow_step", "rk4_step", "FlowState", "HeldInput", "RK4_NODES",
              "RK4_WEIGHTS"),
    ".reset": ("sensitivity_reset",),
    ".feedback": ("feedback_gains",),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
