"""Feedback gains for closed-loop tubes: u = u_ff + K (x_ref − x) (paper eqs. 2, 4).

The law is sampled at every RK4 sub-step point and held over the sub-step (a digital tracking
controller at the sub-step rate).  Gains are either given per mode or computed as a
time-varying discrete LQR along the current nominal trajectory: the Jacobians A, B of every
RK4 sub-step map, the saltation matrix at every planned switch (Remark 2) carrying the
Riccati matrix backwards across it.  The gains are recomputed at every SQP iteration and are
*not* differentiated in the decision variables: within one QP they are constants, so the
closed-loop tubes and their derivatives are exact for the gains in use (documented choice).
"""

from __future__ import annotations

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import FeedbackSpec
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.simulation.flow import rk4_step
from sqp_robust.simulation.reset import sensitivity_reset
from sqp_robust.simulation.trajectory import PlannedTrajectory


def constant_gains(model: CompiledModel, layout: PlanLayout, spec: FeedbackSpec
                   ) -> list[np.ndarray]:
    """Given gains K per mode broadcast to (N, S, n_u, n_x); zero where none is given."""
    out = []
    for name, N in zip(layout.modes, layout.intervals):
        K = spec.gain_of(name)
        K = np.zeros((model.n_u, model.n_x)) if K is None else np.asarray(K, dtype=float)
        out.append(np.broadcast_to(K, (N, layout.substeps, model.n_u, model.n_x)).copy())
    return out


def substep_jacobians(model: CompiledModel, traj: PlannedTrajectory):
    """A_{k,s} = ∂x_{s+1}/∂x_s and B_{k,s} = ∂x_{s+1}/∂u_k of every RK4 sub-step, per mode."""
    n_x, n_u = model.n_x, model.n_u
    seed_x = np.hstack([np.eye(n_x), np.zeros((n_x, n_u))])
    seed_u = np.hstack([np.zeros((n_u, n_x)), np.eye(n_u)])
    zero = np.zeros(n_x + n_u)
    out = []
    for mt in traj.modes:
        mode = model.mode(mt.name)
        N, P1 = mt.t.shape
        h = mt.dt / (P1 - 1)
        AB = np.empty((N, P1 - 1, n_x, n_x + n_u))
        for k in range(N):
            for s in range(P1 - 1):
                _, _, jac, _ = rk4_step(mode, model, mt.x[k, s], None, seed_x, None,
                                        mt.inputs[k], seed_u, traj.p, mt.t[k, s], zero, h, zero)
                AB[k, s] = jac
        out.append((AB[..., :n_x], AB[..., n_x:]))
    return out


def lqr_gains(model: CompiledModel, traj: PlannedTrajectory, spec: FeedbackSpec,
              terminal_weights: np.ndarray) -> list[np.ndarray]:
    """Time-varying discrete LQR along ``traj``: K_{k,s} per mode (N, S, n_u, n_x).

    Stage cost h (xᵀQx + uᵀRu) per sub-step of length h; terminal cost diag(Q + Q_terminal);
    across a planned switch the cost-to-go is pulled back through the saltation matrix,
    P⁻ = Ξᵀ P⁺ Ξ.
    """
    Q, R = np.diag(spec.state_weights), np.diag(spec.input_weights)
    jacobians = substep_jacobians(model, traj)
    P = np.diag(spec.state_weights + terminal_weights)
    gains = [None] * len(traj.modes)
    n_x, n_p = model.n_x, model.n_p
    for i in range(len(traj.modes) - 1, -1, -1):
        mt = traj.modes[i]
        A, B = jacobians[i]
        N, S = A.shape[:2]
        h = mt.dt / S
        K_mode = np.empty((N, S, model.n_u, n_x))
        for k in range(N - 1, -1, -1):
            for s in range(S - 1, -1, -1):
                a, b = A[k, s], B[k, s]
                K = np.linalg.solve(h * R + b.T @ P @ b, b.T @ P @ a)
                P = h * Q + a.T @ P @ (a - b @ K)
                P = 0.5 * (P + P.T)
                K_mode[k, s] = K
        gains[i] = K_mode
        if i > 0:
            sw = traj.switches[i - 1]
            prev = traj.modes[i - 1]
            salt = sensitivity_reset(model, sw.transition, sw.x_minus, prev.inputs[-1],
                                     mt.inputs[0], traj.p, mt.t[0, 0], np.zeros((n_x, 1)),
                                     np.zeros((n_p, 1)))[6]
            P = salt.T @ P @ salt
    return gains


def feedback_gains(model: CompiledModel, traj: PlannedTrajectory, spec: FeedbackSpec,
                   terminal_weights: np.ndarray) -> list[np.ndarray]:
    """The gains of ``spec`` for the plan of ``traj`` (constant, or LQR along it).

    The law is switched off for the first sub-step after every planned switch (a one-sub-step
    contact-detection latency): sampled exactly at the event, the input would depend on which
    side of the switch the perturbed state is, and the closed-loop trajectory would not be
    differentiable in p there, so eq. 13 would not describe it.
    """
    gains = lqr_gains(model, traj, spec, terminal_weights) if spec.kind == "lqr" \
        else constant_gains(model, traj.layout, spec)
    for K in gains[1:]:
        K[0, 0] = 0.0
    return gains
