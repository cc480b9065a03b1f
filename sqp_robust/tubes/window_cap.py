"""A contact-timing window wider than the plan can integrate: capped, and flagged as a violation.

The window rows of switch j lie on the extended branches at τ ± φρ_τ, ρ_τ = ‖(∂τ/∂θ) D‖
(eq. 15), integrated with at most MAX_BRANCH_SUBSTEPS RK4 sub-steps
(:func:`~sqp_robust.tubes.continuous.branch_substeps`).  Where ∂g/∂θ is large against ġ,
ρ_τ is seconds long — the jumping leg's nominal plan: ġ = −530 N/s, ‖g_θ D‖ = 1.6 kN,
ρ_τ = 2.97 s for a 0.42 s push (docs/notes/2026-12-25-jumping-leg.md) — and the branch's
sub-steps are several times the plan's, on dynamics (a pinned leg folding past straight)
where RK4 at such steps diverges: the rows are NaN and no QP can be made, so the solver
cannot even move towards a transversal switch (the transversality row, eq. 10, is finite
and violated there).

The method's answer is that such a plan is not robust: first-order switch-time windows of
that width say nothing about the systems they stand for.  So, only where the uncapped
window is not finite, the window is evaluated with ρ_τ held at the largest width the plan
integrates at its own resolution,

    ρ_cap = MAX_BRANCH_SUBSTEPS · min(h_j, h_{j+1})      (h: the plan's sub-step of a mode)

(the ante and post rows, finite, with ∂ρ/∂z = 0 over the cap), and the switch's
guard-crossing row (:mod:`~sqp_robust.tubes.guard_crossing`) becomes the window's deficit

    κ (ρ_cap − ρ_τ) ≥ 0      [s],  derivative −κ ∂ρ_τ/∂z (exact, eq. 15's second order)

— violated, so a plan with a capped window is never ``solved``, and its linearisation points
the step towards a narrower window (a smaller ∂τ/∂θ).  Where the uncapped window is finite
nothing changes.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.simulation.trajectory import PlannedTrajectory
from sqp_robust.tubes.continuous import MAX_BRANCH_SUBSTEPS, CheckPoints


def window_cap(traj: PlannedTrajectory, j: int) -> float:
    """ρ_cap of switch j (module docstring)."""
    substeps = traj.layout.substeps
    h = min(float(traj.modes[j].dt), float(traj.modes[j + 1].dt)) / substeps
    return MAX_BRANCH_SUBSTEPS * h


def finite_points(*points: CheckPoints) -> bool:
    """Whether every state and sensitivity (and their z-tangents) of the points is finite."""
    for cp in points:
        for a in (cp.x, cp.theta, cp.at.x_z, cp.at.theta_z):
            if a is not None and not np.all(np.isfinite(a)):
                return False
    return True


def capped(cache: dict, j: int) -> Optional[float]:
    """ρ_cap when switch j's window was capped in this row pass (None otherwise)."""
    return cache.get(("window-capped", j))


def mark_capped(cache: dict, j: int, rho_cap: float) -> None:
    cache[("window-capped", j)] = rho_cap


def window_deficit(rho_tau: float, rho_tau_z: Optional[np.ndarray], rho_cap: float,
                   factor: float):
    """κ(ρ_cap − ρ_τ) and its z-derivative −κ ∂ρ_τ/∂z (None without it)."""
    value = factor * (rho_cap - rho_tau)
    return value, None if rho_tau_z is None else -factor * np.asarray(rho_tau_z, dtype=float)


__all__ = ["capped", "finite_points", "mark_capped", "window_cap", "window_deficit"]
