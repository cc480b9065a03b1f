"""Every system of the set crosses each planned guard within its timing window (eq. 10; issue 33).

The transversality row (:mod:`sqp_robust.tubes.transversality`) makes ġ robustly negative at
the planned switch *instant*.  That is a first-order statement: a system of the set reaches
the switch state's guard value g = δ, |δ| ≤ ρ_g, and is said to cross it at τ + Δτ,
Δτ = −δ/ġ (eq. 15, |Δτ| ≤ ρ_τ = ρ_g/|ġ|).  On the true system a late system keeps following
the ante-event dynamics under the ante mode's last input (the replay's input rule, eqs. 18–19)
and ġ changes along the way.  If the guard curves back up on that branch — a leg force
F = k(ℓ₀ − z) + a under a held actuator rate ȧ = u while the mass decelerates, F̈ = −k z̈ > 0 —
a late system may never reach g = 0: a missed switch that every first-order row, and every
back-off of the path constraints, is blind to (examples/clutched_leg_hopper: 501/1000).

This kind imposes, at each planned switch j, that the guard has been crossed by every system of
the first-order set at the end of the event-timing window, on the extended ante branch
(eqs. 18–20) at T = τ + κ ρ_τ:

    −g(x_ext(T)) − ρ_g(T) ≥ 0,   ρ_g(T) = ‖(g_x Π_ext(T) + g_p S + g_u Θ_u) D‖       (eqs. 6–7)

with the branch's own sensitivity Π_ext (eq. 19).  κ = :data:`WINDOW_FACTOR` = 2 is the least
conservative single check time: for a guard that is quadratic along the branch,
g(τ + t) = δ + ġt + ½at² (a > 0), every δ ≤ ρ_g reaches 0 iff ġ² ≥ 2aρ_g, and the row at
t = κρ_g/|ġ| reads ġ² ≥ aρ_g κ²/(2(κ − 1)), whose factor κ²/(2(κ − 1)) is smallest (= 2: the
exact condition) at κ = 2.  Where the guard does not curve back (a ≤ 0: a falling foot, a
linear guard) the row holds with the margin ρ_g and never binds.

Beyond first order in p (the row is linear in Δp at T), the row takes a second-order back-off
β like every other tightened row (:mod:`sqp_robust.solver.backoff`): the plan re-simulated at
the stencil's parameters p_n + s·Δp (and, for the tube check, at the set's boundary samples),
each sample's own ante branch to the same T, gives c(s) = −g(x_ext(T; s)) — exactly the guard
value a system that has not switched by τ has at T in the replay — and β the stencil's
curvature or, with the boundary samples, how far a sample falls below the first-order tube
(:func:`crossing_backoff`).

Derivatives are exact: T, x_ext and Π_ext are :data:`STEPS` RK4 steps from the switch state
over κρ_τ (a window can be long: ρ_τ = ρ_g/|ġ| grows as ġ → 0) with their z-tangents (:func:`sqp_robust.tubes.continuous.partial_steps`, ∂ρ_τ/∂z
from :func:`~sqp_robust.tubes.continuous.switch_time_tube`), the guard's first and second
derivatives come from the generated code.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import UncertaintySet, uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.simulation.trajectory import PlannedTrajectory
from sqp_robust.tubes.continuous import (PointStates, _switch_side, partial_steps,
                                          sub_stepped_branch, switch_time_tube)
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass
from sqp_robust.tubes.transversality import switch_blocks
from sqp_robust.tubes.window_cap import capped, mark_capped, window_cap, window_deficit

NAME = "guard_crossed"         # the rows' constraint name (in the result: check_points)
WINDOW_FACTOR = 2.0            # κ: the check time τ + κρ_τ (module docstring)
STEPS = 8                      # RK4 steps of the branch to T (a fixed number: smooth in z)


def crossing_point(model: CompiledModel, traj: PlannedTrajectory, j: int,
                   uncertainty: UncertaintySet, tangents: bool):
    """The extended ante branch of switch j at T = τ + κρ_τ: (start, x, Π, x_z, Π_z, h_z)
    with the branch's start point (a batch of one), its state and sensitivity at T and, with
    ``tangents``, their z-derivatives and ∂(T − τ)/∂z (None otherwise)."""
    _, rho_tau, _, rho_tau_z = switch_time_tube(model, traj, j, uncertainty)
    mt, _, start = _switch_side(model, traj, j, post=False)
    tangents = tangents and start.x_z is not None
    if not tangents:
        start = replace(start, x_z=None, theta_z=None, u_z=None, t_z=None, theta_u_z=None)
    h = np.array([WINDOW_FACTOR * rho_tau])
    h_z = None
    if tangents:
        rz = rho_tau_z if rho_tau_z is not None else np.zeros(traj.layout.n_z)
        h_z = WINDOW_FACTOR * np.asarray(rz, dtype=float)[None]
    at = sub_stepped_branch(model, mt.name, start, traj.p, traj.sensitivity.p_select, h, h_z,
                            STEPS)
    return mt, start, h, at.x, at.theta, at.x_z, at.theta_z, h_z


def guard_crossing_tube(model: CompiledModel, traj: PlannedTrajectory, j: int,
                        uncertainty: UncertaintySet, derivatives: str = "none"):
    """g at τ + κρ_τ on switch j's extended ante branch, its tube ρ_g (module docstring)
    and, as asked, ∂g/∂z (``value``, ``full``) and ∂ρ_g/∂z (``full``; zero for ``value``).
    Returns (g, ρ_g, g_z, ρ_z, T)."""
    want = derivatives != "none"
    mt, start, h, x, P, x_z, P_z, h_z = crossing_point(model, traj, j, uncertainty, want)
    tr = model.transition(mt.name, traj.layout.modes[j + 1])
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    t = float(start.t[0] + h[0])
    y = model.stack(x[0], start.u[0], traj.p, t)
    g = tr.guard(y, 2 if derivatives == "full" else 1)
    Sel, Pu = traj.sensitivity.p_select, None if start.theta_u is None else start.theta_u[0]
    g_theta = g.jac[xs] @ P[0] + g.jac[ps] @ Sel + (0.0 if Pu is None else g.jac[us] @ Pu)
    rho = float(uncertainty.radius(g_theta))
    value_z = rho_z = None
    if want and x_z is not None:
        y_z = np.concatenate([x_z[0], start.u_z[0], np.zeros((model.n_p, traj.layout.n_z)),
                              (start.t_z[0] + h_z[0])[None]], axis=0)
        value_z = g.jac @ y_z
        rho_z = np.zeros_like(value_z)
        if derivatives == "full" and P_z is not None:
            gy_z = g.hess @ y_z                                          # (n_y, n_z)
            theta_z = (np.einsum("az,ap->pz", gy_z[xs], P[0])
                       + np.einsum("a,apz->pz", g.jac[xs], P_z[0])
                       + np.einsum("az,ap->pz", gy_z[ps], Sel))
            if Pu is not None:
                theta_z = theta_z + (np.einsum("az,ap->pz", gy_z[us], Pu)
                                     + np.einsum("a,apz->pz", g.jac[us],
                                                 start.theta_u_z[0]))
            rho_z = uncertainty.radius_jacobian(g_theta, theta_z)
    return float(g.value.reshape(-1)[0]), rho, value_z, rho_z, t


def _switch_states(model: CompiledModel, problem: Problem, z: np.ndarray, P: np.ndarray):
    """Per planned switch j, (x, u, t) of every sample (rows of P) at the end of mode j: the
    plan's RK4 sub-steps (:func:`~sqp_robust.tubes.continuous.partial_steps`, the planned
    simulation's arithmetic) batched over the samples, the planned resets between modes."""
    layout = plan_layout(problem)
    inputs, dts = layout.unpack(z)
    n, S = len(P), layout.substeps
    x, t = np.repeat(np.asarray(problem.x0, dtype=float)[None], n, axis=0), np.zeros(n)
    out = []
    for i in range(len(problem.modes) - 1):
        h = np.full(n, dts[i] / S)
        for u_k in inputs[i]:
            u = np.repeat(u_k[None], n, axis=0)
            for _ in range(S):
                x = partial_steps(model, layout.modes[i], PointStates(x, None, u, t), P, None,
                                  h)[0]
                t = t + h
        out.append((x, u, t))
        tr = model.transition(layout.modes[i], layout.modes[i + 1])
        x = tr.reset(model.stack(x, u, P, t), 0).value
    return out


