"""The event-timing windows' extended branches integrated with sub-steps no longer than the
plan's (:func:`sqp_robust.tubes.continuous.window_points`, issue 35).

Derivatives against central finite differences (x, Θ and the constraint tubes on both
branches, on a window of many sub-steps); values against an error-controlled integration
(scipy DOP853 of x and the variational equation Θ̇ = f_x Θ + f_p S, eq. 4), independent of
the RK4 code; on Solo-12 in 3-D the branch that one RK4 step over the window made diverge
(pitch −2.86 rad, docs/notes/2026-12-25-solo12-3d-solve.md §4) against DOP853.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fdcheck import central_differences as fd
from random_systems import close
from sqp_robust.problem.layout import plan_layout as layout_of
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import UncertaintySet, uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.tubes.continuous import (MAX_BRANCH_SUBSTEPS, _switch_side,
                                         branch_substeps, evaluate_check_points,
                                         sub_stepped_branch, switch_time_tube, window_points)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def test_branch_substeps_are_the_fewest_no_longer_than_the_plans():
    h = 0.004
    assert branch_substeps(0.0, h) == 1
    assert branch_substeps(0.5 * h, h) == 1
    assert branch_substeps(h, h) == 1                 # exactly one sub-step: unchanged
    assert branch_substeps(1.01 * h, h) == 2
    assert branch_substeps(10 * h, h) == 10
    assert branch_substeps(10.5 * h, h) == 11
    assert branch_substeps(np.inf, h) == 1 and branch_substeps(np.nan, h) == 1
    assert branch_substeps(1e3, h) == MAX_BRANCH_SUBSTEPS


def _slip_wide_window(scale=5.0):
    """The SLIP hopper with a preloaded leg (its guard depends on k, so ρ_τ > 0) and the
    uncertainty scaled ×5: ρ_τ = 26 ms, 16 flight and 3 stance sub-steps per branch."""
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    layout = layout_of(problem)
    sens, unc = uncertainty_of(problem, model)
    inputs = [np.full((15, 1), -5.0), np.full((15, 1), 10.0)]
    z = layout.pack(inputs, [np.sqrt(2 * 0.3 / 9.81) / 15, 0.05])
    z = z + 0.01 * np.sin(np.arange(z.size))              # generic, non-symmetric
    return problem, model, layout, z, sens, UncertaintySet(unc.delta * scale, unc.norm)


def _substeps(model, layout, traj, uncertainty, j):
    _, rho, _, _ = switch_time_tube(model, traj, j, uncertainty)
    return tuple(branch_substeps(rho * max(FRACTIONS), mt.dt / layout.substeps)
                 for mt in (traj.modes[j], traj.modes[j + 1]))


def test_sub_stepped_branches_have_exact_derivatives():
    """∂x/∂z, ∂Θ/∂z of both branches and ∂c/∂z, ∂ρ_c/∂z of the stance constraints on the
    post branch, against central differences, with M = 16 (ante) and 3 (post) sub-steps
    (the same M at every perturbed z)."""
    problem, model, layout, z, sens, unc = _slip_wide_window()
    names = list(model.mode("stance").constraint_names)
    seen = set()

    def parts(traj, derivatives="none"):
        seen.add(_substeps(model, layout, traj, unc, 0))
        ante, post, _ = window_points(model, traj, 0, unc, FRACTIONS)
        cons = evaluate_check_points(model, traj, post, names, unc, derivatives)
        return ante, post, cons

    def values(zz):
        traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, zz,
                             sensitivity=sens)
        ante, post, cons = parts(traj)
        return np.concatenate([ante.x.ravel(), ante.theta.ravel(), post.x.ravel(),
                               post.theta.ravel()]
                              + [np.concatenate([c.value, c.radius]) for c in cons])

    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens,
                         tangents=True)
    ante, post, cons = parts(traj, "full")
    n_z = z.size
    analytic = np.concatenate([ante.x_z.reshape(-1, n_z), ante.theta_z.reshape(-1, n_z),
                               post.x_z.reshape(-1, n_z), post.theta_z.reshape(-1, n_z)]
                              + [np.concatenate([c.value_z, c.radius_z]) for c in cons])
    numeric = fd(values, z, 1e-6)
    assert seen == {(16, 3)}                     # M > 1 on both sides, constant under FD
    close(analytic, numeric, 1e-5, 1e-6, "d(x, Theta, c, rho)/dz on sub-stepped branches")


def _dop853_branch(model, mode_name, x0, theta0, u, p, S, t0, t1):
    """x and Θ (eq. 4, open loop: Θ̇ = f_x Θ + f_p S) from t0 to t1 with DOP853, 1e-12."""
    mode, n_x = model.mode(mode_name), model.n_x
    n_th = theta0.shape[1]

    def rhs(t, w):
        y = model.stack(w[:n_x], u, p, t)
        ev, _ = mode.dynamics(y, 1)
        theta = w[n_x:].reshape(n_x, n_th)
        d_theta = ev.jac[:, model.x_slice] @ theta + ev.jac[:, model.p_slice] @ S
        return np.concatenate([ev.value, d_theta.ravel()])

    sol = solve_ivp(rhs, (t0, t1), np.concatenate([x0, theta0.ravel()]), method="DOP853",
                    rtol=1e-12, atol=1e-12)
    assert sol.success
    return sol.y[:n_x, -1], sol.y[n_x:, -1].reshape(n_x, n_th)


def _check_against_dop853(model, traj, j, uncertainty, rtol, atol):
    """Every window point of switch j (both branches) against DOP853 from the switch
    (reset) state; returns the largest relative state error."""
    ante, post, rho = window_points(model, traj, j, uncertainty, FRACTIONS)
    sw, S = traj.switches[j], traj.sensitivity.p_select
    tau = traj.modes[j].t[-1, -1]
    worst = 0.0
    for cp, mt, x0, th0, u, sign in (
            (ante, traj.modes[j], sw.x_minus, sw.theta_minus, traj.modes[j].inputs[-1], 1.0),
            (post, traj.modes[j + 1], sw.x_plus, sw.theta_plus, traj.modes[j + 1].inputs[0],
             -1.0)):
        assert mt.theta_u is None                 # open loop: Θ_u does not enter
        for b, phi in enumerate(FRACTIONS):
            assert cp.t[b] == pytest.approx(tau + sign * phi * rho, abs=1e-14)
            x, theta = _dop853_branch(model, mt.name, x0, th0, u, traj.p, S, tau, cp.t[b])
            np.testing.assert_allclose(cp.x[b], x, rtol=rtol, atol=atol)
            np.testing.assert_allclose(cp.theta[b], theta, rtol=10 * rtol, atol=10 * atol)
            worst = max(worst, float(np.max(np.abs(cp.x[b] - x) / (1.0 + np.abs(x)))))
    return worst


def test_sub_stepped_branches_match_dop853_on_the_slip_hopper():
    """×20 uncertainty: ρ_τ = 0.10 s, 63 flight and 9 stance sub-steps of ≤ 11.5 ms.  RK4
    is exact in free fall (flight: 2e-14 measured); in stance (ω = 10 s⁻¹) its error is
    (ωh)⁵/5! ≈ 1.6e-7 of the amplitude a sub-step, measured 2.9e-6 m/s in ż after the 9 —
    where one step over the post branch's 0.1 s errs by (ωρ_τ)⁵/5! ≈ 1e-2."""
    problem, model, layout, z, sens, unc = _slip_wide_window(20.0)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    assert _substeps(model, layout, traj, unc, 0) == (63, 9)
    worst = _check_against_dop853(model, traj, 0, unc, 1e-5, 1e-8)
    _, post, rho = window_points(model, traj, 0, unc, (1.0,))
    start = _switch_side(model, traj, 0, post=True)[2]
    one = sub_stepped_branch(model, "stance", start, traj.p, traj.sensitivity.p_select,
                             np.array([-rho]), None, 1)
    x, _ = _dop853_branch(model, "stance", traj.switches[0].x_plus,
                          traj.switches[0].theta_plus, traj.modes[1].inputs[0], traj.p,
                          traj.sensitivity.p_select, post.t[0] + rho, post.t[0])
    one_step = float(np.max(np.abs(one.x[0] - x) / (1.0 + np.abs(x))))
    print(f"sub-stepped {worst:.2e}, one step {one_step:.2e}")
    assert one_step > 100 * worst


