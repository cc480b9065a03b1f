"""Sensitivity tubes around constraints (paper eqs. 6–7) and their derivatives.

For a scalar constraint c(x, u, p, t) ≥ 0 the first-order deviation under Δp is Π_c Δp with
Π_c = ∂c/∂x Π + ∂c/∂p (eq. 6).  Its worst case over the uncertainty set is the tube radius

* ``ellipsoid`` — E = {Σ (Δp_i/Δp_max,i)² ≤ 1}:  ρ_c = ‖Π_c diag(Δp_max)‖₂  (eq. 7, W = diag(Δp_max²)),
* ``box`` — |Δp_i| ≤ Δp_max,i:                  ρ_c = Σ_i |Π_c,i| Δp_max,i.

The SQP linearises c − ρ_c, so ∂ρ_c/∂z is needed: (Π_c D)(∂Π_c/∂z D)ᵀ / ρ_c for the ellipsoid
(D = diag(Δp_max)), Σ_i sign(Π_c,i) Δp_max,i ∂Π_c,i/∂z for the box.  ∂Π_c/∂z uses the
second derivatives of c and the second-order sensitivities ∂Π/∂z of the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.kernels import kkt_solver
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.simulation.trajectory import DecisionTangents, ModeTrajectory, PlannedTrajectory


def constraint_sensitivity(c_jac: np.ndarray, theta: np.ndarray, p_select: np.ndarray,
                           model: CompiledModel, theta_u: Optional[np.ndarray] = None
                           ) -> np.ndarray:
    """Π_c = c_x Θ + c_u Θ_u + c_p S (eq. 6; Θ_u = ∂u/∂θ under feedback, else absent)
    for a batch: c_jac (…, n_c, n_y), Θ (…, n_x, n_θ), Θ_u (…, n_u, n_θ)."""
    out = c_jac[..., model.x_slice] @ theta + c_jac[..., model.p_slice] @ p_select
    if theta_u is not None:
        out = out + c_jac[..., model.u_slice] @ theta_u
    return out


@dataclass(frozen=True)
class PathConstraint:
    """One constraint of one planned mode, over all its sub-step points (interval-major).

    ``value``, ``radius`` (n_pts,), and with derivatives ``value_z``, ``radius_z`` (n_pts, n_z).
    """

    mode: str
    mode_index: int
    name: str
    t: np.ndarray
    value: np.ndarray
    radius: np.ndarray
    value_z: Optional[np.ndarray] = None
    radius_z: Optional[np.ndarray] = None
    kind: str = "constraint"        # or "input": an input tube (name = the input's name)
    # extra check points (sqp_robust.tubes.continuous): the interval of the mode whose input
    # and time step each point depends on last (causal structure of the QP rows), per point
    intervals: Optional[np.ndarray] = None
    # screened kinds (sqp_robust.tubes.rows): which points carry exact derivatives (the
    # others are interpolated); None: every point
    exact: Optional[np.ndarray] = None


def _point_y_and_tangent(model: CompiledModel, traj: PlannedTrajectory, mt: ModeTrajectory,
                         want_z: bool):
    """y at every sub-step point of a mode (n_pts, n_y) and its z-tangent (n_pts, n_y, n_z)."""
    N, P = mt.t.shape
    u = traj.point_inputs(mt.index).reshape(N * P, model.n_u)
    x = mt.x.reshape(N * P, model.n_x)
    y = model.stack(x, u, traj.p, mt.t.reshape(-1))
    if not want_z:
        return y, None
    n_z = traj.layout.n_z
    tan = DecisionTangents(traj.layout)
    u_z = np.stack([tan.input(mt.index, k, model.n_u) for k in range(N)])      # (N, n_u, n_z)
    u_z = np.repeat(u_z[:, None], P, axis=1).reshape(N * P, model.n_u, n_z)
    y_z = np.concatenate([mt.x_z.reshape(N * P, model.n_x, n_z), u_z,
                          np.zeros((N * P, model.n_p, n_z)),
                          mt.t_z.reshape(N * P, 1, n_z)], axis=1)
    return y, y_z


def _points(a: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """(N, S+1, …) → (N·(S+1), …)."""
    return None if a is None else a.reshape((-1,) + a.shape[2:])


def _constraint_sensitivity_tangent(model: CompiledModel, c_hess, c_jac, y_z, theta, theta_u,
                                    S, theta_z, theta_u_z) -> np.ndarray:
    """∂Π_c/∂z (n, n_c, n_θ, n_z) = Σ_b (Σ_a c_yy,ba ∂y_a/∂θ) y_z,b + c_x Θ_z (+ c_u Θ_u,z).

    ∂y/∂θ = (Θ, Θ_u, S, 0) has n_θ columns and y_z has n_z, so the Hessian is contracted with
    ∂y/∂θ first (c_yy is symmetric), as batched matmuls."""
    n, n_y = y_z.shape[0], model.n_y
    theta_y = np.zeros((n, n_y, theta.shape[-1]))
    theta_y[:, model.x_slice] = theta
    theta_y[:, model.p_slice] = S
    if theta_u is not None:
        theta_y[:, model.u_slice] = theta_u
    HP = c_hess @ theta_y[:, None]                                  # (n, n_c, n_y, n_θ)
    out = np.swapaxes(HP, -1, -2) @ y_z[:, None]                    # (n, n_c, n_θ, n_z)
    tangents = [(model.x_slice, theta_z)]
    if theta_u is not None:
        tangents.append((model.u_slice, theta_u_z))
    for part, d in tangents:
        out = out + (c_jac[:, :, part] @ d.reshape(n, d.shape[1], -1)).reshape(out.shape)
    return out


def _second_order_forces(mode, y, order: int):
    """The contact forces λ(y) with their first and second derivatives by the compiled KKT
    derivatives (``kernels.kkt_solver``, as the planned simulation's stage evaluations), for
    a Lagrangian mode with contacts at ``order`` 2; None otherwise (``mode.constraints``
    then solves the KKT system by NumPy, the reference; orders 0 and 1 always do)."""
    kkt = kkt_solver() if order == 2 and mode.contacts else None
    return None if kkt is None else mode.dynamics(y, 2, kkt)[1]


def constraint_tubes(model: CompiledModel, mode_name: str, names: Sequence[str], y, y_z,
                     theta, theta_z, theta_u, theta_u_z, p_select, uncertainty: UncertaintySet,
                     derivatives: str = "none"):
    """c, ρ_c (eqs. 6–7) and their z-derivatives of the named constraints of one mode at a
    batch of points: y (n, n_y) with tangent y_z (n, n_y, n_z), Θ (n, n_x, n_θ) with ∂Θ/∂z,
    Θ_u (n, n_u, n_θ) under feedback (else None).  Returns (value, radius, value_z, radius_z),
    each (n, n_c[, n_z]); radii are zero without Θ, derivatives None unless asked for."""
    mode = model.mode(mode_name)
    idx = [mode.constraint_names.index(c) for c in names]
    want_z = derivatives != "none"
    want_rho_z = derivatives == "full" and theta is not None
    order = 2 if want_rho_z else (1 if (want_z or theta is not None) else 0)
    ev = mode.constraints(y, order, _second_order_forces(mode, y, order))
    value = ev.value[:, idx]
    value_z = None if not want_z else ev.jac[:, idx] @ y_z
    radius = np.zeros_like(value)
    radius_z = None if not want_z else np.zeros_like(value_z)
    if theta is not None:
        c_jac = ev.jac[:, idx]
        pi_c = constraint_sensitivity(c_jac, theta, p_select, model, theta_u)
        radius = uncertainty.radius(pi_c)
        if want_rho_z:
            pi_c_z = _constraint_sensitivity_tangent(model, ev.hess[:, idx], c_jac, y_z, theta,
                                                     theta_u, p_select, theta_z, theta_u_z)
            radius_z = uncertainty.radius_jacobian(pi_c, pi_c_z)
    return value, radius, value_z, radius_z


def evaluate_path_constraints(model: CompiledModel, traj: PlannedTrajectory,
                              selected: Sequence[tuple[str, str]], uncertainty: UncertaintySet,
                              derivatives: str = "none") -> list[PathConstraint]:
    """Values, tube radii and (optionally) their z-derivatives of the selected constraints.

    ``selected`` lists (mode, constraint name); ``derivatives`` is ``"none"``, ``"value"``
    (∂c/∂z only, ρ frozen — the zero-order variant) or ``"full"`` (∂c/∂z and ∂ρ/∂z).
    Radii need the trajectory's sensitivity Θ; without it they are zero.  Under feedback the
    input's own sensitivity Θ_u enters Π_c through c_u (a contact force depends on the input).
    """
    out = []
    S = None if traj.sensitivity is None else traj.sensitivity.p_select
    for mt in traj.modes:
        names = [c for m, c in selected if m == mt.name]
        if not names:
            continue
        y, y_z = _point_y_and_tangent(model, traj, mt, derivatives != "none")
        value, radius, value_z, radius_z = constraint_tubes(
            model, mt.name, names, y, y_z, _points(mt.theta), _points(mt.theta_z),
            _points(mt.theta_u), _points(mt.theta_u_z), S, uncertainty, derivatives)
        t = mt.t.reshape(-1)
        for j, name in enumerate(names):
            out.append(PathConstraint(
                mt.name, mt.index, name, t, value[:, j], radius[:, j],
                None if value_z is None else value_z[:, j],
                None if radius_z is None else radius_z[:, j]))
    return out


def evaluate_input_tubes(model: CompiledModel, traj: PlannedTrajectory,
                         uncertainty: UncertaintySet, derivatives: str = "none"
                         ) -> list[PathConstraint]:
    """Input tubes under feedback (paper ref. [17]): for every mode and input j, the
    feed-forward input u_ff,j and the radius ρ_u,j = ‖Θ_u,j D‖ of the applied input
    u = u_ff + K(x_ref − x) at every sampling instant (sub-step points s < S)."""
    out = []
    for mt in traj.modes:
        if mt.theta_u is None:
            continue
        N, P1 = mt.t.shape
        theta_u = mt.theta_u[:, :-1].reshape((-1,) + mt.theta_u.shape[2:])   # (n, n_u, n_θ)
        radius = uncertainty.radius(theta_u)
        radius_z = None
        if derivatives == "full":
            radius_z = uncertainty.radius_jacobian(
                theta_u, mt.theta_u_z[:, :-1].reshape((-1,) + mt.theta_u_z.shape[2:]))
        value = np.repeat(mt.inputs, P1 - 1, axis=0)
        value_z = None
        if derivatives != "none":
            tan = DecisionTangents(traj.layout)
            value_z = np.repeat(np.stack([tan.input(mt.index, k, model.n_u) for k in range(N)]),
                                P1 - 1, axis=0)                              # (n, n_u, n_z)
        t = mt.t[:, :-1].reshape(-1)
        for j, name in enumerate(model.input_names):
            out.append(PathConstraint(
                mt.name, mt.index, name, t, value[:, j], radius[:, j],
                None if value_z is None else value_z[:, j],
                None if radius_z is None else (radius_z[:, j] if derivatives == "full"
                                               else np.zeros_like(value_z[:, j])),
                kind="input"))
    return out
