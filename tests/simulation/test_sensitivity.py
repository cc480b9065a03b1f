"""Sensitivities of the planned simulation against finite differences and closed forms."""

import numpy as np
import pytest

from sqp_robust.model.compiled import load_model
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.tubes.path import evaluate_path_constraints
from fdcheck import central_differences as _fd


def _slip_plan(N=4, substeps=2):
    layout = PlanLayout(("flight", "stance"), (N, N), 1, substeps)
    rng = np.random.default_rng(3)
    z = layout.pack([rng.uniform(-8, -2, (N, 1)), rng.uniform(0, 20, (N, 1))], [0.02, 0.04])
    return load_model("slip_hopper"), layout, z


def _points(traj):
    return np.concatenate([m.x.reshape(-1) for m in traj.modes] + [traj.final_x])


def _thetas(traj):
    return np.concatenate([m.theta.reshape(-1) for m in traj.modes] + [traj.final_theta.ravel()])


@pytest.mark.parametrize("initial_state", [False, True])
def test_theta_before_the_switch_is_exact_derivative_of_discrete_trajectory(initial_state):
    """Before the first switch Θ is the exact derivative of the RK4 trajectory (discrete eq. 4).

    After a switch it is not the derivative of the fixed-node plan but of the event-driven
    trajectory (eq. 13 includes the switch-time shift): see tests/reproductions/test_ball.py.
    """
    model, layout, z = _slip_plan()
    x0, p = np.array([0.5, 0.0]), model.nominal_parameters
    spec = (SensitivitySpec.with_initial_state if initial_state else SensitivitySpec.parameters)(
        2, 2)
    traj = simulate_plan(model, layout, x0, p, z, sensitivity=spec)

    def states(theta):
        traj_p = simulate_plan(model, layout, x0 + spec.theta0 @ theta, p + spec.p_select @ theta,
                               z)
        return traj_p.modes[0].x.reshape(-1)

    fd = _fd(states, np.zeros(spec.n_theta), 1e-6)
    analytic = traj.modes[0].theta.reshape(-1, spec.n_theta)
    np.testing.assert_allclose(analytic, fd, rtol=1e-7, atol=1e-8)


def test_state_and_sensitivity_tangents_match_finite_differences():
    model, layout, z = _slip_plan()
    x0, p = np.array([0.5, 0.0]), model.nominal_parameters
    spec = SensitivitySpec.parameters(2, 2)
    traj = simulate_plan(model, layout, x0, p, z, sensitivity=spec, tangents=True)
    fd_x = _fd(lambda zz: _points(simulate_plan(model, layout, x0, p, zz)), z, 1e-6)
    an_x = np.concatenate([m.x_z.reshape(-1, layout.n_z) for m in traj.modes]
                          + [traj.final_x_z])
    np.testing.assert_allclose(an_x, fd_x, rtol=1e-6, atol=1e-6)
    fd_th = _fd(lambda zz: _thetas(simulate_plan(model, layout, x0, p, zz, sensitivity=spec)),
                z, 1e-6)
    an_th = np.concatenate([m.theta_z.reshape(-1, layout.n_z) for m in traj.modes])
    np.testing.assert_allclose(an_th, fd_th[:an_th.shape[0]], rtol=1e-5, atol=1e-5)
    g_fd = _fd(lambda zz: np.array([simulate_plan(model, layout, x0, p, zz).switches[0].guard]),
               z, 1e-6)
    np.testing.assert_allclose(traj.switches[0].guard_z, g_fd[0], rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("norm", ["ellipsoid", "box"])
def test_tube_radius_jacobian_matches_finite_differences(norm):
    model, layout, z = _slip_plan()
    x0, p = np.array([0.5, 0.0]), model.nominal_parameters
    spec = SensitivitySpec.parameters(2, 2)
    delta = np.array([0.1, 10.0])
    sel = [("stance", "z"), ("stance", "F_z"), ("flight", "foot_height")]

    def radii(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=spec)
        cons = evaluate_path_constraints(model, tr, sel, UncertaintySet(delta, norm))
        return np.concatenate([np.concatenate([c.value, c.radius]) for c in cons])

    traj = simulate_plan(model, layout, x0, p, z, sensitivity=spec, tangents=True)
    cons = evaluate_path_constraints(model, traj, sel, UncertaintySet(delta, norm), "full")
    analytic = np.concatenate([np.concatenate([c.value_z, c.radius_z]) for c in cons])
    fd = _fd(radii, z, 1e-6)
    np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-5)
