"""The reset map and the hybrid sensitivity reset of eq. 13 at a planned switch, with its
z-derivative (second-order sensitivities) and the switch-time sensitivity of eq. 15."""

from __future__ import annotations

import numpy as np

from sqp_robust.compiled.model import CompiledModel, CompiledTransition
from sqp_robust.simulation.flow import derivative_order, y_tangent
from sqp_robust.simulation.trajectory import TransversalityError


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
        y_minus_z = y_tangent(model, x_z, u_minus_z, t_z)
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
            y_plus_z = y_tangent(model, x_plus_z, u_plus_z, t_z)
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
