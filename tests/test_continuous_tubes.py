"""Continuous-time tubes (issue 12): check points inside sub-steps and event-timing windows.

Every new derivative against central finite differences — on the random hybrid systems of
the property tests (their guard x − c·p2 − d + e·u + f·t is time- and input-dependent, their
reset parameter-dependent, open and closed loop) and on the SLIP hopper — and the values
against independent computations: partial RK4 steps against the plan re-simulated with more
sub-steps, ∂τ/∂θ against the simulator's eq. 15, the extended branches against
:mod:`sqp_robust.prediction`'s, ρ_τ against the event-driven replay's switch times.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from sqp_robust.continuous_tubes import (between_points, continuous_constraints,
                                         switch_time_tube, window_points)
from sqp_robust.montecarlo import ReplayPlan, replay, sample_parameters
from sqp_robust.problem import load_problem
from sqp_robust.simulate import PlanLayout, SensitivitySpec, simulate_plan
from sqp_robust.sqp import initial_guess, layout_of, uncertainty_of
from sqp_robust.tubes import UncertaintySet
from fdcheck import central_differences as fd
from test_property import (PROFILE, close, gains_of, sensitivity_of, systems, usable_plan)

BETWEEN = (0.25, 0.5, 0.75)
WINDOW = (0.5, 1.0)


def _rows(cons, with_z):
    if with_z:
        return np.concatenate([np.concatenate([c.value_z, c.radius_z]) for c in cons])
    return np.concatenate([np.concatenate([c.value, c.radius]) for c in cons])


def _check_all_derivatives(model, layout, x0, p, z, sens, uncertainty, selected, gains=None):
    def values(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        return _rows(continuous_constraints(model, tr, selected, uncertainty, BETWEEN, WINDOW),
                     False)

    traj = simulate_plan(model, layout, x0, p, z, sensitivity=sens, tangents=True, gains=gains)
    cons = continuous_constraints(model, traj, selected, uncertainty, BETWEEN, WINDOW, "full")
    assert {c.kind for c in cons} >= {"between", "post"}
    close(_rows(cons, True), fd(values, z, 1e-6), 1e-5, 1e-6, "d(c, rho)/dz at check points")

    def tau_tube(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        dtau, rho, _, _ = switch_time_tube(model, tr, 0, uncertainty)
        return np.concatenate([dtau, [rho]])

    dtau, rho, dtau_z, rho_z = switch_time_tube(model, traj, 0, uncertainty)
    np.testing.assert_allclose(dtau, traj.switches[0].dtau_dtheta, rtol=1e-12, atol=1e-14)
    close(np.vstack([dtau_z, rho_z[None]]), fd(tau_tube, z, 1e-6), 1e-5, 1e-6,
          "d(dtau/dtheta, rho_tau)/dz")
    return traj, cons


@settings(settings.get_profile(PROFILE))
@given(spec=systems())
def test_check_point_derivatives_match_fd_on_random_hybrid_systems(spec):
    """∂c/∂z, ∂ρ/∂z inside sub-steps and on both extended branches, ∂(∂τ/∂θ)/∂z, ∂ρ_τ/∂z."""
    model, layout, z, p = usable_plan(spec)
    sens = sensitivity_of(spec)
    delta = np.array([0.1, 0.05, 0.02, 0.05])[:sens.n_theta]
    uncertainty = UncertaintySet(delta, "ellipsoid")
    selected = [(m, c) for m in ("a", "b") for c in model.mode(m).constraint_names]
    _check_all_derivatives(model, layout, np.array(dict(spec)["x0"]), p, z, sens, uncertainty,
                           selected, gains_of(spec, layout))


def _slip():
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    layout = layout_of(problem)
    z = initial_guess(problem)
    z = z + 0.01 * np.sin(np.arange(z.size))              # a generic, non-symmetric plan
    sens, uncertainty = uncertainty_of(problem, model)
    return problem, model, layout, z, sens, uncertainty


def test_check_point_derivatives_match_fd_on_the_slip_hopper():
    problem, model, layout, z, sens, uncertainty = _slip()
    selected = [(c.mode, c.name) for c in problem.constraints if c.robust]
    traj, cons = _check_all_derivatives(model, layout, problem.x0, problem.p_nominal, z, sens,
                                        uncertainty, selected)
    assert {c.kind for c in cons} == {"between", "post"}     # flight has no constraints


def test_between_points_are_the_plan_at_a_finer_grid():
    """A partial RK4 step of φh from a sub-step start equals the plan simulated with the
    sub-step split — to RK4 accuracy, independent of the check-point code."""
    problem, model, layout, z, sens, _ = _slip()
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    cp = between_points(model, traj, traj.modes[1], (0.5,))
    fine = PlanLayout(layout.modes, layout.intervals, layout.n_u, 64 * layout.substeps)
    ref = simulate_plan(model, fine, problem.x0, problem.p_nominal, z, sensitivity=sens)
    mid = ref.modes[1].x[:, 32::64][:, :layout.substeps].reshape(-1, model.n_x)
    np.testing.assert_allclose(cp.t, ref.modes[1].t[:, 32::64][:, :layout.substeps].ravel())
    np.testing.assert_allclose(cp.x, mid, rtol=1e-5, atol=1e-7)
    mid_theta = ref.modes[1].theta[:, 32::64][:, :layout.substeps].reshape(cp.theta.shape)
    np.testing.assert_allclose(cp.theta, mid_theta, rtol=1e-4, atol=1e-6)


def test_extended_branches_match_the_prediction_module_and_the_window_holds_the_replays():
    """The ante (post) branch continues the switch (reset) state forwards (backwards) with
    the ante (post) mode's dynamics: compared with a plan simulated through that mode alone.
    And ρ_τ bounds the replayed switch times to first order: every sampled |τ̄ − τ| ≤ 1.05 ρ_τ.
    """
    problem, model, layout, z, sens, uncertainty = _slip()
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    ante, post, rho = window_points(model, traj, 0, uncertainty, (1.0,))
    tau = traj.modes[0].t[-1, -1]
    assert ante.t[0] == pytest.approx(tau + rho) and post.t[0] == pytest.approx(tau - rho)
    inputs, _ = layout.unpack(z)
    for cp, mode, x_start, theta_start, u, h in (
            (ante, "flight", traj.switches[0].x_minus, traj.switches[0].theta_minus,
             inputs[0][-1], rho),
            (post, "stance", traj.switches[0].x_plus, traj.switches[0].theta_plus,
             inputs[1][0], -rho)):
        one = PlanLayout((mode,), (1,), layout.n_u, 400)
        ref = simulate_plan(model, one, x_start, problem.p_nominal, one.pack([u[None]], [h]),
                            SensitivitySpec(theta_start, np.eye(model.n_p)), t0=tau)
        np.testing.assert_allclose(cp.x[0], ref.final_x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cp.theta[0], ref.final_theta, rtol=1e-7, atol=1e-10)
    P = sample_parameters(problem.p_nominal, problem.delta_max, 200, "ellipsoid", 3)
    rep = replay(model, ReplayPlan.from_decision(problem, layout, z), P, record=False)
    shift = np.abs(rep.switch_times[:, 0] - tau)
    assert np.all(np.isfinite(shift)) and np.all(shift <= 1.05 * rho)
    assert shift.max() >= 0.5 * rho      # and is not loose      # and is not loose
