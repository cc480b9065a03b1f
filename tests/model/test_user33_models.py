"""The two user models of issue 33's user33 wave: examples/ankle_walker and examples/slope_hopper.

Each model file against an independent reference written out here: the walker's heel strike
against the angular momentum about the new foot and its ground force against m a − m g from an
independent integration; the hopper's liftoff guard against its own KKT solve and its impact
against the plastic-impact equations.  Derivatives against central differences.
(examples/slope_hopper_nonrobust_cone.json is examples/slope_hopper.json with three rows not
robust: the same model file; neither is in the corpus.)
"""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from tests.fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
G = 9.81


def _example(name):
    model = load_model_file(EXAMPLES / f"{name}.py")
    return model, sr.load_problem(str(EXAMPLES / f"{name}.json"), model=model)


@pytest.fixture(scope="module")
def walker():
    return _example("ankle_walker")


@pytest.fixture(scope="module")
def hopper():
    return _example("slope_hopper")


# -- the ankle walker ------------------------------------------------------------------------

ALPHA, MU, HEEL, TOE = 0.25, 0.6, 0.08, 0.12


def _walker_y(model, theta, thetadot, u, p=(5.0, 0.8, 0.0)):
    return model.stack(np.array([theta, thetadot]), [u], np.array(p), 0.0)


def test_walker_strike_conserves_the_angular_momentum_about_the_new_foot(walker):
    model, _ = walker
    m, l = 5.0, 0.8
    for name in (("stance1", "stance2"), ("stance2", "stance3")):
        tr = model.transition(*name)
        theta, w = 0.27, 1.4
        after = tr.reset(_walker_y(model, theta, w, 0.5)).value
        assert after[0] == pytest.approx(theta - 2 * ALPHA, abs=1e-14)
        hip = l * np.array([np.sin(theta), np.cos(theta)])
        new_foot = hip - l * np.array([np.sin(theta - 2 * ALPHA), np.cos(theta - 2 * ALPHA)])
        r = hip - new_foot
        v_before = l * w * np.array([np.cos(theta), -np.sin(theta)])
        v_after = l * after[1] * np.array([np.cos(after[0]), -np.sin(after[0])])
        h_before = m * (r[0] * v_before[1] - r[1] * v_before[0])
        h_after = m * (r[0] * v_after[1] - r[1] * v_after[0])
        assert h_after == pytest.approx(h_before, rel=1e-12)
        # and the hip's velocity after it is perpendicular to the new stance leg
        assert abs(r @ v_after) < 1e-12


def test_walker_strike_guard_is_the_leading_foot_height(walker):
    model, _ = walker
    first, second = model.transition("stance1", "stance2"), model.transition("stance2", "stance3")
    level = _walker_y(model, ALPHA, 1.0, 0.0)
    assert abs(second.guard(level).value) < 1e-14 and abs(first.guard(level).value) < 1e-14
    # a step down of h: the leading foot is h above the lower ground at θ = α
    down = _walker_y(model, ALPHA, 1.0, 0.0, p=(5.0, 0.8, 0.02))
    assert first.guard(down).value == pytest.approx(0.02, abs=1e-14)
    # positive before the strike, falling through 0 as θ grows (ġ = g_θ θ̇ < 0)
    ev = second.guard(_walker_y(model, ALPHA, 1.0, 0.0), 1)
    assert ev.jac[0] < 0 and second.guard(_walker_y(model, 0.0, 1.0, 0.0)).value > 0


def _pendulum(t, s, m, l, u):
    return [s[1], G / l * np.sin(s[0]) + u / (m * l * l)]


def test_walker_ground_force_is_m_a_minus_m_g_along_an_independent_integration(walker):
    model, _ = walker
    m, l, u = 5.0, 0.8, 0.7
    sol = solve_ivp(_pendulum, (0.0, 0.4), [-0.15, 1.2], args=(m, l, u), dense_output=True,
                    rtol=1e-12, atol=1e-12, method="DOP853")
    stance = model.mode("stance2")
    names = stance.constraint_names
    dt = 1e-4
    for t in (0.1, 0.25, 0.38):
        hip = [l * np.array([np.sin(s[0]), np.cos(s[0])]) for s in
               (sol.sol(t - dt), sol.sol(t), sol.sol(t + dt))]
        accel = (hip[0] - 2 * hip[1] + hip[2]) / dt ** 2
        fx, fz = m * accel[0], m * (accel[1] + G)
        theta, w = sol.sol(t)
        c = dict(zip(names, stance.constraints(_walker_y(model, theta, w, u)).value))
        assert c["F_z"] == pytest.approx(fz, rel=1e-5)
        assert c["slip_fwd"] == pytest.approx(MU * fz - fx, rel=1e-5)
        assert c["slip_back"] == pytest.approx(MU * fz + fx, rel=1e-5)
        assert c["cop_heel"] == pytest.approx(HEEL * fz - u, rel=1e-5)
        assert c["cop_toe"] == pytest.approx(TOE * fz + u, rel=1e-5)


