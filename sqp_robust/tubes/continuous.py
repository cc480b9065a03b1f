"""Contact robustness in continuous time: tubes between check points and across event windows.

The paper imposes c − ρ_c ≥ 0 (eqs. 6–7) at the RK4 sub-step points of the nominal mode
sequence.  Two gaps remain (issue 12):

* **Between check points.**  Inside a sub-step c − ρ_c can dip below zero while it is positive
  at both ends (right after an impact the contact forces move fast).  Here extra check points
  are inserted at fixed fractions φ of every sub-step [t_s, t_s + h]: each is one partial RK4
  step of length φh from the recorded sub-step start (x, Θ and their z-tangents), so it is a
  smooth function of z with an exact derivative (:func:`between_points`).
* **Across the contact-timing window** (Remark 1, Sect. IV-B).  A perturbed system switches at
  τ + Δτ, Δτ = (∂τ/∂θ) Δθ (eq. 15), not at the nominal τ.  Over the uncertainty set
  |Δτ| ≤ ρ_τ = ‖(∂τ/∂θ) D‖ (the tube of the switch time, eq. 7 applied to eq. 15).  In the
  window [τ − ρ_τ, τ] an early system is already in the post-event mode: its state is the
  extended post-event branch x_ext^p + Π_ext^p Δp (eqs. 18–20, integrated backwards from τ
  from the reset state with the post mode's first input — the replay's input rule).  In
  [τ, τ + ρ_τ] a late system is still in the ante-event mode: the extended ante-event branch
  (integrated forwards from the switch state with the ante mode's last input).  Each mode's
  robust constraints are imposed on its extended branch at τ ∓ φρ_τ, with the branch's own
  tube (:func:`window_points`).  The check times are fixed fractions of ρ_τ, so they are
  smooth in z; ∂ρ_τ/∂z comes from the second-order sensitivities (:func:`switch_time_tube`).
  A branch is integrated with M equal RK4 sub-steps, M the least number that keeps them no
  longer than the plan's sub-step of that mode (M = 1 while φρ_τ ≤ h): the window is as
  accurate as the plan (one step over a wide window diverges on stiff dynamics).  M is
  piecewise constant in z; the derivatives are exact for the M in use.
  The early side has two constructions (``tube.early_branch``): ``post_backward`` (the above,
  eqs. 18–20) and ``reset_forward`` — the early system taken from its own touchdown: the
  ante mode's switch state backwards by φρ_τ (the ante mode's last input: within the last
  interval, the plan itself), the transition's reset there with the sensitivity of the
  touchdown state (eq. 13 at the touchdown instant), giving the post-mode state just after
  an early touchdown at τ − φρ_τ (:func:`reset_forward_branch`).  Where the post mode
  is strongly damped (a swing leg's PD law), its backward branch grows like e^{(K_d/I)ρ_τ}
  and describes no system of the set; the reset-forward points do.

A constraint that is the guard itself (the guard foot's height, zero at the switch by
construction) is not imposed on the ante branch: past τ it is negative on the extension, and
under the replay rules its crossing is just the switch itself (:func:`guard_constraints`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel, Evaluation
from sqp_robust.kernels import kkt_solver
from sqp_robust.problem.description import EARLY_BRANCHES
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.simulation.flow import RK4_NODES, RK4_WEIGHTS, derivative_order, y_tangent
from sqp_robust.simulation.trajectory import DecisionTangents, ModeTrajectory, PlannedTrajectory
from sqp_robust.tubes.compiled_branch import (compiled_branch, compiled_partial_step,
                                              compiled_state_steps)
from sqp_robust.tubes.path import PathConstraint, constraint_tubes


@dataclass(frozen=True)
class PointStates:
    """A batch of points (leading axis n): state, Θ, input, time and their z-tangents, and
    the input sensitivity Θ_u under feedback — where partial RK4 steps start, or the check
    points they reach.  Tangent fields are None when not computed."""

    x: np.ndarray
    theta: Optional[np.ndarray]
    u: np.ndarray
    t: np.ndarray
    x_z: Optional[np.ndarray] = None
    theta_z: Optional[np.ndarray] = None
    u_z: Optional[np.ndarray] = None
    t_z: Optional[np.ndarray] = None
    theta_u: Optional[np.ndarray] = None
    theta_u_z: Optional[np.ndarray] = None


@dataclass(frozen=True)
class CheckPoints:
    """Extra check points of one mode: ``kind`` ``between`` (inside sub-steps) or ``ante`` /
    ``post`` (extended branches of switch ``switch``); ``intervals`` the interval of the mode
    whose input each point uses (causal structure); ``at`` their states (whose fields x, t,
    theta, u, … are readable on the check points directly)."""

    mode: str
    mode_index: int
    kind: str
    intervals: np.ndarray
    at: PointStates
    switch: Optional[int] = None

    def __getattr__(self, name):
        if name == "at":                       # not yet set (unpickling, copying)
            raise AttributeError(name)
        return getattr(self.at, name)


def _batched_stages(model: CompiledModel, mode_name: str, start: PointStates, p, h, order: int
                    ) -> list[Evaluation]:
    """The four RK4 stage evaluations of every point's single step, batched: one
    :class:`Evaluation` per stage with a leading point axis (one call for all derivatives)."""
    mode = model.mode(mode_name)
    n = start.x.shape[0]
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    # y = (x, u, p, t) of every stage point filled in place (the values of model.stack)
    Y = np.empty((n, len(RK4_NODES), model.n_y))
    Y[:, :, us] = np.asarray(start.u, dtype=float)[..., None, :]
    Y[:, :, ps] = np.asarray(p, dtype=float)[..., None, :]
    f = None
    for j, c in enumerate(RK4_NODES):
        Y[:, j, xs] = start.x if j == 0 else start.x + (c * h)[:, None] * f
        Y[:, j, -1] = start.t + c * h
        f = mode.dynamics(Y[:, j], 0)[0].value
    ev, _ = mode.dynamics(Y.reshape(-1, model.n_y), order, kkt_solver())
    parts = [None if a is None else a.reshape((n, len(RK4_NODES)) + a.shape[1:])
             for a in (ev.value, ev.jac, ev.hess)]
    return [Evaluation(*[None if a is None else a[:, j] for a in parts])
            for j in range(len(RK4_NODES))]


def _batched_stage(model: CompiledModel, ev: Evaluation, Sel, P, X_z, P_z, y_z, Pu, Pu_z):
    """k = f, L = f_x Θ + f_p S (+ f_u Θ_u) and their z-tangents for a batch of stage points:
    :func:`sqp_robust.simulation.planned._stage` with a leading point axis."""
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    jac = ev.jac
    L = k_z = L_z = None
    if P is not None:
        L = jac[..., xs] @ P + jac[..., ps] @ Sel
        if Pu is not None:
            L = L + jac[..., us] @ Pu
    if X_z is not None:
        k_z = jac @ y_z
        if P_z is not None:
            # Σ_ml f_yy[b,i,m,l] y_z[b,l,z] (∂y/∂θ)[b,m,a]: contract with the n_θ directions
            # ∂y/∂θ = (Θ, Θ_u, S, 0) first, then with the n_z tangent columns (as the
            # compiled kernel does; n_θ ≪ n_z, so far fewer flops than f_yy y_z first)
            B, n_x = P_z.shape[:2]
            y_theta = np.zeros((B, model.n_y, P.shape[-1]))
            y_theta[:, xs], y_theta[:, ps] = P, Sel
            if Pu is not None:
                y_theta[:, us] = Pu
            G = np.swapaxes(ev.hess, -1, -2) @ y_theta[:, None]    # [b, i, l, a]
            AP = np.swapaxes(y_z, 1, 2)[:, None] @ G               # [b, i, z, a]
            L_z = np.swapaxes(AP, 2, 3) + (jac[..., xs] @ P_z.reshape(B, n_x, -1)
                                           ).reshape(P_z.shape)
            if Pu is not None:
                L_z = L_z + (jac[..., us] @ Pu_z.reshape(B, Pu_z.shape[1], -1)
                             ).reshape(P_z.shape)
    return ev.value, L, k_z, L_z


def partial_steps(model: CompiledModel, mode_name: str, start: PointStates, p, S, h, h_z=None):
    """One RK4 step of length h[b] (negative: backwards) from every start point b, batched.

    Returns (x, Θ, x_z, Θ_z); the arithmetic is :func:`sqp_robust.simulation.planned.rk4_step`'s with a
    leading point axis, so the z-tangents (with h_z[b] = ∂h[b]/∂z) are exact derivatives of
    the step.  Θ_z is computed only when the start has it (∂x/∂z alone otherwise).  x alone
    (no Θ, no tangents) runs on the compiled kernels where they run
    (:func:`~sqp_robust.tubes.compiled_branch.compiled_state_steps`).
    """
    want_pi, want_tan = start.theta is not None, start.x_z is not None
    if not (want_pi or want_tan):
        x_new = compiled_state_steps(model, mode_name, start.x, start.u, p, start.t, h)
        if x_new is not None:
            return x_new, None, None, None
    want_pz = want_pi and want_tan and start.theta_z is not None
    order = 2 if want_pz else (1 if want_pi or want_tan else 0)
    stages = _batched_stages(model, mode_name, start, p, h, order)
    compiled = compiled_partial_step(model, mode_name, start, S, h, h_z, stages)
    if compiled is not None:
        return compiled
    x, P, x_z, P_z = start.x, start.theta, start.x_z, start.theta_z if want_pz else None
    n = x.shape[0]
    x_new, P_new, xz_new, Pz_new = x.copy(), None if P is None else P.copy(), \
        None if x_z is None else x_z.copy(), None if P_z is None else P_z.copy()
    Pst, X_z, P_zst = P, x_z, P_z
    hb = h[:, None]
    k = L = k_z = L_z = y_z = None
    if want_tan:        # ∂y/∂z = (X_z, u_z, 0, t_z) of the stage points, one array refilled
        xs = model.x_slice
        y_z = np.empty((n, model.n_y, h_z.shape[1]))
        y_z[:, model.u_slice], y_z[:, model.p_slice] = start.u_z, 0.0
    for s, (c, w) in enumerate(zip(RK4_NODES, RK4_WEIGHTS)):
        if s > 0:
            Pst = None if P is None else P + c * hb[..., None] * L
            if want_tan:
                X_z = np.add(x_z, c * (hb[..., None] * k_z + k[:, :, None] * h_z[:, None, :]),
                             out=y_z[:, xs])
                if want_pz:
                    P_zst = P_z + c * (hb[..., None, None] * L_z
                                       + L[..., None] * h_z[:, None, None, :])
        if want_tan:
            if s == 0:
                y_z[:, xs] = x_z
            y_z[:, -1] = start.t_z + c * h_z
        k, L, k_z, L_z = _batched_stage(model, stages[s], S, Pst, X_z, P_zst, y_z,
                                        start.theta_u, start.theta_u_z if want_pz else None)
        w = w / 6.0
        x_new = x_new + w * hb * k
        if want_pi:
            P_new = P_new + w * hb[..., None] * L
        if want_tan:
            xz_new = xz_new + w * (hb[..., None] * k_z + k[:, :, None] * h_z[:, None, :])
            if want_pz:
                Pz_new = Pz_new + w * (hb[..., None, None] * L_z
                                       + L[..., None] * h_z[:, None, None, :])
    return x_new, P_new, xz_new, Pz_new


def _flat(a: Optional[np.ndarray], k: np.ndarray, s: np.ndarray) -> Optional[np.ndarray]:
    return None if a is None else a[k, s]


def between_points(model: CompiledModel, traj: PlannedTrajectory, mt: ModeTrajectory,
                   fractions: Sequence[float], points: Optional[np.ndarray] = None,
                   tangents: bool = True) -> CheckPoints:
    """Check points at t_s + φh inside every RK4 sub-step of mode ``mt`` (φ ∈ ``fractions``).

    The points are ordered (interval k, sub-step s, fraction φ); ``points`` selects some of
    them by that index (default: all).  ``tangents=False`` leaves out the z-tangents (x and Θ
    alone: the partial steps need first derivatives of the dynamics only)."""
    N, S1 = mt.t.shape
    S = S1 - 1
    F = len(fractions)
    k = np.repeat(np.arange(N), S * F)
    s = np.tile(np.repeat(np.arange(S), F), N)
    phi = np.tile(np.asarray(fractions, dtype=float), N * S)
    if points is not None:
        k, s, phi = k[points], s[points], phi[points]
    layout = traj.layout
    tangents = tangents and mt.x_z is not None
    tan = DecisionTangents(layout)
    u_z = x_z = theta_z = t_z = theta_u_z = None
    if tangents:
        units = np.stack([tan.input(mt.index, kk, model.n_u) for kk in range(N)])
        u_z = units[k]
        x_z, theta_z, t_z = (_flat(a, k, s) for a in (mt.x_z, mt.theta_z, mt.t_z))
        theta_u_z = _flat(mt.theta_u_z, k, s)
    start = PointStates(mt.x[k, s], _flat(mt.theta, k, s), mt.inputs[k], mt.t[k, s],
                        x_z, theta_z, u_z, t_z, _flat(mt.theta_u, k, s), theta_u_z)
    h = phi * mt.dt / S
    h_z = None
    if tangents:
        h_z = phi[:, None] * tan.unit(layout.dt_index(mt.index), 1.0 / S)[None, :]
    x, P, x_z, P_z = partial_steps(model, mt.name, start, traj.p,
                                   None if traj.sensitivity is None
                                   else traj.sensitivity.p_select, h, h_z)
    return CheckPoints(mt.name, mt.index, "between", k, PointStates(
        x, P, start.u, start.t + h, x_z, P_z, u_z, None if h_z is None else start.t_z + h_z,
        start.theta_u, start.theta_u_z))


def _switch_side(model: CompiledModel, traj: PlannedTrajectory, j: int, post: bool):
    """The (batch-of-one) start of the extended branch of switch j: the switch state of the
    ante mode (its last interval's input) or the reset state of the post mode (first input)."""
    mt = traj.modes[j + 1] if post else traj.modes[j]
    k, s = (0, 0) if post else (mt.t.shape[0] - 1, mt.t.shape[1] - 1)
    tan = DecisionTangents(traj.layout)
    u_z = None if mt.x_z is None else tan.input(mt.index, k, model.n_u)
    one = (lambda a: None if a is None else a[k, s][None])
    start = PointStates(one(mt.x), one(mt.theta), mt.inputs[k][None], one(mt.t), one(mt.x_z),
                      one(mt.theta_z), None if u_z is None else u_z[None], one(mt.t_z),
                      one(mt.theta_u), one(mt.theta_u_z))
    return mt, k, start


def switch_time_tube(model: CompiledModel, traj: PlannedTrajectory, j: int,
                     uncertainty: UncertaintySet):
    """∂τ/∂θ of switch j (eq. 15), its tube ρ_τ = ‖(∂τ/∂θ) D‖ and their z-derivatives.

    Δτ = −(g_θ + g_x Θ⁻ + g_u Θ_u⁻)/(g_t + g_x fᵃ).  Returns (dτ/dθ, ρ_τ, ∂(dτ/dθ)/∂z, ∂ρ_τ/∂z);
    the derivatives are None without the second-order sensitivities ∂Θ/∂z.
    """
    mt, k, st = _switch_side(model, traj, j, post=False)
    tr = model.transition(mt.name, traj.layout.modes[j + 1])
    xs, us, ps, ti = model.x_slice, model.u_slice, model.p_slice, model.t_index
    Sel = traj.sensitivity.p_select
    want_z = st.theta_z is not None
    y = model.stack(st.x[0], st.u[0], traj.p, st.t[0])
    g = tr.guard(y, 2 if want_z else 1)
    fa_ev, _ = model.mode(mt.name).dynamics(y, 2 if want_z else 1)
    theta, Pu = st.theta[0], None if st.theta_u is None else st.theta_u[0]
    num = g.jac[xs] @ theta + g.jac[ps] @ Sel + (0.0 if Pu is None else g.jac[us] @ Pu)
    den = np.float64(g.jac[ti] + g.jac[xs] @ fa_ev.value)      # numpy: inf, not OverflowError
    dtau = -num / den
    rho = float(uncertainty.radius(dtau))
    if not want_z:
        return dtau, rho, None, None
    y_z = np.concatenate([st.x_z[0], st.u_z[0], np.zeros((model.n_p, traj.layout.n_z)),
                          st.t_z[0][None]], axis=0)
    gy_z = g.hess @ y_z                                  # ∂(∂g/∂y)/∂z  (n_y, n_z)
    fa_z = fa_ev.jac @ y_z
    num_z = (np.einsum("az,ap->pz", gy_z[xs], theta) + np.einsum("a,apz->pz", g.jac[xs],
                                                                 st.theta_z[0])
             + np.einsum("az,ap->pz", gy_z[ps], Sel))
    if Pu is not None:
        num_z = num_z + (np.einsum("az,ap->pz", gy_z[us], Pu)
                         + np.einsum("a,apz->pz", g.jac[us], st.theta_u_z[0]))
    den_z = gy_z[ti] + fa_ev.value @ gy_z[xs] + g.jac[xs] @ fa_z
    dtau_z = -num_z / den + np.outer(num, den_z) / den ** 2
    return dtau, rho, dtau_z, uncertainty.radius_jacobian(dtau, dtau_z)


def window_points(model: CompiledModel, traj: PlannedTrajectory, j: int,
                  uncertainty: UncertaintySet, fractions: Sequence[float],
                  early_branch: str = "post_backward", rho_cap: Optional[float] = None
                  ) -> tuple[CheckPoints, CheckPoints, float]:
    """The extended ante branch at τ + φρ_τ and the early side at τ − φρ_τ of switch j
    (φ ∈ ``fractions``): the post branch run backwards (eqs. 18–19, ``post_backward``) or
    the early systems just after their own touchdown (``reset_forward``,
    :func:`reset_forward_branch`); also returns ρ_τ.  ``rho_cap``: ρ_τ (held, zero
    z-derivative) at most this (:mod:`sqp_robust.tubes.window_cap`)."""
    if early_branch not in EARLY_BRANCHES:
        raise ValueError(f"early_branch: expected one of {EARLY_BRANCHES}, got {early_branch!r}")
    _, rho, _, rho_z = switch_time_tube(model, traj, j, uncertainty)
    if rho_cap is not None and not rho <= rho_cap:
        rho, rho_z = rho_cap, None if rho_z is None else np.zeros_like(rho_z)
    phi = np.asarray(fractions, dtype=float)
    out = []
    for post, sign in ((False, 1.0), (True, -1.0)):
        mt, k, _ = _switch_side(model, traj, j, post)
        if post and early_branch == "reset_forward":
            end = reset_forward_branch(model, traj, j, phi, rho, rho_z)
        else:
            end = _extended_branch(model, traj, j, post, sign * phi, rho, rho_z)
        out.append(CheckPoints(mt.name, mt.index, "post" if post else "ante",
                               np.full(phi.size, k), end, switch=j))
    return out[0], out[1], rho


def _extended_branch(model: CompiledModel, traj: PlannedTrajectory, j: int, post: bool,
                     signed_phi: np.ndarray, rho: float, rho_z: Optional[np.ndarray]
                     ) -> PointStates:
    """Switch j's ante (``post`` False) or post side's extended branch at τ + φρ_τ for the
    signed fractions φ (negative: backwards), with M sub-steps (:func:`branch_substeps`)."""
    mt, _, one = _switch_side(model, traj, j, post)
    rep = (lambda a: None if a is None else np.repeat(a, signed_phi.size, axis=0))
    start = PointStates(*(rep(getattr(one, f)) for f in PointStates.__dataclass_fields__))
    h = signed_phi * rho
    h_z = None
    if start.x_z is not None:
        h_z = np.outer(signed_phi, rho_z if rho_z is not None else np.zeros(traj.layout.n_z))
    M = branch_substeps(float(np.max(np.abs(h), initial=0.0)), mt.dt / traj.layout.substeps)
    return sub_stepped_branch(model, mt.name, start, traj.p, traj.sensitivity.p_select, h,
                              h_z, M)


def reset_forward_branch(model: CompiledModel, traj: PlannedTrajectory, j: int,
                         phi: np.ndarray, rho: float, rho_z: Optional[np.ndarray]
                         ) -> PointStates:
    """Early systems of switch j just after their own touchdown at τ − φρ_τ.

    The ante mode's switch state taken backwards by φρ_τ (its last input and Θ_u held,
    :func:`_extended_branch`), then the transition's reset there, x⁺ = T(x⁻) (eq. 12), with
    the sensitivity of the touchdown state at that instant, Θ⁺ = T_x Θ⁻ + T_u Θ_u⁻ + T_θ: eq.
    13 without its switch-time term (fᵖ − T_x fᵃ − T_t) ∂τ/∂θ, because a system touching down
    at τ − φρ_τ is reset at that time (the term would move it by (fᵖ − T_x fᵃ − T_t)φρ_τ
    to the time of the nominal switch; docs/notes/2026-12-25-early-branch.md).  With the
    z-tangents of x, Θ, t and both inputs; post-mode points with the post mode's first input
    and its Θ_u, as the post side of eqs. 18–20 uses.  The guard is not evaluated: the
    transversality of the planned switch is its own row."""
    back = _extended_branch(model, traj, j, False, -np.asarray(phi, dtype=float), rho, rho_z)
    ante, post = traj.modes[j], traj.modes[j + 1]
    tr = model.transition(ante.name, post.name)
    first = _switch_side(model, traj, j, post=True)[2]
    item = (lambda a, b: None if a is None else a[b])
    parts = [_touchdown_reset(model, tr, traj.p, traj.sensitivity.p_select, back.x[b],
                              back.u[b], float(back.t[b]), back.theta[b], item(back.theta_u, b),
                              item(back.x_z, b), item(back.u_z, b), item(back.t_z, b),
                              item(back.theta_z, b), item(back.theta_u_z, b))
             for b in range(back.x.shape[0])]
    stack = (lambda i: None if parts[0][i] is None else np.stack([q[i] for q in parts]))
    rep = (lambda a: None if a is None else np.repeat(a, back.x.shape[0], axis=0))
    return PointStates(stack(0), stack(1), rep(first.u), back.t, stack(2), stack(3),
                       rep(first.u_z), back.t_z, rep(first.theta_u), rep(first.theta_u_z))


def _touchdown_reset(model: CompiledModel, tr, p, S, x, u, t, P, Pu, x_z, u_z, t_z, P_z, Pu_z):
    """x⁺ = T(y⁻), Θ⁺ = T_y ∂y⁻/∂θ with ∂y⁻/∂θ = (Θ⁻, Θ_u⁻, S, 0), and their z-derivatives
    (the chain rule through T's first and second derivatives); Θ⁺_z needs ``P_z``."""
    xs, us, ps = model.x_slice, model.u_slice, model.p_slice
    want_tan = x_z is not None
    T = tr.reset(model.stack(x, u, p, t), derivative_order(True, want_tan, P_z is not None))
    y_theta = np.zeros((model.n_y, P.shape[1]))
    y_theta[xs], y_theta[ps] = P, S
    if Pu is not None:
        y_theta[us] = Pu
    theta = T.jac @ y_theta
    if not want_tan:
        return T.value, theta, None, None
    y_z = y_tangent(model, x_z, u_z, t_z)
    theta_z = None
    if P_z is not None:
        T2 = (T.hess.reshape(-1, model.n_y) @ y_z).reshape(model.n_x, model.n_y, -1)
        theta_z = np.einsum("iaz,ap->ipz", T2, y_theta) + np.einsum("ia,apz->ipz",
                                                                     T.jac[:, xs], P_z)
        if Pu is not None:
            theta_z = theta_z + np.einsum("ia,apz->ipz", T.jac[:, us], Pu_z)
    return T.value, theta, T.jac @ y_z, theta_z


# a window wider than this many plan sub-steps is integrated with sub-steps longer than the
# plan's (ρ_τ unbounded where the guard is nearly tangent: the line search rejects such points)
MAX_BRANCH_SUBSTEPS = 64


def branch_substeps(length: float, plan_substep: float) -> int:
    """The least number M of equal sub-steps of a branch of ``length`` no longer than the
    plan's sub-step (1 for a non-finite or zero length; at most MAX_BRANCH_SUBSTEPS)."""
    if not (np.isfinite(length) and np.isfinite(plan_substep)) or plan_substep <= 0.0:
        return 1
    return int(min(MAX_BRANCH_SUBSTEPS, max(1, np.ceil(length / plan_substep - 1e-12))))


def sub_stepped_branch(model: CompiledModel, mode_name: str, start: PointStates, p, S, h,
                       h_z, M: int) -> PointStates:
    """Every point b integrated over h[b] (negative: backwards) with M RK4 steps of h[b]/M,
    the input (and Θ_u) held as in one step: x, Θ and their z-tangents, exact derivatives of
    the M-step map (h_z[b] = ∂h[b]/∂z).  On the compiled kernels where they run
    (:func:`sqp_robust.tubes.compiled_branch.compiled_branch`, the same arithmetic); the
    NumPy reference is M calls of :func:`partial_steps`."""
    compiled = compiled_branch(model, mode_name, start, p, S, h, h_z, M)
    if compiled is not None:
        x, P, x_z, P_z, t, t_z = compiled
        return PointStates(x, P, start.u, t, x_z, P_z, start.u_z, t_z, start.theta_u,
                           start.theta_u_z)
    at = start
    for _ in range(M):
        step_z = None if h_z is None else h_z / M
        x, P, x_z, P_z = partial_steps(model, mode_name, at, p, S, h / M, step_z)
        at = PointStates(x, P, at.u, at.t + h / M, x_z, P_z, at.u_z,
                         None if step_z is None else at.t_z + step_z, at.theta_u,
                         at.theta_u_z)
    return at


def evaluate_check_points(model: CompiledModel, traj: PlannedTrajectory, cp: CheckPoints,
                          names: Sequence[str], uncertainty: UncertaintySet,
                          derivatives: str = "none") -> list[PathConstraint]:
    """c, ρ_c (eqs. 6–7, with the points' own Θ) and z-derivatives of the named constraints."""
    if not names:
        return []
    want_z = derivatives != "none" and cp.x_z is not None
    y = model.stack(cp.x, cp.u, traj.p, cp.t)
    y_z = None
    if want_z:
        n = cp.t.size
        y_z = np.concatenate([cp.x_z, cp.u_z, np.zeros((n, model.n_p, traj.layout.n_z)),
                              cp.t_z[:, None]], axis=1)
    S = None if traj.sensitivity is None else traj.sensitivity.p_select
    value, radius, value_z, radius_z = constraint_tubes(
        model, cp.mode, names, y, y_z, cp.theta, cp.theta_z, cp.theta_u, cp.theta_u_z, S,
        uncertainty, derivatives if want_z else "none")
    return [PathConstraint(cp.mode, cp.mode_index, name, cp.t, value[:, c], radius[:, c],
                           None if value_z is None else value_z[:, c],
                           None if radius_z is None else radius_z[:, c],
                           kind=cp.kind, intervals=cp.intervals)
            for c, name in enumerate(names)]


def guard_constraints(model: CompiledModel, source: str, target: str, names: Sequence[str],
                      y_ref: np.ndarray) -> list[str]:
    """The constraints among ``names`` of mode ``source`` that are the guard of the switch
    source → target itself (equal to it at points scattered around ``y_ref``): zero at the
    switch by construction, negative past it on the extended ante branch."""
    mode, tr = model.mode(source), model.transition(source, target)
    y = y_ref + 0.01 * np.random.default_rng(0).standard_normal((4, y_ref.size))
    with np.errstate(all="ignore"):
        g = tr.guard(y, 0).value.reshape(-1)
        c = mode.constraints(y, 0).value
    same = np.all(np.abs(c - g[:, None]) <= 1e-9 * (1.0 + np.abs(g[:, None])), axis=0)
    return [n for n in names if same[mode.constraint_names.index(n)]]


def window_constraints(model: CompiledModel, modes: Sequence[str],
                       robust: Sequence[tuple[str, str]], y_ref: np.ndarray,
                       vanishing=frozenset()
                       ) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """Per planned switch j: the robust constraints imposed on its extended ante branch (all
    of mode j's but the guard itself, :func:`guard_constraints`) and post branch (mode j+1's
    but those that vanish at its start, ``vanishing`` (mode index, name): 0 at the switch by
    construction, negative on the branch before it)."""
    out = []
    for j in range(len(modes) - 1):
        ante = [c for m, c in robust if m == modes[j]]
        skip = set(guard_constraints(model, modes[j], modes[j + 1], ante, y_ref))
        out.append((tuple(c for c in ante if c not in skip),
                    tuple(c for m, c in robust if m == modes[j + 1]
                          and (j + 1, c) not in vanishing)))
    return tuple(out)
