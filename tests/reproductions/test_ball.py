"""Bouncing ball (PROBLEMS.md §1): hybrid sensitivity against the closed form."""

import numpy as np
import pytest
import sympy as sp

from sqp_robust.model.compiled import load_model
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan

FORCE, T_END = 10.0, 0.6


def closed_form():
    """x(t; p, x0) and its derivatives in p and x0, before and after the impact."""
    t, p1, p2, p3, x0, v0 = sp.symbols("t p1 p2 p3 x0 v0")
    a = p1 * FORCE
    tau = (v0 + sp.sqrt(v0 ** 2 + 2 * a * (x0 - p3))) / a
    before = sp.Matrix([x0 + v0 * t - a * t ** 2 / 2, v0 - a * t])
    v_minus = v0 - a * tau
    after = sp.Matrix([p3 - p2 * v_minus * (t - tau) - a * (t - tau) ** 2 / 2,
                       -p2 * v_minus - a * (t - tau)])
    args = (t, p1, p2, p3, x0, v0)
    out = {}
    for name, expr in (("before", before), ("after", after)):
        out[name] = sp.lambdify(args, expr)
        out[name + "_p"] = sp.lambdify(args, expr.jacobian([p1, p2, p3]))
        out[name + "_x0"] = sp.lambdify(args, expr.jacobian([x0, v0]))
    out["tau"] = sp.lambdify(args[1:], tau)
    return out


def nominal_plan(N1=60, N2=60, substeps=4):
    model = load_model("bouncing_ball")
    tau = np.sqrt(2 * 0.5 / FORCE)
    layout = PlanLayout(("falling", "rising"), (N1, N2), 1, substeps)
    z = layout.pack([np.full((N1, 1), FORCE), np.full((N2, 1), FORCE)],
                    [tau / N1, (T_END - tau) / N2])
    spec = SensitivitySpec.with_initial_state(2, 3)
    return model, simulate_plan(model, layout, [0.5, 0.0], [1.0, 1.0, 0.0], z, sensitivity=spec)


def test_pi_and_psi_match_closed_form_away_from_impact():
    cf = closed_form()
    model, traj = nominal_plan()
    tau = cf["tau"](1.0, 1.0, 0.0, 0.5, 0.0)
    worst = 0.0
    for mt, key in zip(traj.modes, ("before", "after")):
        for t, x, theta in zip(mt.t.reshape(-1), mt.x.reshape(-1, 2),
                               mt.theta.reshape(-1, 2, 5)):
            if abs(t - tau) <= 0.02:
                continue
            args = (t, 1.0, 1.0, 0.0, 0.5, 0.0)
            exact_x = np.array(cf[key](*args), dtype=float).ravel()
            exact = np.hstack([np.array(cf[key + "_p"](*args), dtype=float),
                               np.array(cf[key + "_x0"](*args), dtype=float)])
            np.testing.assert_allclose(x, exact_x, rtol=1e-9, atol=1e-12)
            scale = np.maximum(np.abs(exact), 1e-3 * np.abs(exact).max())
            worst = max(worst, float(np.max(np.abs(theta - exact) / scale)))
    assert worst < 1e-6, worst


def test_saltation_matrix_and_switch_time_sensitivity():
    model, traj = nominal_plan()
    sw = traj.switches[0]
    a, v_minus = FORCE, -np.sqrt(2 * 0.5 * FORCE)
    # Ξ = T_x + (fᵖ − T_x fᵃ) g_x / (g_x fᵃ) for T = (x, −e ẋ), e = 1
    expected = np.array([[-1.0, 0.0], [-a * 2.0 / v_minus, -1.0]])
    np.testing.assert_allclose(sw.saltation, expected, rtol=1e-10, atol=1e-10)
    # Ψ after the impact is the saltation matrix times Ψ before it (Remark 2)
    np.testing.assert_allclose(sw.theta_plus[:, 3:], sw.saltation @ sw.theta_minus[:, 3:],
                               rtol=1e-12, atol=1e-12)
    # eq. 15: Δτ = −(g_x Π + g_p)/(g_x fᵃ); closed form ∂τ/∂p = (−τ/(2p₁), 0, −1/(a τ))
    tau = np.sqrt(0.1)
    np.testing.assert_allclose(sw.dtau_dtheta[:3], [-tau / 2, 0.0, -1.0 / (a * tau)], rtol=1e-9)


@pytest.mark.parametrize("substeps", [1, 4])
def test_guard_is_zero_at_nominal_switch(substeps):
    _, traj = nominal_plan(20, 20, substeps)
    assert abs(traj.switches[0].guard) < 1e-12
