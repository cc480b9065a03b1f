"""Planned simulation of a hybrid trajectory with its parametric sensitivity (paper eqs. 4, 12–15).

Single shooting through a *planned* mode sequence: mode i has ``N_i`` intervals of length
``dt_i`` with a piecewise-constant input per interval, each integrated by ``substeps`` RK4
steps.  The switch out of mode i happens at the end of its last interval, where the reset map
and the sensitivity reset of eq. 13 are applied.

Alongside the state x we propagate

* Θ = ∂x/∂θ, the sensitivity to θ = (p, and optionally x₀): Π = Θ[:, :n_p] (eq. 3), Ψ = the
  initial-state block (Remark 2).  Running RK4 on the variational system gives *exactly* the
  derivative of the discrete RK4 step map (discrete eq. 4: Π_{k+1} = F_x Π_k + F_p), because
  explicit Runge–Kutta methods commute with differentiation;
* the tangents ∂x/∂z and ∂Θ/∂z in the decision variables z = (inputs, per-mode δt) —
  forward-mode, with the exact second derivatives of the generated code (second-order
  sensitivities, used for ∂ρ/∂z).

Everything is recorded at every RK4 sub-step point of every interval (both ends included),
where the path constraints and their tubes are imposed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.model.compiled import CompiledMode, CompiledModel, CompiledTransition, Evaluation
from sqp_robust.model.kernels import mode_kernels
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec

RK4_NODES = (0.0, 0.5, 0.5, 1.0)
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


class SimulationError(ArithmeticError):
    """The planned simulation failed numerically; the message names where."""


class TransversalityError(SimulationError):
    """g_t + g_x fᵃ ≈ 0 at a planned switch (eq. 10): the sensitivity reset (13) is undefined."""


class NonFiniteStateError(SimulationError):
    """The state or its sensitivity became NaN/Inf (message: mode, interval, time)."""


# what a plan's evaluation may raise when it breaks down numerically (reported, not a bug)
NUMERICAL_FAILURES = (SimulationError, FloatingPointError, np.linalg.LinAlgError)


@dataclass
class ModeTrajectory:
    """Everything recorded in one mode; arrays over (interval k, sub-step point s = 0…S)."""

    name: str
    index: int
    dt: float
    t: np.ndarray                     # (N, S+1) absolute times of the sub-step points
    x: np.ndarray                     # (N, S+1, n_x)
    theta: Optional[np.ndarray]       # (N, S+1, n_x, n_θ)
    x_z: Optional[np.ndarray]         # (N, S+1, n_x, n_z)
    theta_z: Optional[np.ndarray]     # (N, S+1, n_x, n_θ, n_z)
    t_z: np.ndarray                   # (N, S+1, n_z)
    inputs: np.ndarray                # (N, n_u) feed-forward inputs
    theta_u: Optional[np.ndarray] = None    # (N, S+1, n_u, n_θ) input sensitivity (feedback)
    theta_u_z: Optional[np.ndarray] = None  # (N, S+1, n_u, n_θ, n_z)

    @property
    def nodes(self) -> np.ndarray:
        """x at the N + 1 nodes."""
        return np.concatenate([self.x[:, 0], self.x[-1:, -1]], axis=0)

    @property
    def node_times(self) -> np.ndarray:
        return np.concatenate([self.t[:, 0], self.t[-1:, -1]])


@dataclass
class SwitchRecord:
    """One planned switch: the guard at the end of the source mode and the reset state."""

    transition: CompiledTransition
    guard: float
    guard_z: Optional[np.ndarray]
    x_minus: np.ndarray
    x_plus: np.ndarray
    theta_minus: Optional[np.ndarray]
    theta_plus: Optional[np.ndarray]
    saltation: Optional[np.ndarray]
    dtau_dtheta: Optional[np.ndarray]   # eq. 15: Δτ = dtau_dtheta · Δθ


@dataclass
class PlannedTrajectory:
    modes: list[ModeTrajectory]
    switches: list[SwitchRecord]
    p: np.ndarray
    sensitivity: Optional[SensitivitySpec]
    layout: PlanLayout
    final_x: np.ndarray = field(default=None)
    final_x_z: Optional[np.ndarray] = None
    final_theta: Optional[np.ndarray] = None

    def point_inputs(self, i: int) -> np.ndarray:
        mode = self.modes[i]
        return np.repeat(mode.inputs[:, None, :], mode.t.shape[1], axis=1)


class DecisionTangents:
    """Dense forward-mode tangent helpers for the decision vector z."""

    def __init__(self, layout: PlanLayout):
        self.layout = layout
        self.n_z = layout.n_z

    def input(self, mode: int, interval: int, n_u: int) -> np.ndarray:
        uz = np.zeros((n_u, self.n_z))
        sl = self.layout.input_index(mode, interval)
        uz[np.arange(n_u), np.arange(sl.start, sl.stop)] = 1.0
        return uz

    def unit(self, index: int, scale: float = 1.0) -> np.ndarray:
        e = np.zeros(self.n_z)
        e[index] = scale
        return e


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


def _y_tangent(model: CompiledModel, x_z, u_z, t_z) -> np.ndarray:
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
        y_z = _y_tangent(model, stage.x_z, held.u_z, t_z)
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


def _stage_points(mode: CompiledMode, model: CompiledModel, x, inputs, p, t, h: float,
                  substeps: int) -> np.ndarray:
    """Every RK4 stage point y = (X, u, p, t) of one mode, (N, S, 4, n_y), integrating x alone.

    The stage points depend on the states alone (under feedback too: at nominal parameters
    x = x_ref, so u = u_ff); the compiled kernel :func:`sqp_robust.model.kernels` does the same.
    """
    kernels = mode_kernels(model, mode)
    if kernels is not None:
        Y, bad = kernels.stage_points(x, inputs, p, t, h, substeps)
        if bad >= 0:
            raise NonFiniteStateError(f"non-finite state in mode {mode.name}, interval {bad} "
                                      f"(t = {t + (bad + 1) * substeps * h:.6g})")
        return Y
    N = inputs.shape[0]
    Y = np.empty((N, substeps, len(RK4_NODES), model.n_y))
    for k in range(N):
        u = inputs[k]
        for s in range(substeps):
            def increment(X, j, k=k, s=s, u=u, t=t):
                Y[k, s, j] = np.concatenate([X, u, p, [t + RK4_NODES[j] * h]])
                return h * mode.dynamics(Y[k, s, j], 0)[0].value

            x, t = rk4(x, increment), t + h
        if not np.all(np.isfinite(x)):
            raise NonFiniteStateError(f"non-finite state in mode {mode.name}, interval {k} "
                                      f"(t = {t:.6g})")
    return Y


def _stage_evaluations(mode: CompiledMode, Y: np.ndarray, order: int) -> Evaluation:
    """f and its derivatives at every stage point of one mode in one batched call (the
    generated code and the KKT solve are batch-vectorised), shaped (N, S, 4, …)."""
    ev, _ = mode.dynamics(Y.reshape(-1, Y.shape[-1]), order)
    shape = Y.shape[:3]
    return Evaluation(*[None if a is None else a.reshape(shape + a.shape[1:])
                        for a in (ev.value, ev.jac, ev.hess)])


def sensitivity_reset(model: CompiledModel, tr: CompiledTransition, x, u_minus, u_plus, p, t,
                      P, S, x_z=None, P_z=None, u_minus_z=None, u_plus_z=None, t_z=None,
                      Pu=None, Pu_z=None):
    """Apply the reset T and the hybrid sensitivity reset of eq. 13 at a planned switch.

    Θ⁺ = (fᵖ − T_x fᵃ − T_t)(g_θ + g_x Θ⁻ + g_u Θ_u⁻)/(g_t + g_x fᵃ) + T_x Θ⁻ + T_u Θ_u⁻ + T_θ,
    with g_θ = g_p S, T_θ = T_p S, and Θ_u⁻ the sensitivity of the input held before the
    switch under feedback (zero open loop; the guard and reset may depend on the input, as the
    SLIP's does).  Returns (x⁺, Θ⁺, x⁺_z, Θ⁺_z, guard, guard_z, saltation, ∂τ/∂θ of eq. 15);
    the saltation matrix (Remark 2) is the one at fixed input.  Θ⁺_z needs ``P_z``.
    """
    want_pi, want_tan = P is not None, x_z is not None
    order = derivative_order(want_pi, want_tan, P_z is not None)
    xs, us, ps, ti = model.x_slice, model.u_slice, model.p_slice, model.t_index
    source, target = model.mode(tr.source), model.mode(tr.target)
    y_minus = np.concatenate([x, u_minus, p, [t]])
    g = tr.guard(y_minus, order)
    T = tr.reset(y_minus, order)
    x_plus = T.value
    y_plus = np.concatenate([x_plus, u_plus, p, [t]])
    guard_z = x_plus_z = P_plus = P_plus_z = salt = dtau = None
    if want_tan:
        y_minus_z = _y_tangent(model, x_z, u_minus_z, t_z)
        guard_z = g.jac @ y_minus_z
        x_plus_z = T.jac @ y_minus_z
    if want_pi:
        fa_ev, _ = source.dynamics(y_minus, order)
        fp_ev, _ = target.dynamics(y_plus, 1 if P_z is not None else 0)
        fa, fp = fa_ev.value, fp_ev.value
        g_x, g_t, g_th = g.jac[xs], g.jac[ti], g.jac[ps] @ S
        T_x, T_t, T_th = T.jac[:, xs], T.jac[:, ti], T.jac[:, ps] @ S
        num = g_th + g_x @ P
        if Pu is not None:
            num = num + g.jac[us] @ Pu
        den = g_t + g_x @ fa
        if abs(den) < 1e-10 * (1.0 + np.abs(g.jac).max() * (1.0 + np.abs(fa).max())):
            raise TransversalityError(
                f"transversality fails at the switch {tr.source}->{tr.target} "
                f"(t = {t:.6g}): g_t + g_x f = {den:.3g} (eq. 10)")
        v = fp - T_x @ fa - T_t
        P_plus = np.outer(v, num) / den + T_x @ P + T_th
        if Pu is not None:
            P_plus = P_plus + T.jac[:, us] @ Pu
        salt = T_x + np.outer(v, g_x) / den
        dtau = -num / den
        if P_z is not None:
            y_plus_z = _y_tangent(model, x_plus_z, u_plus_z, t_z)
            G2 = g.hess @ y_minus_z                              # (n_y, n_z): d(g_y)/dz
            T2 = (T.hess.reshape(-1, model.n_y) @ y_minus_z).reshape(model.n_x, model.n_y, -1)
            fa_z = fa_ev.jac @ y_minus_z
            fp_z = fp_ev.jac @ y_plus_z
            num_z = (np.einsum("az,ap->pz", G2[xs], P) + np.einsum("a,apz->pz", g_x, P_z)
                     + np.einsum("az,ap->pz", G2[ps], S))
            if Pu is not None:
                num_z = num_z + (np.einsum("az,ap->pz", G2[us], Pu)
                                 + np.einsum("a,apz->pz", g.jac[us], Pu_z))
            den_z = G2[ti] + fa @ G2[xs] + g_x @ fa_z
            v_z = fp_z - np.einsum("iaz,a->iz", T2[:, xs], fa) - T_x @ fa_z - T2[:, ti]
            P_plus_z = (np.einsum("iz,p->ipz", v_z, num) / den
                        + np.einsum("i,pz->ipz", v, num_z) / den
                        - np.einsum("i,p,z->ipz", v, num, den_z) / den ** 2
                        + np.einsum("iaz,ap->ipz", T2[:, xs], P)
                        + np.einsum("ia,apz->ipz", T_x, P_z)
                        + np.einsum("iaz,ap->ipz", T2[:, ps], S))
            if Pu is not None:
                P_plus_z = P_plus_z + (np.einsum("iaz,ap->ipz", T2[:, us], Pu)
                                       + np.einsum("ia,apz->ipz", T.jac[:, us], Pu_z))
    return x_plus, P_plus, x_plus_z, P_plus_z, float(g.value), guard_z, salt, dtau


class _Records:
    """The record arrays of one mode over (interval k, sub-step point s = 0…S)."""

    def __init__(self, N: int, S: int, n_u: int, state: FlowState, n_z: int, closed: bool):
        lead = (N, S + 1)
        self.t, self.t_z = np.empty(lead), np.empty(lead + (n_z,))
        self.x = np.empty(lead + state.x.shape)
        self.theta, self.x_z, self.theta_z = [None if a is None else np.empty(lead + a.shape)
                                              for a in (state.theta, state.x_z, state.theta_z)]
        n_th = None if state.theta is None else state.theta.shape[1]
        self.theta_u = np.empty(lead + (n_u, n_th)) if closed else None
        self.theta_u_z = np.empty(lead + (n_u, n_th, n_z)) \
            if (closed and state.theta_z is not None) else None

    def store(self, k: int, s: int, t, t_z, state: FlowState, held: HeldInput) -> None:
        self.t[k, s], self.t_z[k, s], self.x[k, s] = t, t_z, state.x
        for rec, value in ((self.theta, state.theta), (self.x_z, state.x_z),
                           (self.theta_z, state.theta_z), (self.theta_u, held.theta_u),
                           (self.theta_u_z, held.theta_u_z)):
            if rec is not None:
                rec[k, s] = value

    def trajectory(self, name: str, index: int, dt: float, inputs) -> ModeTrajectory:
        return ModeTrajectory(name, index, dt, self.t, self.x, self.theta, self.x_z,
                              self.theta_z, self.t_z, inputs.copy(), self.theta_u,
                              self.theta_u_z)


@dataclass(frozen=True)
class _ModeRun:
    """What one mode's integration needs: the plan data of mode ``index``."""

    mode: CompiledMode
    index: int
    inputs: np.ndarray
    h: float
    h_z: np.ndarray
    gains: Optional[np.ndarray]
    S: Optional[np.ndarray]


def _propagate_numpy(model, layout, run: _ModeRun, stages: Evaluation, state: FlowState, p,
                     t, t_z, tangents: bool, rec: _Records):
    """The NumPy reference: :func:`flow_step` sub-step by sub-step."""
    tan = DecisionTangents(layout)
    closed = run.gains is not None
    held = HeldInput(None)
    n_sub = layout.substeps
    for k, u in enumerate(run.inputs):
        u_z = tan.input(run.index, k, model.n_u) if tangents else None
        for s in range(n_sub + 1):
            if closed and s < n_sub:          # sample the feedback law
                K = run.gains[k, s]
                held = HeldInput(u, u_z, -K @ state.theta, None if state.theta_z is None
                                 else -np.einsum("ua,apz->upz", K, state.theta_z))
            else:
                held = HeldInput(u, u_z, held.theta_u, held.theta_u_z)
            rec.store(k, s, t, t_z, state, held)
            if s == n_sub:
                break
            evs = [Evaluation(*[None if a is None else a[k, s, j]
                                for a in (stages.value, stages.jac, stages.hess)])
                   for j in range(len(RK4_NODES))]
            state = flow_step(run.mode, model, state, held, p, t, t_z if tangents else None,
                              run.h, run.h_z, run.S, evs)
            t, t_z = t + run.h, t_z + run.h_z
        if not state.finite():
            raise NonFiniteStateError(f"non-finite state in mode {run.mode.name}, interval {k} "
                                      f"(t = {t:.6g})")
    return state, held, t, t_z


def _or_empty(a, shape):
    return np.zeros(shape) if a is None else np.ascontiguousarray(a)


def _propagate_compiled(model, layout, run: _ModeRun, stages: Evaluation, state: FlowState, p,
                        t, t_z, tangents: bool, rec: _Records):
    """The same recursion in the compiled kernel (:func:`sqp_robust.model.kernels`)."""
    from sqp_robust.model import _numba_kernels as nk
    N, n_sub = run.inputs.shape[0], layout.substeps
    n_x, n_u, n_z = model.n_x, model.n_u, layout.n_z
    want_pi, closed = state.theta is not None, run.gains is not None
    second = state.theta_z is not None
    n_th = state.theta.shape[1] if want_pi else 0
    lead = (N, n_sub, len(RK4_NODES))
    kernel_state = (state.x.copy(), _or_empty(state.theta, (n_x, 0)),
                    _or_empty(state.x_z, (n_x, 0)), _or_empty(state.theta_z, (n_x, n_th, 0)),
                    np.zeros((n_u, n_th)), np.zeros((n_u, n_th, n_z if second else 0)),
                    np.ascontiguousarray(t_z))
    records = (rec.t, rec.t_z, rec.x) + tuple(
        _or_empty(a, (0, 0) + shape) for a, shape in
        ((rec.theta, (0, 0)), (rec.x_z, (0, 0)), (rec.theta_z, (0, 0, 0)),
         (rec.theta_u, (0, 0)), (rec.theta_u_z, (0, 0, 0))))
    ucols = np.array([layout.input_index(run.index, k).start for k in range(N)], dtype=np.int64)
    bad, out, t_end = nk.propagate(
        np.ascontiguousarray(stages.value), _or_empty(stages.jac, lead + (n_x, 0)),
        _or_empty(stages.hess, lead + (0, 0, 0)), kernel_state,
        _or_empty(run.gains, (N, n_sub, n_u, n_x)), _or_empty(run.S, (model.n_p, 0)), ucols,
        float(t), float(run.h), np.ascontiguousarray(run.h_z), layout.n_inputs,
        (want_pi, tangents, second, closed),
        records)
    if bad >= 0:
        raise NonFiniteStateError(f"non-finite state in mode {run.mode.name}, interval {bad} "
                                  f"(t = {t + (bad + 1) * n_sub * run.h:.6g})")
    x, P, x_z, P_z, Pu, Pu_z, t_z = out
    state = FlowState(x, P if want_pi else None, x_z if tangents else None,
                      P_z if second else None)
    held = HeldInput(run.inputs[-1], None, Pu if closed else None,
                     Pu_z if (closed and second) else None)
    return state, held, t_end, t_z


def _simulate_mode(model, layout, run: _ModeRun, state: FlowState, p, t, t_z, tangents: bool):
    """Integrate one planned mode; returns (its record, state, held input, t, t_z) at its end."""
    n_sub = layout.substeps
    Y = _stage_points(run.mode, model, state.x, run.inputs, p, t, run.h, n_sub)
    stages = _stage_evaluations(run.mode, Y, state.order)
    rec = _Records(run.inputs.shape[0], n_sub, model.n_u, state, layout.n_z,
                   run.gains is not None)
    propagate = _propagate_compiled if mode_kernels(model, run.mode) is not None \
        else _propagate_numpy
    state, held, t, t_z = propagate(model, layout, run, stages, state, p, t, t_z, tangents, rec)
    return rec, state, held, t, t_z


def _switch(model, layout, i: int, inputs, state: FlowState, held: HeldInput, p, t, t_z, S,
            tangents: bool):
    """The planned switch out of mode i: reset map and eq. 13; (record, state after)."""
    tan = DecisionTangents(layout)
    tr = model.transition(layout.modes[i], layout.modes[i + 1])
    uz_minus = tan.input(i, layout.intervals[i] - 1, model.n_u) if tangents else None
    uz_plus = tan.input(i + 1, 0, model.n_u) if tangents else None
    x, P, x_z, P_z, g, g_z, salt, dtau = sensitivity_reset(
        model, tr, state.x, inputs[i][-1], inputs[i + 1][0], p, t, state.theta, S, state.x_z,
        state.theta_z, uz_minus, uz_plus, t_z, held.theta_u, held.theta_u_z)
    after = FlowState(x, P, x_z if tangents else None, P_z)
    record = SwitchRecord(tr, g, g_z, state.x.copy(), x.copy(),
                          None if state.theta is None else state.theta.copy(),
                          None if P is None else P.copy(), salt, dtau)
    return record, after


def simulate_plan(model: CompiledModel, layout: PlanLayout, x0, p, z,
                  sensitivity: Optional[SensitivitySpec] = None, tangents: bool = False,
                  t0: float = 0.0, gains: Optional[Sequence[np.ndarray]] = None,
                  sensitivity_tangents: Optional[bool] = None) -> PlannedTrajectory:
    """Simulate the plan z = (inputs, δt) from x0 under parameters p.

    With ``sensitivity`` the sensitivity Θ is propagated; with ``tangents`` the derivatives
    of x (and Θ) in z are too; ``sensitivity_tangents=False`` skips ∂Θ/∂z (the second-order
    sensitivities) while keeping ∂x/∂z (default: as ``tangents``).  ``gains`` (one (N, S, n_u, n_x) array per mode) closes the loop
    with the tracking law u = u_ff,k + K_{k,s}(x_ref − x) sampled at every RK4 sub-step point
    and held over the sub-step: at nominal parameters x = x_ref, so the trajectory is the
    open-loop one, but its sensitivity follows eq. 4 with μ_x = −K: Θ_u = −K Θ at each
    sampling instant.  The gains are constants here (not differentiated in z).
    Raises :class:`SimulationError` subclasses naming where the simulation broke down.
    """
    x0, p, z = (np.asarray(a, dtype=float) for a in (x0, p, z))
    inputs, dts = layout.unpack(z)
    n_z, tan = layout.n_z, DecisionTangents(layout)
    S = None if sensitivity is None else sensitivity.p_select
    theta = None if sensitivity is None else sensitivity.theta0.astype(float).copy()
    second = tangents and (tangents if sensitivity_tangents is None else sensitivity_tangents)
    state = FlowState(x0.copy(), theta, np.zeros((model.n_x, n_z)) if tangents else None,
                      np.zeros(theta.shape + (n_z,)) if (second and theta is not None)
                      else None)
    closed = gains is not None and theta is not None
    t, t_z = t0, np.zeros(n_z)
    modes, switches = [], []
    for i, name in enumerate(layout.modes):
        run = _ModeRun(model.mode(name), i, inputs[i], float(dts[i]) / layout.substeps,
                       tan.unit(layout.dt_index(i), 1.0 / layout.substeps),
                       gains[i] if closed else None, S)
        rec, state, held, t, t_z = _simulate_mode(model, layout, run, state, p, t, t_z,
                                                  tangents)
        modes.append(rec.trajectory(name, i, float(dts[i]), inputs[i]))
        if i + 1 < layout.n_modes:
            record, state = _switch(model, layout, i, inputs, state, held, p, t, t_z, S,
                                    tangents)
            switches.append(record)
    return PlannedTrajectory(modes, switches, p, sensitivity, layout, final_x=state.x.copy(),
                             final_x_z=None if state.x_z is None else state.x_z.copy(),
                             final_theta=None if state.theta is None else state.theta.copy())