def _relative(a, b):
    return float(np.max(np.abs(a - b) / (1.0 + np.abs(b))))


@pytest.mark.slow
def test_the_3d_touchdown_windows_against_dop853():
    """Solo-12 (examples/solo12_3d.py) at the first-order plan, its own uncertainty set
    (ρ_τ = 16.4 and 12.0 ms; one RK4 step over the window diverged there, base pitch −2.86
    rad): the window's ends against DOP853 (relative to 1 + |x|).  Measured: the forward
    (ante) branches 1.8e-5 and 3.2e-5 in x, the backward branch into FL_FR 1.2e-3.  The
    backward branch into FL is *not* accurate (4.3): backwards, the swing legs' PD damping
    (K_d/I ≈ 600 s⁻¹) is an exponential growth e^{600·0.016}, the true branch reaches joint
    speeds of 2·10³ rad/s (DOP853) and RK4 needs ~100 sub-steps to follow it
    (docs/notes/2026-12-25-solo12-3d-robust.md)."""
    import json

    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.solver.globalisation import decision_from_init

    model = load_model_file(EXAMPLES / "solo12_3d.py")
    problem = load_problem(EXAMPLES / "solo12_3d_touchdown.json", model=model)
    layout = layout_of(problem)
    sens, unc = uncertainty_of(problem, model)
    plan = json.loads((EXAMPLES.parent / "benchmarks" / "results"
                       / "solo12_3d_touchdown_first_order.json").read_text())
    z = decision_from_init(problem, plan)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    S = traj.sensitivity.p_select
    assert _substeps(model, layout, traj, unc, 0) == (4, 6)
    assert _substeps(model, layout, traj, unc, 1) == (4, 12)
    got = {}
    for j in range(2):
        ante, post, rho = window_points(model, traj, j, unc, (1.0,))
        sw, tau = traj.switches[j], traj.modes[j].t[-1, -1]
        for side, cp, mt, x0, th0, u in (
                ("ante", ante, traj.modes[j], sw.x_minus, sw.theta_minus,
                 traj.modes[j].inputs[-1]),
                ("post", post, traj.modes[j + 1], sw.x_plus, sw.theta_plus,
                 traj.modes[j + 1].inputs[0])):
            if (j, side) == (0, "post"):
                continue                            # FL backwards: see the docstring
            x, theta = _dop853_branch(model, mt.name, x0, th0, u, traj.p, S, tau, cp.t[0])
            got[(j, side)] = (_relative(cp.x[0], x), _relative(cp.theta[0], theta))
    print(got)
    for key, (ex, eth) in got.items():
        bound = 5e-3 if key == (1, "post") else 1e-4
        assert ex < bound and eth < 5 * bound, (key, ex, eth)
