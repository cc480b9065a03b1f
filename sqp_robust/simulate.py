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
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled import CompiledMode, CompiledModel, CompiledTransition, Evaluation

RK4_NODES = (0.0, 0.5, 0.5, 1.0)
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


class SimulationError(ArithmeticError):
    """The planned simulation failed numerically; the message names where."""


class TransversalityError(SimulationError):
    """g_t + g_x fᵃ ≈ 0 at a planned switch (eq. 10): the sensitivity reset (13) is undefined."""


class NonFiniteStateError(SimulationError):
    """The state or its sensitivity became NaN/Inf (message: mode, interval, time)."""


@dataclass(frozen=True)
class PlanLayout:
    """The structure of a plan and the layout of its decision vector z.

    z = (u of mode 0 interval 0, …, u of the last mode's last interval, δt_0, …, δt_{M−1}).
    """

    modes: tuple[str, ...]
    intervals: tuple[int, ...]
    n_u: int
    substeps: int = 4

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def n_inputs(self) -> int:
        return sum(self.intervals) * self.n_u

    @property
    def n_z(self) -> int:
        return self.n_inputs + self.n_modes

    def input_offset(self, mode: int) -> int:
        return sum(self.intervals[:mode]) * self.n_u

    def input_index(self, mode: int, interval: int) -> slice:
        start = self.input_offset(mode) + interval * self.n_u
        return slice(start, start + self.n_u)

    def dt_index(self, mode: int) -> int:
        return self.n_inputs + mode

    def pack(self, inputs: Sequence[np.ndarray], dts: Sequence[float]) -> np.ndarray:
        parts = [np.asarray(u, dtype=float).reshape(-1) for u in inputs]
        return np.concatenate(parts + [np.asarray(dts, dtype=float)])

    def unpack(self, z: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        inputs = []
        for i, n in enumerate(self.intervals):
            start = self.input_offset(i)
            inputs.append(z[start:start + n * self.n_u].reshape(n, self.n_u))
        return inputs, z[self.n_inputs:].copy()

    def switch_times(self, dts: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Planned start time of every mode, plus the end of the horizon (length M + 1)."""
        durations = np.asarray(self.intervals) * np.asarray(dts)
        return t0 + np.concatenate([[0.0], np.cumsum(durations)])


@dataclass(frozen=True)
class SensitivitySpec:
    """What Θ is a sensitivity to: Θ₀ (n_x × n_θ) and p-selector S (n_p × n_θ), ∂p/∂θ = S.

    ``parameters(n_x, n_p)`` is Π alone; ``with_initial_state`` appends Ψ (Θ₀ = [0 | I]).
    """

    theta0: np.ndarray
    p_select: np.ndarray

    @staticmethod
    def parameters(n_x: int, n_p: int) -> "SensitivitySpec":
        return SensitivitySpec(np.zeros((n_x, n_p)), np.eye(n_p))

    @staticmethod
    def with_initial_state(n_x: int, n_p: int) -> "SensitivitySpec":
        return SensitivitySpec(np.hstack([np.zeros((n_x, n_p)), np.eye(n_x)]),
                               np.hstack([np.eye(n_p), np.zeros((n_p, n_x))]))

    @property
    def n_theta(self) -> int:
        return self.theta0.shape[1]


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


def _y_tangent(model: CompiledModel, x_z, u_z, t_z) -> np.ndarray:
    n_z = x_z.shape[-1]
    return np.concatenate([x_z, u_z, np.zeros((model.n_p, n_z)), t_z[None, :]], axis=0)


def _stage(mode: CompiledMode, model: CompiledModel, X, P, X_z, P_z, u, u_z, p, t, t_z,
           S: Optional[np.ndarray], order: int, Pu=None, Pu_z=None,
           ev: Optional[Evaluation] = None):
    """One RK4 stage: k = f(X), L = f_x P + f_u Θ_u + f_p S and their tangents in z.

    Θ_u = ∂u/∂θ is the sensitivity of the (held) input under feedback (eq. 4: f_u μ_x Π with
    Θ_u = μ_x Θ at the sampling instant); None for open loop.  ``ev`` is f with its
    derivatives at this stage point when already evaluated (batched, :func:`_stage_evaluations`).
    """
    if ev is None:
        ev, _ = mode.dynamics(np.concatenate([X, u, p, [t]]), order)
    k, L, k_z, L_z = ev.value, None, None, None
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    if P is not None:
        L = ev.jac[:, xs] @ P + ev.jac[:, ps] @ S
        if Pu is not None:
            L = L + ev.jac[:, us] @ Pu
    if X_z is not None:
        y_z = _y_tangent(model, X_z, u_z, t_z)
        k_z = ev.jac @ y_z
        if P is not None and P_z is not None:
            n_x, n_y = ev.hess.shape[:2]
            # A[i, z, a] = Σ_b f_iab y_z,bz;  L_z = A_x P + A_p S + f_x P_z
            # (+ A_u Θ_u + f_u Θ_u,z), as batched matmuls
            A = np.swapaxes((ev.hess.reshape(n_x * n_y, n_y) @ y_z).reshape(n_x, n_y, -1), 1, 2)
            AP = A[:, :, xs] @ P + A[:, :, ps] @ S
            if Pu is not None:
                AP = AP + A[:, :, us] @ Pu
            L_z = np.swapaxes(AP, 1, 2) + (ev.jac[:, xs] @ P_z.reshape(P_z.shape[0], -1)
                                           ).reshape(P_z.shape)
            if Pu is not None:
                L_z = L_z + (ev.jac[:, us] @ Pu_z.reshape(Pu_z.shape[0], -1)).reshape(P_z.shape)
    return k, L, k_z, L_z


def rk4_step(mode: CompiledMode, model: CompiledModel, x, P, x_z, P_z, u, u_z, p, t, t_z,
             h: float, h_z, S=None, Pu=None, Pu_z=None,
             stages: Optional[Sequence[Evaluation]] = None):
    """One RK4 step of length h from (x, Θ) with tangents; returns the new (x, Θ, x_z, Θ_z).

    The input u (and its sensitivity Θ_u under feedback) is held over the step.  ``stages``:
    the four stage evaluations of f when precomputed (:func:`_stage_evaluations`).  Θ_z is
    propagated only when ``P_z`` is given (x_z alone: first-order tangents of x).
    """
    want_pi, want_tan = P is not None, x_z is not None
    order = derivative_order(want_pi, want_tan, P_z is not None)
    x_new, P_new = x.copy(), None if P is None else P.copy()
    xz_new = None if x_z is None else x_z.copy()
    Pz_new = None if P_z is None else P_z.copy()
    X, Pst, X_z, P_zst = x, P, x_z, P_z
    for s, (c, b) in enumerate(zip(RK4_NODES, RK4_WEIGHTS)):
        if s > 0:
            X = x + c * h * k
            if want_pi:
                Pst = P + c * h * L
            if want_tan:
                X_z = x_z + c * (h * k_z + np.multiply.outer(k, h_z))
                if P_z is not None:
                    P_zst = P_z + c * (h * L_z + np.multiply.outer(L, h_z))
        ts = t + c * h
        ts_z = None if t_z is None else t_z + c * h_z
        k, L, k_z, L_z = _stage(mode, model, X, Pst, X_z, P_zst, u, u_z, p, ts, ts_z, S, order,
                                Pu, Pu_z, None if stages is None else stages[s])
        w = b / 6.0
        x_new += w * h * k
        if want_pi:
            P_new += w * h * L
        if want_tan:
            xz_new += w * (h * k_z + np.multiply.outer(k, h_z))
            if P_z is not None:
                Pz_new += w * (h * L_z + np.multiply.outer(L, h_z))
    return x_new, P_new, xz_new, Pz_new


def _stage_evaluations(mode: CompiledMode, model: CompiledModel, x, inputs, p, t, h: float,
                       substeps: int, order: int):
    """f and its derivatives at every RK4 stage point of one mode, in one batched call.

    The stage points depend on the states alone (under feedback too: at nominal parameters
    x = x_ref, so u = u_ff), so a first pass integrates x (order 0) and records them; the
    generated code and the KKT solve are batch-vectorised, so evaluating the Jacobians and
    Hessians at all N·substeps·4 points at once is far cheaper than point by point.  Returns
    (k, s) → the four stage :class:`Evaluation` of sub-step s of interval k; the arithmetic is
    that of :func:`rk4_step`, so the results are unchanged.
    """
    N = inputs.shape[0]
    Y = np.empty((N, substeps, len(RK4_NODES), model.n_y))
    for k in range(N):
        u = inputs[k]
        for s in range(substeps):
            x_new = x.copy()
            f = None
            for j, (c, b) in enumerate(zip(RK4_NODES, RK4_WEIGHTS)):
                Y[k, s, j] = np.concatenate([x if j == 0 else x + c * h * f, u, p, [t + c * h]])
                f = mode.dynamics(Y[k, s, j], 0)[0].value
                x_new += (b / 6.0) * h * f
            x, t = x_new, t + h
        if not np.all(np.isfinite(x)):
            raise NonFiniteStateError(f"non-finite state in mode {mode.name}, interval {k} "
                                      f"(t = {t:.6g})")
    ev, _ = mode.dynamics(Y.reshape(-1, model.n_y), order)
    shape = Y.shape[:3]
    parts = [None if a is None else a.reshape(shape + a.shape[1:])
             for a in (ev.value, ev.jac, ev.hess)]

    def stages(k: int, s: int) -> list[Evaluation]:
        return [Evaluation(*[None if a is None else a[k, s, j] for a in parts])
                for j in range(len(RK4_NODES))]

    return stages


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
    x0 = np.asarray(x0, dtype=float)
    p = np.asarray(p, dtype=float)
    z = np.asarray(z, dtype=float)
    inputs, dts = layout.unpack(z)
    n_x, n_z, S_steps = model.n_x, layout.n_z, layout.substeps
    tan = DecisionTangents(layout)
    S = None if sensitivity is None else sensitivity.p_select
    x = x0.copy()
    P = None if sensitivity is None else sensitivity.theta0.astype(float).copy()
    x_z = np.zeros((n_x, n_z)) if tangents else None
    if sensitivity_tangents is None:
        sensitivity_tangents = tangents
    P_z = np.zeros(P.shape + (n_z,)) if (tangents and sensitivity_tangents and P is not None) \
        else None
    closed = gains is not None and P is not None
    Pu = Pu_z = None
    t, t_z = t0, np.zeros(n_z)
    modes, switches = [], []
    for i, name in enumerate(layout.modes):
        mode = model.mode(name)
        N, dt = layout.intervals[i], float(dts[i])
        h = dt / S_steps
        h_z = tan.unit(layout.dt_index(i), 1.0 / S_steps)
        rec_t = np.empty((N, S_steps + 1))
        rec_tz = np.empty((N, S_steps + 1, n_z))
        rec_x = np.empty((N, S_steps + 1, n_x))
        rec_P = None if P is None else np.empty((N, S_steps + 1) + P.shape)
        rec_xz = None if x_z is None else np.empty((N, S_steps + 1, n_x, n_z))
        rec_Pz = None if P_z is None else np.empty((N, S_steps + 1) + P_z.shape)
        rec_Pu = None if not closed else np.empty((N, S_steps + 1, model.n_u, P.shape[1]))
        rec_Puz = None if not (closed and P_z is not None) else \
            np.empty((N, S_steps + 1, model.n_u, P.shape[1], n_z))
        order = derivative_order(P is not None, tangents, P_z is not None)
        stages = None if order == 0 else _stage_evaluations(mode, model, x, inputs[i], p, t, h,
                                                            S_steps, order)
        for k in range(N):
            u = inputs[i][k]
            u_z = tan.input(i, k, model.n_u) if tangents else None
            for s in range(S_steps + 1):
                if closed and s < S_steps:          # sample the feedback law
                    K = gains[i][k, s]
                    Pu = -K @ P
                    Pu_z = None if P_z is None else -np.einsum("ua,apz->upz", K, P_z)
                rec_t[k, s], rec_tz[k, s], rec_x[k, s] = t, t_z, x
                if rec_P is not None:
                    rec_P[k, s] = P
                if rec_xz is not None:
                    rec_xz[k, s] = x_z
                if rec_Pz is not None:
                    rec_Pz[k, s] = P_z
                if rec_Pu is not None:              # the input held over the sub-step
                    rec_Pu[k, s] = Pu
                if rec_Puz is not None:
                    rec_Puz[k, s] = Pu_z
                if s == S_steps:
                    break
                x, P, x_z, P_z = rk4_step(mode, model, x, P, x_z, P_z, u, u_z, p, t,
                                          t_z if tangents else None, h, h_z, S, Pu, Pu_z,
                                          None if stages is None else stages(k, s))
                t = t + h
                t_z = t_z + h_z
            if not (np.all(np.isfinite(x)) and (P is None or np.all(np.isfinite(P)))):
                raise NonFiniteStateError(f"non-finite state in mode {name}, interval {k} "
                                          f"(t = {t:.6g})")
        modes.append(ModeTrajectory(name, i, dt, rec_t, rec_x, rec_P, rec_xz, rec_Pz, rec_tz,
                                    inputs[i].copy(), rec_Pu, rec_Puz))
        if i + 1 < layout.n_modes:
            tr = model.transition(name, layout.modes[i + 1])
            u_minus, u_plus = inputs[i][-1], inputs[i + 1][0]
            uz_minus = tan.input(i, N - 1, model.n_u) if tangents else None
            uz_plus = tan.input(i + 1, 0, model.n_u) if tangents else None
            P_minus = None if P is None else P.copy()
            x_minus = x.copy()
            x, P, x_z_new, P_z_new, g, g_z, salt, dtau = sensitivity_reset(
                model, tr, x, u_minus, u_plus, p, t, P, S, x_z, P_z, uz_minus, uz_plus, t_z,
                Pu, Pu_z)
            if tangents:
                x_z, P_z = x_z_new, P_z_new
            switches.append(SwitchRecord(tr, g, g_z, x_minus, x.copy(), P_minus,
                                         None if P is None else P.copy(), salt, dtau))
    return PlannedTrajectory(modes, switches, p, sensitivity, layout, final_x=x.copy(),
                             final_x_z=None if x_z is None else x_z.copy(),
                             final_theta=None if P is None else P.copy())
