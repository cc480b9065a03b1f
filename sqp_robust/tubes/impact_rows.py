"""Rows on the impulse of every planned impact (issue 37; docs/contact-robust.md).

A plastic impact pins the landing feet with whatever impulse Λ that takes (PROBLEMS.md §3);
a real foot that lands with more tangential impulse than μΛ_n slides.  A transition's own
constraints c(y⁻, Λ(y⁻)) ≥ 0 (the quadruped's ``{foot}_impulse_z`` = Λ_z and
``{foot}_impact_slip_pos/neg`` = μΛ_z ± Λ_x, :class:`~sqp_robust.model.definition.Transition`)
are imposed at every planned switch, tightened by their tube.

A perturbed system hits the guard at τ + Δτ, Δτ = (∂τ/∂θ) Δθ (eq. 15), in the state
x⁻ + (Π⁻ + f⁻ ∂τ/∂θ) Δθ, so to first order

    Δc = c_y Y_θ Δθ,   Y_θ = ∂y⁻/∂θ = (Π⁻ + f⁻ ∂τ/∂θ,  Θ_u⁻,  S,  ∂τ/∂θ)

with Π⁻ the pre-impact sensitivity of the plan's last point in mode j (the reset's input,
eq. 13), and ρ_c = ‖c_y Y_θ D‖ (eq. 7).  ∂ρ_c/∂z uses c_yy, ∂Π⁻/∂z, ∂f⁻/∂z and the
z-derivative of ∂τ/∂θ (:func:`~sqp_robust.tubes.continuous.switch_time_tube`).  One row per
constraint and switch; it depends on mode j's last input and on the time steps of modes ≤ j.
The nominal formulation imposes the same rows untightened (c ≥ 0), as the between points.
With ``tube.second_order`` the row takes the back-off β = ½ max(0, −λ_min(Ĥ)) of the curvature
of the true system's c at each stencil sample's own impact (:mod:`sqp_robust.solver.backoff`).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from sqp_robust.simulation.trajectory import DecisionTangents, PlannedTrajectory
from sqp_robust.tubes.continuous import switch_time_tube
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass

IMPACT_KIND = "impact"


def impact_constraint_names(model, modes: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """Per planned switch j: the constraints of the transition modes[j] → modes[j+1]."""
    return tuple(model.transition(a, b).constraint_names for a, b in zip(modes, modes[1:]))


def _pre_impact(model, traj: PlannedTrajectory, j: int, want_z: bool):
    """y⁻ at switch j (mode j's last point, its last input) and, with ``want_z``, ∂y⁻/∂z."""
    mt = traj.modes[j]
    k = mt.t.shape[0] - 1
    y = model.stack(mt.x[k, -1], mt.inputs[k], traj.p, mt.t[k, -1])
    if not want_z:
        return mt, y, None
    u_z = DecisionTangents(traj.layout).input(j, k, model.n_u)
    y_z = np.concatenate([mt.x_z[k, -1], u_z, np.zeros((model.n_p, traj.layout.n_z)),
                          mt.t_z[k, -1][None]], axis=0)
    return mt, y, y_z


def impact_tubes(model, traj: PlannedTrajectory, j: int, uncertainty, derivatives: str):
    """c, ρ_c and (as ``derivatives`` asks: none / value / full) their z-derivatives of the
    constraints of switch j's transition at the planned impact.  Returns
    (value, radius, value_z, radius_z), each (n_c[, n_z]); radius zero without Θ."""
    a, b = traj.layout.modes[j], traj.layout.modes[j + 1]
    tr = model.transition(a, b)
    want_z = derivatives != "none"
    sens = traj.sensitivity is not None and traj.modes[j].theta is not None
    full = derivatives == "full" and sens and traj.modes[j].theta_z is not None
    mt, y, y_z = _pre_impact(model, traj, j, want_z)
    ev = tr.constraints(y, 2 if full else (1 if (want_z or sens) else 0))
    value = ev.value
    value_z = ev.jac @ y_z if want_z else None
    radius = np.zeros_like(value)
    radius_z = np.zeros_like(value_z) if want_z else None
    if not sens:
        return value, radius, value_z, radius_z
    dtau, _, dtau_z, _ = switch_time_tube(model, traj, j, uncertainty)
    f = model.mode(a).dynamics(y, 1 if full else 0)[0]
    k = mt.t.shape[0] - 1
    theta_u = None if mt.theta_u is None else mt.theta_u[k, -1]
    Y = _event_sensitivity(model, mt.theta[k, -1], theta_u, f.value, dtau,
                           traj.sensitivity.p_select)
    pi_c = ev.jac @ Y                                                   # (n_c, n_θ)
    radius = uncertainty.radius(pi_c)
    if full:
        Y_z = _event_sensitivity_z(model, mt.theta_z[k, -1],
                                   None if mt.theta_u_z is None else mt.theta_u_z[k, -1],
                                   f.value, f.jac @ y_z, dtau, dtau_z)
        pi_c_z = (np.einsum("cab,ap,bz->cpz", ev.hess, Y, y_z)
                  + np.einsum("ca,apz->cpz", ev.jac, Y_z))
        radius_z = uncertainty.radius_jacobian(pi_c, pi_c_z)
    return value, radius, value_z, radius_z


def _event_sensitivity(model, theta, theta_u, f, dtau, S) -> np.ndarray:
    """Y_θ = ∂y⁻/∂θ at the perturbed impact (module docstring), (n_y, n_θ)."""
    Y = np.zeros((model.n_y, dtau.size))
    Y[model.x_slice] = theta + np.outer(f, dtau)
    if theta_u is not None:
        Y[model.u_slice] = theta_u
    Y[model.p_slice] = S
    Y[model.t_index] = dtau
    return Y


def _event_sensitivity_z(model, theta_z, theta_u_z, f, f_z, dtau, dtau_z) -> np.ndarray:
    """∂Y_θ/∂z (n_y, n_θ, n_z)."""
    Y_z = np.zeros((model.n_y, dtau.size, dtau_z.shape[-1]))
    Y_z[model.x_slice] = (theta_z + np.einsum("iz,p->ipz", f_z, dtau)
                          + np.einsum("i,pz->ipz", f, dtau_z))
    if theta_u_z is not None:
        Y_z[model.u_slice] = theta_u_z
    Y_z[model.t_index] = dtau_z
    return Y_z


class ImpactRows(RowKind):
    """The constraints of every planned impact's transition (its impulse cone), tightened by
    their tube through the pre-impact sensitivity and the switch-time sensitivity."""

    name = IMPACT_KIND
    result_key = "check_points"

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        if not ctx.problem.tube_options.impact_cone:
            return []
        modes = ctx.problem.modes
        out = []
        for j, names in enumerate(impact_constraint_names(ctx.model, ctx.problem.mode_names)):
            out += [RowBlock(j, c, self.name, (modes[j].intervals - 1,), ctx.tightened)
                    for c in names]
        return out

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        out = []
        traj = rows.traj
        for j in sorted({b.mode_index for b in blocks}):
            names = [b.name for b in blocks if b.mode_index == j]
            tr = rows.model.transition(traj.layout.modes[j], traj.layout.modes[j + 1])
            value, radius, value_z, radius_z = impact_tubes(rows.model, traj, j,
                                                            rows.uncertainty, rows.derivatives)
            mt = traj.modes[j]
            t = mt.t[-1:, -1]
            for name in names:
                c = tr.constraint_names.index(name)
                out.append(PathConstraint(
                    mt.name, j, name, t, value[c:c + 1], radius[c:c + 1],
                    None if value_z is None else value_z[c][None],
                    None if radius_z is None else radius_z[c][None], kind=self.name,
                    intervals=np.array([mt.t.shape[0] - 1])))
        return out

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        """β of the row from ``grid_beta``: β of each of the transition's constraints from
        the stencil replay's values at its samples' own impacts (``solver.backoff``)."""
        names = ctx.problem.mode_names
        tr = ctx.model.transition(names[block.mode_index], names[block.mode_index + 1])
        return np.array([grid_beta[tr.constraint_names.index(block.name)]])