def crossing_samples(problem: Problem, z: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """c(s) = −g at T = τ + κρ_τ (ρ_τ of the plan at p_n) on each sample's own extended ante
    branch, the plan re-simulated at p_n + s·Δp for every row of ``offsets``: (n_samples,
    n_switches).  All samples are one batch of RK4 steps."""
    model = problem.compiled_model()
    layout = plan_layout(problem)
    sensitivity, uncertainty = uncertainty_of(problem, model)
    nominal = simulate_plan(model, layout, problem.x0, problem.p_nominal, z,
                            sensitivity=sensitivity)
    P = problem.p_nominal + np.asarray(offsets, dtype=float) * problem.delta_max
    out = np.empty((len(P), len(problem.modes) - 1))
    for j, (x, u, t) in enumerate(_switch_states(model, problem, z, P)):
        h = WINDOW_FACTOR * switch_time_tube(model, nominal, j, uncertainty)[1] / STEPS
        at = PointStates(x, None, u, t)
        for _ in range(STEPS):
            x = partial_steps(model, layout.modes[j], at, P, None, np.full(len(P), h))[0]
            at = replace(at, x=x, t=at.t + h)
        tr = model.transition(layout.modes[j], layout.modes[j + 1])
        out[:, j] = -tr.guard(model.stack(at.x, at.u, P, at.t), 0).value.reshape(-1)
    return out


def crossing_backoff(problem: Problem, z: np.ndarray, eps: float, backoff_of_values) -> dict:
    """β {(switch j, NAME, kind): (1,)} of every crossing row from its values at the samples
    (:func:`crossing_samples`); ``backoff_of_values(values)`` (n_samples, n_switches) →
    β (n_switches,) is the back-off's rule (:mod:`sqp_robust.solver.backoff`: the stencil's
    curvature, or with the boundary samples the shortfall below the first-order tube), called
    with the stencil's offsets at half-width ``eps`` first."""
    if problem.feedback is not None or not (problem.tube_options.event_timing
                                            and len(problem.modes) > 1):
        return {}
    beta = backoff_of_values(lambda offsets: crossing_samples(problem, z, offsets))
    return {(j, NAME, GuardCrossed.name): np.array([float(b)]) for j, b in enumerate(beta)}


class GuardCrossed(RowKind):
    """−g − ρ_g ≥ 0 at τ + κρ_τ on every planned switch's extended ante branch
    (contact-robust tube; module docstring)."""

    name = "crossing"
    result_key = "check_points"
    scales_radius = False

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        return switch_blocks(ctx, NAME, self.name)

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        if rows.traj.sensitivity is None:
            return []
        out = []
        for b in blocks:
            g, rho, g_z, rho_z, t = guard_crossing_tube(rows.model, rows.traj, b.mode_index,
                                                        rows.uncertainty, rows.derivatives)
            cap = capped(rows.cache, b.mode_index)
            if cap is None and not all(a is None or np.all(np.isfinite(a))
                                       for a in (g, rho, g_z, rho_z)):
                cap = window_cap(rows.traj, b.mode_index)
                mark_capped(rows.cache, b.mode_index, cap)
            if cap is not None:
                g, rho, g_z, rho_z, t = _deficit_row(rows, b.mode_index, cap)
            mt = rows.traj.modes[b.mode_index]
            out.append(PathConstraint(
                mt.name, b.mode_index, NAME, np.array([t]), np.array([-g]), np.array([rho]),
                None if g_z is None else -g_z[None], None if rho_z is None else rho_z[None],
                kind=self.name, intervals=np.array([b.intervals[0]])))
        return out

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext):
        """None from the replay's grid: the row's β comes from :func:`crossing_backoff`."""
        return None


def _deficit_row(rows: RowPass, j: int, cap: float):
    """The row of a capped window (:mod:`sqp_robust.tubes.window_cap`) in the form of
    :func:`guard_crossing_tube`'s result: "g" = −κ(ρ_cap − ρ_τ), no tube, at τ + κρ_cap."""
    _, rho_tau, _, rho_tau_z = switch_time_tube(rows.model, rows.traj, j, rows.uncertainty)
    if rows.derivatives != "none" and rho_tau_z is None:
        rho_tau_z = np.zeros(rows.traj.layout.n_z)
    value, value_z = window_deficit(rho_tau, None if rows.derivatives == "none" else rho_tau_z,
                                    cap, WINDOW_FACTOR)
    zero_z = None if value_z is None else np.zeros_like(value_z)
    tau = float(rows.traj.modes[j].t[-1, -1])
    return -value, 0.0, None if value_z is None else -value_z, zero_z, tau + WINDOW_FACTOR * cap


__all__ = ["GuardCrossed", "guard_crossing_tube", "crossing_point", "crossing_samples",
           "crossing_backoff", "NAME", "WINDOW_FACTOR"]