def test_walker_derivatives_against_finite_differences(walker):
    model, _ = walker
    y = _walker_y(model, 0.13, 1.3, 0.6, p=(5.2, 0.79, 0.01))
    checks = [lambda y, k: model.mode("stance2").constraints(y, k),
              lambda y, k: model.mode("stance1").dynamics(y, k)[0],
              lambda y, k: model.transition("stance1", "stance2").reset(y, k)]
    for fun in checks:
        ev = fun(y, 2)
        np.testing.assert_allclose(ev.jac, central_differences(lambda v: fun(v, 0).value, y,
                                                               1e-6), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(ev.hess, central_differences(lambda v: fun(v, 1).jac, y,
                                                                1e-5), rtol=1e-5, atol=1e-6)
    guard = model.transition("stance1", "stance2")
    ev = guard.guard(y, 2)
    np.testing.assert_allclose(ev.jac, central_differences(lambda v: guard.guard(v).value, y,
                                                           1e-6), rtol=1e-6, atol=1e-8)


# -- the slope hopper ------------------------------------------------------------------------

GAMMA = -0.1
NORMAL = np.array([-math.sin(GAMMA), math.cos(GAMMA)])
TANGENT = np.array([math.cos(GAMMA), math.sin(GAMMA)])


def _kkt(model, y):
    """q̈ and the ground force λ of the pinned foot, from the mode's M, Q, J_c written out."""
    stance = model.mode("stance")
    mass = stance.mass_matrix(y, 0).value
    jac = stance.contact_jacobian(y, 1)
    flight_acc = model.mode("flight1").dynamics(y)[0].value[5:]    # M⁻¹Q
    q_force = mass @ flight_acc
    qd = y[5:10]
    jdot_qd = np.einsum("ijk,k,j->i", jac.jac[..., :5], qd, qd)    # J̇ q̇ = (∂J/∂q q̇) q̇
    kkt = np.block([[mass, -jac.value.T], [jac.value, np.zeros((2, 2))]])
    sol = np.linalg.solve(kkt, np.concatenate([q_force, -jdot_qd]))
    return sol[:5], sol[5:]


def _hopper_y(model, rng):
    x = np.array([0.1, 0.28, 0.05, -1.5, 0.27, 0.6, -0.8, 0.3, -1.0, 0.4])
    x = x + 0.01 * rng.standard_normal(10)
    return model.stack(x, [0.4, 5.0], np.array([2.1, 0.75, 0.01]), 0.0)


def test_hopper_liftoff_guard_is_the_normal_force_of_the_kkt_solve(hopper):
    model, _ = hopper
    y = _hopper_y(model, np.random.default_rng(0))
    qdd, force = _kkt(model, y)
    stance = model.mode("stance")
    np.testing.assert_allclose(stance.dynamics(y)[0].value[5:], qdd, rtol=1e-9, atol=1e-9)
    tr = model.transition("stance", "flight2")
    assert tr.guard_uses_forces
    assert tr.guard(y).value == pytest.approx(NORMAL @ force, rel=1e-10)
    c = dict(zip(stance.constraint_names, stance.constraints(y).value))
    mu = 0.75
    assert c["slip_up"] == pytest.approx(mu * NORMAL @ force + TANGENT @ force, rel=1e-10)
    assert c["slip_down"] == pytest.approx(mu * NORMAL @ force - TANGENT @ force, rel=1e-10)
    ev = tr.guard(y, 1)
    np.testing.assert_allclose(ev.jac, central_differences(lambda v: tr.guard(v).value, y, 1e-6),
                               rtol=1e-6, atol=1e-6)


def test_hopper_touchdown_is_a_plastic_impact_on_the_slope(hopper):
    model, _ = hopper
    y = _hopper_y(model, np.random.default_rng(1))
    tr = model.transition("flight1", "stance")
    after = tr.reset(y).value
    mass = model.mode("stance").mass_matrix(y, 0).value
    jac = model.mode("stance").contact_jacobian(y, 0).value
    impulse = tr.impulse(y).value
    np.testing.assert_allclose(after[:5], y[:5], atol=1e-14)
    np.testing.assert_allclose(jac @ after[5:10], 0.0, atol=1e-10)    # the foot stops
    np.testing.assert_allclose(mass @ (after[5:10] - y[5:10]), jac.T @ impulse, atol=1e-10)
    c = dict(zip(tr.constraint_names, tr.constraints(y).value))
    assert c["impulse_normal"] == pytest.approx(NORMAL @ impulse, rel=1e-10)
    ev = tr.constraints(y, 1)
    np.testing.assert_allclose(ev.jac, central_differences(lambda v: tr.constraints(v).value,
                                                           y, 1e-6), rtol=1e-6, atol=1e-6)
    # the touchdown guard is the foot's clearance along the slope's normal
    clearance = model.transition("flight1", "stance").guard(y).value
    x, z, theta, phi, ell = y[:5]
    foot = np.array([x + ell * math.cos(theta + phi), z + ell * math.sin(theta + phi) - 0.01])
    assert clearance == pytest.approx(NORMAL @ foot, rel=1e-12)


# -- the plan: solved, and the contact-robust plan replays without a failure -----------------
# (the slope hopper's is not: docs/notes/2026-12-25-corpus-new-models.md)

@pytest.mark.slow
def test_the_walkers_contact_robust_plan_replays_without_a_failure():
    model, problem = _example("ankle_walker")
    assert not problem.tube_options.is_first_order      # the file's default tube
    result = sr.solve(problem, "robust")
    assert result.status == "solved", result.message
    report = sr.monte_carlo(problem, result, samples=200, sampling="ellipsoid", seed=1)
    assert report["failed"] == 0, report["failures"]
