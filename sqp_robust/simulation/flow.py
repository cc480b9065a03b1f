"""One RK4 step of x, Θ (eq. 4) and their z-tangents with the input held: running RK4 on the
variational system is exactly the derivative of the discrete step map (explicit Runge–Kutta
methods commute with differentiation)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledMode, CompiledModel, Evaluation

RK4_NODES = (0.0, 0.5, 0.5, 1.0)


RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)

# the same RK4 as (nodes, A, weights) for the compiled kernels' batched step
# (ModeKernels.rk_step: the replays' RK4 and the back-offs' sample steps)
RK4_TABLEAU = (np.asarray(RK4_NODES, dtype=float),
               np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
               np.asarray(RK4_WEIGHTS, dtype=float) / 6.0)


def derivative_order(sensitivity: bool, tangents: bool, sensitivity_tangents: bool) -> int:
    """The one rule for how many derivatives of the model functions a pass needs: second
    derivatives for ∂Θ/∂z, first for Θ or ∂x/∂z, none for x alone."""
    if sensitivity and sensitivity_tangents:
        return 2
    return 1 if (sensitivity or tangents) else 0


def _axpy(a, c: float, d):
    return a.axpy(c, d) if isinstance(a, FlowState) else a + c * d


@dataclass(frozen=True)
class FlowState:
    """x, Θ = ∂x/∂θ and their z-derivatives at one instant (absent parts are None)."""

    x: np.ndarray
    theta: Optional[np.ndarray] = None      # (n_x, n_θ)
    x_z: Optional[np.ndarray] = None        # (n_x, n_z)
    theta_z: Optional[np.ndarray] = None    # (n_x, n_θ, n_z)

    def axpy(self, c: float, d: "FlowState") -> "FlowState":
        """self + c·d, part by part."""
        return FlowState(*[None if a is None else a + c * b for a, b in
                           zip((self.x, self.theta, self.x_z, self.theta_z),
                               (d.x, d.theta, d.x_z, d.theta_z))])

    @property
    def order(self) -> int:
        return derivative_order(self.theta is not None, self.x_z is not None,
                                self.theta_z is not None)

    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.x))
                    and (self.theta is None or np.all(np.isfinite(self.theta))))


@dataclass(frozen=True)
class HeldInput:
    """The input held over a sub-step: u, ∂u/∂z, and under feedback Θ_u = ∂u/∂θ, ∂Θ_u/∂z."""

    u: np.ndarray
    u_z: Optional[np.ndarray] = None
    theta_u: Optional[np.ndarray] = None
    theta_u_z: Optional[np.ndarray] = None


def rk4(state, increment: Callable):
    """The RK4 combinator: one step from ``state`` (an array, or a :class:`FlowState`).

    ``increment(stage_state, j)`` is the h-scaled slope at stage j (node ``RK4_NODES[j]``), in
    the structure of the state; the step is state + Σ_j (b_j/6) Δ_j with stage states
    state + c_j Δ_{j−1}.  Used by the planned simulation (x, Θ and their z-derivatives, whose
    increments carry the ∂h/∂z terms) and by the Monte Carlo replay (batched x).
    """
    total, delta = state, None
    for j, (c, b) in enumerate(zip(RK4_NODES, RK4_WEIGHTS)):
        delta = increment(state if delta is None else _axpy(state, c, delta), j)
        total = _axpy(total, b / 6.0, delta)
    return total


def y_tangent(model: CompiledModel, x_z, u_z, t_z) -> np.ndarray:
    n_z = x_z.shape[-1]
    return np.concatenate([x_z, u_z, np.zeros((model.n_p, n_z)), t_z[None, :]], axis=0)


def _rates(model: CompiledModel, ev: Evaluation, stage: FlowState, held: HeldInput, t_z, S):
    """At one stage: k = f, L = f_x Θ + f_u Θ_u + f_p S and their tangents k_z, L_z in z.

    Θ_u = ∂u/∂θ is the sensitivity of the (held) input under feedback (eq. 4: f_u μ_x Π with
    Θ_u = μ_x Θ at the sampling instant); None for open loop.
    """
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    P, Pu = stage.theta, held.theta_u
    L = k_z = L_z = None
    if P is not None:
        L = ev.jac[:, xs] @ P + ev.jac[:, ps] @ S
        if Pu is not None:
            L = L + ev.jac[:, us] @ Pu
    if stage.x_z is not None:
        y_z = y_tangent(model, stage.x_z, held.u_z, t_z)
        k_z = ev.jac @ y_z
        if stage.theta_z is not None:
            n_x, n_y = ev.hess.shape[:2]
            # A[i, z, a] = Σ_b f_iab y_z,bz;  L_z = A_x P + A_p S + f_x P_z
            # (+ A_u Θ_u + f_u Θ_u,z), as batched matmuls
            A = np.swapaxes((ev.hess.reshape(n_x * n_y, n_y) @ y_z).reshape(n_x, n_y, -1), 1, 2)
            AP = A[:, :, xs] @ P + A[:, :, ps] @ S
            if Pu is not None:
                AP = AP + A[:, :, us] @ Pu
            P_z = stage.theta_z
            L_z = np.swapaxes(AP, 1, 2) + (ev.jac[:, xs] @ P_z.reshape(P_z.shape[0], -1)
                                           ).reshape(P_z.shape)
            if Pu is not None:
                Pu_z = held.theta_u_z
                L_z = L_z + (ev.jac[:, us] @ Pu_z.reshape(Pu_z.shape[0], -1)).reshape(P_z.shape)
    return ev.value, L, k_z, L_z


def flow_step(mode: CompiledMode, model: CompiledModel, state: FlowState, held: HeldInput,
              p, t: float, t_z, h: float, h_z, S=None,
              stages: Optional[Sequence[Evaluation]] = None) -> FlowState:
    """One RK4 step of length h of x, Θ (eq. 4) and their z-tangents, the input held.

    Running RK4 on the variational system is exactly the derivative of the RK4 step map; the
    increments of the tangents carry the ∂h/∂z terms.  ``stages``: the four evaluations of f
    with its derivatives when precomputed (:func:`_stage_evaluations`).
    """
    order = state.order

    def increment(stage: FlowState, j: int) -> FlowState:
        c = RK4_NODES[j]
        ev = stages[j] if stages is not None else mode.dynamics(
            np.concatenate([stage.x, held.u, p, [t + c * h]]), order)[0]
        k, L, k_z, L_z = _rates(model, ev, stage, held, None if t_z is None else t_z + c * h_z,
                                S)
        return FlowState(h * k, None if L is None else h * L,
                         None if k_z is None else h * k_z + np.multiply.outer(k, h_z),
                         None if L_z is None else h * L_z + np.multiply.outer(L, h_z))

    return rk4(state, increment)


def rk4_step(mode: CompiledMode, model: CompiledModel, x, P, x_z, P_z, u, u_z, p, t, t_z,
             h: float, h_z, S=None, Pu=None, Pu_z=None,
             stages: Optional[Sequence[Evaluation]] = None):
    """:func:`flow_step` on positional arrays; returns the new (x, Θ, x_z, Θ_z)."""
    new = flow_step(mode, model, FlowState(x, P, x_z, P_z), HeldInput(u, u_z, Pu, Pu_z), p, t,
                    t_z, h, h_z, S, stages)
    return new.x, new.theta, new.x_z, new.theta_z
