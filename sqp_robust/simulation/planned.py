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
where the path constraints and their tubes are imposed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledMode, CompiledModel, Evaluation
from sqp_robust.compiled.rigid3d.contact import EulerSingularityError
from sqp_robust.kernels import mode_kernels, solver_loops
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.flow import RK4_NODES, FlowState, HeldInput, flow_step, rk4
from sqp_robust.simulation.reset import sensitivity_reset
from sqp_robust.simulation.trajectory import (
    DecisionTangents,
    ModeTrajectory,
    NonFiniteStateError,
    PlannedTrajectory,
    SingularStateError,
    SwitchRecord,
)


def _stage_points(mode: CompiledMode, model: CompiledModel, x, inputs, p, t, h: float,
                  substeps: int) -> np.ndarray:
    """Every RK4 stage point y = (X, u, p, t) of one mode, (N, S, 4, n_y), integrating x alone.

    The stage points depend on the states alone (under feedback too: at nominal parameters
    x = x_ref, so u = u_ff); the compiled kernel :func:`sqp_robust.kernels` does the same.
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
    """The same recursion in the compiled kernel (:func:`sqp_robust.kernels`)."""
    nk = solver_loops()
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
        try:
            rec, state, held, t, t_z = _simulate_mode(model, layout, run, state, p, t, t_z,
                                                      tangents)
            modes.append(rec.trajectory(name, i, float(dts[i]), inputs[i]))
            if i + 1 < layout.n_modes:
                record, state = _switch(model, layout, i, inputs, state, held, p, t, t_z, S,
                                        tangents)
                switches.append(record)
        except EulerSingularityError as exc:     # a 3-D base's attitude the plan cannot hold
            raise SingularStateError(f"mode {name} (from t = {t:.6g}): {exc}") from None
    return PlannedTrajectory(modes, switches, p, sensitivity, layout, final_x=state.x.copy(),
                             final_x_z=None if state.x_z is None else state.x_z.copy(),
                             final_theta=None if state.theta is None else state.theta.copy())
