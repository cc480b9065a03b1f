"""Transversality of every planned switch over the uncertainty set (paper eq. 10; issue 33).

A planned switch j happens where the guard g of the source mode reaches zero from above:
ġ = g_t + g_x fᵃ < 0 at the switch state (the denominator of the saltation matrix, eq. 10).
The plan's equality g(x⁻) = 0 is blind to ġ, so an optimiser may end at a *grazing* switch
(ġ → 0⁻): the plan is stationary, but a perturbed system near it does not cross its guard at
all (a missed liftoff or touchdown), and the first-order tubes — which divide by ġ — are
meaningless there.  This kind imposes, at each planned switch, the robust transversality row

    −ġ − ρ_ġ ≥ 0,   ρ_ġ = ‖ġ_θ D‖,   ġ_θ = ġ_x Θ⁻ + ġ_u Θ_u⁻ + ġ_p S        (eqs. 6–7 on ġ)

on the switch state (the source mode's last sub-step point, its last input): every system of
the first-order set crosses the guard, none grazes it (ε = 0: a plan on which the row binds
meets transversality only at ε = 0, and the solver reports it as not solved —
:func:`transversality_margins`).  It is a row of the contact-robust tube (``event_timing``);
the paper's first-order tube and the nominal formulation do not impose it.

Derivatives: ġ_y = g_ty + fᵃᵀ g_xy + g_x fᵃ_y from the generated second derivatives, so ∂ġ/∂z
= ġ_y y_z is exact; ∂ρ_ġ/∂z needs ∂ġ_y/∂y, i.e. the guard's third derivatives, which the
generated code does not hold: it is the central difference of the exact ġ_y over y
(:data:`FD_STEP` relative), contracted with y_z and Θ_z (the rest of ∂ġ_θ/∂z is exact).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.simulation.trajectory import PlannedTrajectory
from sqp_robust.tubes.continuous import _switch_side
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass

NAME = "guard_rate"            # the rows' constraint name (in the result: check_points)
FD_STEP = 1e-6                 # relative step of the central difference of ġ_y
REPORT_MARGIN = 1e-3           # binding: −ġ − ρ_ġ ≤ REPORT_MARGIN · (|ġ| + ρ_ġ)


def _rate_and_gradient(model: CompiledModel, scalar, mode: str, y: np.ndarray):
    """ċ = c_t + c_x fᵃ and ċ_y (n_y) at one point y of ``mode`` (inputs held) of a scalar
    function c of y (``scalar(y, order)`` → an Evaluation: the guard of a transition, a
    constraint of the mode); batched: y (…, n_y) → ċ (…,), ċ_y (…, n_y)."""
    xs, ti = model.x_slice, model.t_index
    g = scalar(y, 2)
    f, _ = model.mode(mode).dynamics(y, 1)
    if y.ndim == 1:
        rate = float(g.jac[ti] + g.jac[xs] @ f.value)
        grad = g.hess[ti] + f.value @ g.hess[xs] + g.jac[xs] @ f.jac
        return rate, grad
    g_x = g.jac[..., xs]
    rate = g.jac[..., ti] + np.einsum("...a,...a->...", g_x, f.value)
    grad = (g.hess[..., ti, :] + np.einsum("...a,...ab->...b", f.value, g.hess[..., xs, :])
            + np.einsum("...a,...ab->...b", g_x, f.jac))
    return rate, grad


def _gradient_jacobian(model: CompiledModel, scalar, mode: str, y: np.ndarray) -> np.ndarray:
    """∂ċ_y/∂y (n_y, n_y) by central differences of the exact ċ_y: all 2·n_y shifted points
    in one batched evaluation (:func:`gradient_jacobian_per_point` is the loop it replaces)."""
    h = FD_STEP * np.maximum(1.0, np.abs(y))
    shifts = np.diag(h)
    points = np.concatenate([y + shifts, y - shifts], axis=0)        # (2 n_y, n_y)
    _, grads = _rate_and_gradient(model, scalar, mode, points)
    return ((grads[:y.size] - grads[y.size:]) / (2 * h)[:, None]).T


def gradient_jacobian_per_point(model: CompiledModel, scalar, mode: str, y: np.ndarray
                                ) -> np.ndarray:
    """The reference of :func:`_gradient_jacobian`: one point at a time (2·n_y calls)."""
    out = np.empty((y.size, y.size))
    for a in range(y.size):
        h = FD_STEP * max(1.0, abs(y[a]))
        up, down = y.copy(), y.copy()
        up[a] += h
        down[a] -= h
        out[:, a] = (_rate_and_gradient(model, scalar, mode, up)[1]
                     - _rate_and_gradient(model, scalar, mode, down)[1]) / (2 * h)
    return out


def guard_rate_tube(model: CompiledModel, traj: PlannedTrajectory, j: int,
                    uncertainty: UncertaintySet, derivatives: str = "none"):
    """ġ of switch j, its tube ρ_ġ (module docstring) and, as asked, ∂ġ/∂z (``value``,
    ``full``) and ∂ρ_ġ/∂z (``full``).  Returns (ġ, ρ_ġ, ġ_z, ρ_z); ρ_ġ = 0 without Θ."""
    mt, _, st = _switch_side(model, traj, j, post=False)
    tr = model.transition(mt.name, traj.layout.modes[j + 1])
    return rate_tube(model, traj, st, mt.name, tr.guard, uncertainty, derivatives)


def rate_tube(model: CompiledModel, traj: PlannedTrajectory, st, mode: str, scalar,
              uncertainty: UncertaintySet, derivatives: str = "none"):
    """ċ of the scalar c (:func:`_rate_and_gradient`) at the point ``st`` (a batch of one,
    :func:`~sqp_robust.tubes.continuous._switch_side`) of ``mode``, its tube
    ρ_ċ = ‖ċ_θ D‖ (eqs. 6–7 on ċ) and, as asked, their z-derivatives (module docstring)."""
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    y = model.stack(st.x[0], st.u[0], traj.p, st.t[0])
    rate, grad = _rate_and_gradient(model, scalar, mode, y)
    rate_z = rho_z = None
    y_z = None
    if derivatives != "none":
        y_z = np.concatenate([st.x_z[0], st.u_z[0], np.zeros((model.n_p, traj.layout.n_z)),
                              st.t_z[0][None]], axis=0)
        rate_z = grad @ y_z
    if st.theta is None:
        return rate, 0.0, rate_z, None if rate_z is None else np.zeros_like(rate_z)
    Sel = traj.sensitivity.p_select
    theta, Pu = st.theta[0], None if st.theta_u is None else st.theta_u[0]
    rate_theta = grad[xs] @ theta + grad[ps] @ Sel + (0.0 if Pu is None else grad[us] @ Pu)
    rho = float(uncertainty.radius(rate_theta))
    if derivatives == "full" and st.theta_z is not None:
        grad_z = _gradient_jacobian(model, scalar, mode, y) @ y_z              # (n_y, n_z)
        theta_z = (np.einsum("az,ap->pz", grad_z[xs], theta)
                   + np.einsum("a,apz->pz", grad[xs], st.theta_z[0])
                   + np.einsum("az,ap->pz", grad_z[ps], Sel))
        if Pu is not None:
            theta_z = theta_z + (np.einsum("az,ap->pz", grad_z[us], Pu)
                                 + np.einsum("a,apz->pz", grad[us], st.theta_u_z[0]))
        rho_z = uncertainty.radius_jacobian(rate_theta, theta_z)
    elif rate_z is not None:
        rho_z = np.zeros_like(rate_z)
    return rate, rho, rate_z, rho_z


def transversality_margins(model: CompiledModel, traj: PlannedTrajectory,
                           uncertainty: UncertaintySet) -> list[tuple[float, float]]:
    """(ġ, ρ_ġ) of every planned switch of a simulated plan (with its Θ)."""
    return [guard_rate_tube(model, traj, j, uncertainty)[:2]
            for j in range(len(traj.switches))]


def grazes(rate: float, rho: float) -> bool:
    """The switch meets transversality only at ε = 0: −ġ − ρ_ġ within REPORT_MARGIN of 0."""
    return -rate - rho <= REPORT_MARGIN * (abs(rate) + rho)


def switch_blocks(ctx: RowContext, name: str, kind: str) -> list[RowBlock]:
    """One row per planned switch, on the source mode's last interval, in the contact-robust
    tube's robust formulations (``event_timing``); none otherwise."""
    problem = ctx.problem
    if not (ctx.tightened and problem.tube_options.event_timing):
        return []
    return [RowBlock(j, name, kind, (problem.modes[j].intervals - 1,), True)
            for j in range(len(problem.modes) - 1)]


class GuardRate(RowKind):
    """−ġ − ρ_ġ ≥ 0 at every planned switch (contact-robust tube; module docstring)."""

    name = "transversality"
    result_key = "check_points"
    scales_radius = False

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        return switch_blocks(ctx, NAME, self.name)

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        out = []
        for b in blocks:
            rate, rho, rate_z, rho_z = guard_rate_tube(rows.model, rows.traj, b.mode_index,
                                                       rows.uncertainty, rows.derivatives)
            mt = rows.traj.modes[b.mode_index]
            out.append(PathConstraint(
                mt.name, b.mode_index, NAME, np.array([mt.t[-1, -1]]), np.array([-rate]),
                np.array([rho]), None if rate_z is None else -rate_z[None],
                None if rho_z is None else rho_z[None], kind=self.name,
                intervals=np.array([b.intervals[0]])))
        return out


__all__ = ["GuardRate", "guard_rate_tube", "rate_tube", "switch_blocks", "transversality_margins", "grazes",
           "NAME"]
