"""Sensitivity tubes around constraints (eqs. 6–7), between check points and across events.

:mod:`~sqp_robust.tubes.path` — c and ρ_c = ‖Π_c D‖ with their z-derivatives at the plan's
sub-step points; :mod:`~.continuous` — the same between those points and on the extended
branches across each contact-timing window (eqs. 15, 18–20).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".path": ("PathConstraint", "constraint_sensitivity", "constraint_tubes",
              "evaluate_path_constraints", "evaluate_input_tubes"),
    "sqp_robust.problem.uncertainty": ("UncertaintySet", "tube_radius", "tube_radius_jacobian"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})
