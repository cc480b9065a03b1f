"""Lagrangian modes and plastic impacts of the planar quadruped (PROBLEMS.md §3).

The generated module only provides M, Q, J_c, J̇_c q̇ and c(y, λ); accelerations, contact forces
and the impact reset come from the KKT solves of :mod:`sqp_robust.model.compiled` and their implicit
first and second derivatives.  These are checked here against central finite differences (the
second derivatives by differencing the analytic Jacobian), on a batch of random points near the
initial pose, together with the physics they must reproduce.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sqp_robust.model.compiled import load_model
from sqp_robust.models import planar_quadruped as pq

MODEL = load_model("planar_quadruped")
N_Q = MODEL.n_q
STEP = 1e-6
CONTACT_MODES = ("front_stance", "double_stance")


def random_points(seed: int, batch: int = 3) -> np.ndarray:
    """y = (x, u, p, t) near (x₀, 0, p_n, 0), shape (batch, n_y)."""
    rng = np.random.default_rng(seed)
    x = np.array(pq.Q0 + pq.QDOT0) + np.concatenate(
        [rng.uniform(-0.05, 0.05, (batch, N_Q)), rng.uniform(-0.3, 0.3, (batch, N_Q))], axis=1)
    u = rng.uniform(-1.0, 1.0, (batch, MODEL.n_u))
    p = MODEL.nominal_parameters * (1.0 + rng.uniform(-0.05, 0.05, (batch, MODEL.n_p)))
    return MODEL.stack(x, u, p, rng.uniform(0.0, 0.5, batch))


def central_difference(fun, y: np.ndarray, step: float = STEP) -> np.ndarray:
    """∂fun/∂y by central differences: fun (…, *shape) → (…, *shape, n_y), over the batch."""
    columns = []
    for a in range(y.shape[-1]):
        e = np.zeros(y.shape[-1])
        e[a] = step
        columns.append((fun(y + e) - fun(y - e)) / (2 * step))
    return np.stack(columns, axis=-1)


def fd_error(analytic: np.ndarray, numeric: np.ndarray) -> float:
    """max |analytic − numeric| relative to max(1, max |analytic|) over the whole array."""
    assert analytic.shape == numeric.shape
    return float(np.max(np.abs(analytic - numeric)) / max(1.0, np.max(np.abs(analytic))))


# first derivatives: h = 1e-6 gives truncation ~1e-12 and rounding ~1e-10 relative error;
# second derivatives difference the analytic Jacobian, so the same bound applies.
TOL = 1e-8


def check_derivatives(evaluate, y: np.ndarray) -> tuple[float, float]:
    """FD check of an Evaluation-valued ``evaluate(y, order)``; returns the two errors."""
    ev = evaluate(y, 2)
    np.testing.assert_allclose(evaluate(y, 0).value, ev.value, rtol=1e-14, atol=1e-14)
    e1 = fd_error(ev.jac, central_difference(lambda z: evaluate(z, 0).value, y))
    e2 = fd_error(ev.hess, central_difference(lambda z: evaluate(z, 1).jac, y))
    assert e1 < TOL and e2 < TOL, (e1, e2)
    return e1, e2


@pytest.mark.parametrize("mode", [m.name for m in MODEL.modes])
def test_mode_derivatives(mode):
    compiled = MODEL.mode(mode)
    y = random_points(1)
    check_derivatives(lambda z, order: compiled.dynamics(z, order)[0], y)
    if compiled.contacts:
        check_derivatives(lambda z, order: compiled.dynamics(z, order)[1], y)
    check_derivatives(compiled.constraints, y)


@pytest.mark.parametrize("transition", [(t.source, t.target) for t in MODEL.transitions])
def test_transition_derivatives(transition):
    tr = MODEL.transition(*transition)
    y = random_points(2)
    check_derivatives(tr.reset, y)
    check_derivatives(tr.guard, y)


def test_batch_axis_matches_single_points():
    y = random_points(3)
    for mode in MODEL.modes:
        batch, _ = mode.dynamics(y, 2)
        for i in range(y.shape[0]):
            single, _ = mode.dynamics(y[i], 2)
            np.testing.assert_allclose(batch.hess[i], single.hess, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("mode", CONTACT_MODES)
def test_contact_feet_do_not_accelerate(mode):
    compiled = MODEL.mode(mode)
    y = random_points(4)
    qdd = compiled.dynamics(y)[0].value[..., N_Q:]
    J = compiled.contact_jacobian(y, 0).value
    bias = getattr(MODEL.module, f"{mode}_Jdqd")(y)
    accel = np.einsum("...ij,...j->...i", J, qdd) + bias
    assert np.max(np.abs(accel)) < 1e-9


@pytest.mark.parametrize("mode", CONTACT_MODES)
def test_contact_forces_are_ground_forces_on_the_feet(mode):
    """λ is the force of the ground on the feet: with massless legs the body obeys
    m ẍ = Σ F_x and m z̈ = Σ F_z − m g; landing at the rest pose the ground pushes up."""
    compiled = MODEL.mode(mode)
    y = random_points(7)
    ev, forces = compiled.dynamics(y)
    m = y[..., MODEL.p_slice][..., 0]
    fx, fz = forces.value[..., 0::2].sum(axis=-1), forces.value[..., 1::2].sum(axis=-1)
    np.testing.assert_allclose(m * ev.value[..., N_Q], fx, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(m * (ev.value[..., N_Q + 1] + 9.81), fz, rtol=1e-10, atol=1e-10)
    rest = MODEL.stack(np.array(pq.Q0 + (0.0,) * N_Q), np.zeros(MODEL.n_u),
                       MODEL.nominal_parameters, 0.0)
    assert np.all(compiled.dynamics(rest)[1].value[1::2] > 0)


@pytest.mark.parametrize("transition", [(t.source, t.target) for t in MODEL.transitions])
def test_plastic_impact_stops_feet_and_dissipates(transition):
    tr = MODEL.transition(*transition)
    target = MODEL.mode(tr.target)
    y = random_points(5)
    x_plus = tr.reset(y).value
    np.testing.assert_array_equal(x_plus[..., :N_Q], y[..., :N_Q])
    J = target.contact_jacobian(y, 0).value
    M = target.mass_matrix(y, 0).value
    qd_minus, qd_plus = y[..., N_Q:2 * N_Q], x_plus[..., N_Q:]
    assert np.max(np.abs(np.einsum("...ij,...j->...i", J, qd_plus))) < 1e-12
    energy = [0.5 * np.einsum("...i,...ij,...j->...", v, M, v) for v in (qd_minus, qd_plus)]
    assert np.all(energy[1] <= energy[0] + 1e-12)
    assert np.all(energy[1] < energy[0])    # the random approach velocities are not tangential


def test_front_stance_foot_drift():
    """RK4 with h = 0.0025 s for 0.2 s from a pinned front foot: the foot stays put."""
    import sympy as sp

    model = pq.build_model()
    foot = sp.lambdify(model.coordinates, model.contact_point("front"), "numpy")
    tr = MODEL.transition("flight", "front_stance")
    p, u = MODEL.nominal_parameters, np.zeros(MODEL.n_u)
    x = np.array(pq.Q0 + pq.QDOT0)
    x[1] -= tr.guard(MODEL.stack(x, u, p, 0.0)).value       # front foot on the ground
    x = tr.reset(MODEL.stack(x, u, p, 0.0)).value           # and at rest
    mode = MODEL.mode("front_stance")
    start = np.ravel(foot(*x[:N_Q]))
    assert abs(start[1]) < 1e-15

    def f(state, t):
        return mode.dynamics(MODEL.stack(state, u, p, t))[0].value

    h, t = 0.0025, 0.0
    for _ in range(80):
        k1 = f(x, t)
        k2 = f(x + h / 2 * k1, t + h / 2)
        k3 = f(x + h / 2 * k2, t + h / 2)
        k4 = f(x + h * k3, t + h)
        x, t = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
    assert np.max(np.abs(np.ravel(foot(*x[:N_Q])) - start)) < 1e-5
    assert np.max(np.abs(x[N_Q:] - pq.QDOT0)) > 0.1        # the rest of the body did move


def test_flight_centre_of_mass_is_ballistic():
    """Massless legs: the body position is the centre of mass, so ẍ = 0 and z̈ = −g."""
    y = random_points(6, batch=5)
    qdd = MODEL.mode("flight").dynamics(y)[0].value[..., N_Q:]
    np.testing.assert_allclose(qdd[..., 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[..., 1], -9.81, rtol=1e-12)


@pytest.fixture(scope="module")
def touchdown():
    from sqp_robust.model.compiled import load_model
    from sqp_robust.problem.guess import touchdown_times

    return touchdown_times(load_model("planar_quadruped"),
                           ("flight", "front_stance", "double_stance"),
                           pq.Q0 + pq.QDOT0, pq.NOMINAL_PARAMETERS)


def test_touchdown_guess_matches_closed_form_flight(touchdown):
    """Under zero input from x₀ the flight is closed form: legs stay at rest, θ̇ = −1, z̈ = −g."""
    t_front, t_rear = touchdown

    def height(t):
        theta = pq.QDOT0[2] * t
        return (pq.Q0[1] - 9.81 * t ** 2 / 2 + pq.BODY_LENGTH / 2 * math.sin(theta)
                + pq.THIGH_LENGTH * math.sin(theta + pq.ALPHA_REST)
                + pq.SHANK_LENGTH * math.sin(theta + pq.BETA_REST))

    assert t_front == pytest.approx(brentq(height, 0.0, 0.2, xtol=1e-14), abs=1e-9)
    assert 0.0 < t_front < t_rear < 0.2


def test_problem_file_uses_touchdown_guess(touchdown):
    from sqp_robust.problem.loading import load_problem

    problem = load_problem("planar_quadruped")
    t_front, t_rear = touchdown
    dts = {m.name: m.guess_dt for m in problem.modes}
    assert dts["flight"] == float(f"{t_front / 10:.5g}")
    assert dts["front_stance"] == float(f"{(t_rear - t_front) / 10:.5g}")
    assert problem.mode_names == ("flight", "front_stance", "double_stance")
