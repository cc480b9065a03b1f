"""Steps that see the constraints: a secant correction of the Gauss–Newton Hessian (issue 27).

The QP's Hessian is Gauss–Newton on the cost's least-squares residuals, H_GN = 2 JᵀJ / J_s.
The Hessian of the Lagrangian differs from it by the residuals' curvature and the rows'
curvature, Σ λ ∇²(c − ρ − β) (and the guards'): both invisible to H_GN.  Measured on
``slip_N30_guess`` (first-order tube, at its solution): on the null space of the active
constraints the smallest curvature of H_GN is 5.21 where the Lagrangian's (central
differences) is 2.24 — the first-order SQP then converges linearly at ≈ 0.57 per iteration
(40 iterations), and with the exact reduced curvature in 4 from a nearby start.

:class:`Curvature` corrects H_GN along the last step only.  From the structured secant
(Dennis, Martínez and Tapia) of the step s = Δz (scaled variables),

    y# = (2/J_s)(J_{k+1} − J_k)ᵀ r_{k+1} − (A_{k+1} − A_k)ᵀ λ,

(J the residual Jacobian, A the scaled constraint Jacobians, λ the QP's multipliers of the
step), the curvature error along s is μ = sᵀy#/sᵀs, and the next QP's Hessian is

    H = H_GN + μ ŝŝᵀ,   ŝ = s/‖s‖,

a negative μ bounded so that H stays positive definite (at least :data:`KEEP` of the
curvature H leaves along ŝ: the QP's step along ŝ at most 1/KEEP times the one without the
correction).  With KEEP = 0.1 the running SLIP of ``examples/`` oscillated along ŝ — a
10× longer step, then one back (8 of its 25 iterations at a converged cost); from
KEEP = 0.4 to 0.8 it takes 11–13 iterations (to a cheaper landing, the one Gauss–Newton
alone finds), and no other case of ``docs/contact-robust.md`` changes.  A
correction of rank one along the step, rather than a full quasi-Newton matrix: measured on
the same problems, damped BFGS and SR1 updates of the whole Lagrangian Hessian (indefinite
off the constraints' null space, so clipped or damped) took more iterations than
Gauss–Newton alone (``docs/contact-robust.md``, "Steps").  The first-order tube keeps
Gauss–Newton (``solver.hessian: "auto"``), so that its plans stay those of REFERENCE-COUNTS.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.problem.description import HESSIANS, Problem
from sqp_robust.solver.nlp import NLPValues

KEEP = 0.5       # a negative correction leaves at least this share of the curvature along ŝ


class Curvature:
    """The rank-one secant correction along the last step (module docstring)."""

    def __init__(self):
        self.direction: Optional[np.ndarray] = None    # ŝ
        self.mu = 0.0
        self.cost_scale = 1.0

    def corrected(self, H: np.ndarray, scaling) -> np.ndarray:
        """H + μ ŝŝᵀ (μ rescaled with the cost scale), positive definite: a negative μ is
        kept above −(1 − :data:`KEEP`)/(ŝᵀH⁻¹ŝ), where H + μŝŝᵀ would become singular."""
        if self.direction is None:
            return H
        s = self.direction
        mu = self.mu * self.cost_scale / scaling.cost
        if mu < 0:
            mu = max(mu, -(1.0 - KEEP) / float(s @ np.linalg.solve(H, s)))
        return H + mu * np.outer(s, s)

    def update(self, old: NLPValues, step, new: NLPValues, scaling) -> None:
        """The secant pair of the step from ``old`` to ``new`` (``step`` its Direction)."""
        if step.restoration or not (new.linearised and old.linearised):
            return
        v = scaling.variables
        s = (new.z - old.z) / v
        ss = float(s @ s)
        if not ss > 0:
            return
        A_eq = scaling.eq_rows[:, None] * new.guards_z * v
        A_in = scaling.in_rows[:, None] * new.tightened_z * v
        y = ((2.0 / scaling.cost) * ((new.residual_z - old.residual_z) * v).T @ new.residual
             - (A_eq - step.A_eq).T @ step.qp.dual_eq - (A_in - step.A_in).T @ step.qp.dual_in)
        if not np.all(np.isfinite(y)):
            return
        self.direction = s / np.sqrt(ss)
        self.mu = float(s @ y) / ss
        self.cost_scale = scaling.cost


def curvature_for(problem: Problem, formulation: str) -> Optional[Curvature]:
    """The correction the problem's ``solver.hessian`` asks for (``auto``: on the
    contact-robust tube of a robust solve with robust constraints; Gauss–Newton alone on the
    first-order tube and in nominal solves), or None."""
    choice = problem.solver.hessian
    if choice not in HESSIANS:
        raise ValueError(f"solver.hessian must be one of {', '.join(HESSIANS)}, got {choice!r}")
    if choice == "auto":
        contact_robust = (not problem.tube_options.first_order and formulation != "nominal"
                          and any(c.robust for c in problem.constraints))
        choice = "secant" if contact_robust else "gauss_newton"
    return Curvature() if choice == "secant" else None
