"""A liftoff guard on a contact force (issue 33): g(y, λ(y)) with λ the source mode's KKT forces.

The test model is a body (mass m, pitch inertia I) on a massless rigid leg of length L whose
foot is pinned in ``stance``: an inverted pendulum about the foot.  Falling over, the ground's
normal force F_z drops; the stance ends (liftoff) when it reaches 0, guard ``foot_Fz``.  For
I = 0 and no input F_z = m g cos φ (3 cos φ − 2 cos φ₀) from rest at φ₀ (closed form); here
I > 0 and an input torque u, so the checks are an independent event-located integration of the
pinned dynamics (scipy ``solve_ivp``, with the forces from the KKT system written out here).
"""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from sqp_robust.model import (IDENTITY, LagrangianDynamics, Mode, ModelError, Transition,
                              constraints, make_model)
from sqp_robust.compiled.usermodel import compile_model
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from tests.fdcheck import central_differences

G = 9.81
P_NOMINAL = np.array([2.0, 0.05, 0.5])       # m [kg], I [kg m²], L [m]
PHI0, U = 0.3, 0.4                           # initial lean [rad], torque [N m]
X0 = np.array([-P_NOMINAL[2] * np.sin(PHI0), P_NOMINAL[2] * np.cos(PHI0), PHI0, 0, 0, 0])


def _model(guard_of=None, hand=False):
    q = sp.Matrix(sp.symbols("x z phi"))
    qd = sp.Matrix(sp.symbols("xdot zdot phidot"))
    u = sp.Symbol("u")
    m, inertia, length = sp.symbols("m I L")
    M = sp.diag(m, m, inertia)
    Q = sp.Matrix([0, -G * m, u])
    foot = sp.Matrix([q[0] + length * sp.sin(q[2]), q[1] - length * sp.cos(q[2])])
    fx, fz = sp.symbols("foot_Fx foot_Fz")
    stance = Mode("stance", LagrangianDynamics(M, Q, ("foot",)),
                  constraints(Fz=fz, slip=0.8 * fz - fx))
    flight = Mode("flight", LagrangianDynamics(M, Q),
                  constraints(foot_height=foot[1]))
    guard = fz if guard_of is None else guard_of
    return make_model("pendulum_liftoff", states=list(q) + list(qd), inputs=[u],
                      parameters=[m, inertia, length], nominal_parameters=list(P_NOMINAL),
                      coordinates=list(q), velocities=list(qd),
                      contact_points={"foot": foot, **({"hand": q[:2, 0]} if hand else {})},
                      modes=[stance, flight],
                      transitions=[Transition("stance", "flight", guard=guard, reset=IDENTITY)])


@pytest.fixture(scope="module")
def compiled():
    return compile_model(_model())


# -- the independent reference: the pinned pendulum, its forces, its liftoff ---------------

def _pinned(t, s, p, u):
    """(φ, φ̇) about the pinned foot: (I + m L²) φ̈ = m g L sin φ + u."""
    m, inertia, length = p
    phi, w = s
    return [w, (m * G * length * np.sin(phi) + u) / (inertia + m * length ** 2)]


def _normal_force(s, p, u):
    """F_z = m (g + z̈), z = z_foot + L cos φ with the foot fixed."""
    m, _, length = p
    phi, w = s
    acc = _pinned(0.0, s, p, u)[1]
    return m * (G - length * (np.sin(phi) * acc + np.cos(phi) * w ** 2))


def _liftoff_time(p, u=U, phi0=PHI0):
    def event(t, s, *args):
        return _normal_force(s, p, u)

    event.terminal, event.direction = True, -1
    sol = solve_ivp(_pinned, (0.0, 5.0), [phi0, 0.0], args=(p, u), events=event,
                    rtol=1e-12, atol=1e-12, method="DOP853")
    assert sol.t_events[0].size == 1
    return float(sol.t_events[0][0]), sol.y_events[0][0]


def _state(phi, w, p):
    length = p[2]
    return np.array([-length * np.sin(phi), length * np.cos(phi), phi,
                     -length * np.cos(phi) * w, -length * np.sin(phi) * w, w])


# -- the model definition -------------------------------------------------------------------

def test_force_guard_is_accepted_and_marked(compiled):
    tr = compiled.transition("stance", "flight")
    assert tr.guard_uses_forces
    model = _model()
    assert model.guard_force_symbols(model.transitions[0]) == sp.symbols("foot_Fx foot_Fz")


def test_a_force_of_a_mode_without_that_contact_is_one_clear_error():
    q = sp.symbols("x z phi")
    with pytest.raises(ModelError) as err:
        make_model("bad", states=list(q) + list(sp.symbols("xd zd phid")), inputs=[],
                   parameters=[], coordinates=list(q), velocities=list(sp.symbols("xd zd phid")),
                   contact_points={"foot": sp.Matrix([q[0], q[1]])},
                   modes=[Mode("air", LagrangianDynamics(sp.eye(3), sp.zeros(3, 1))),
                          Mode("ground", LagrangianDynamics(sp.eye(3), sp.zeros(3, 1),
                                                            ("foot",)))],
                   transitions=[Transition("air", "ground", guard=sp.Symbol("foot_Fz"))])
    message = str(err.value)
    assert "\n" not in message
    assert "transition air->ground guard uses foot_Fz" in message
    assert "mode air holds no contact" in message


@pytest.mark.parametrize("name, hand", [("Fz_foot", False), ("hand_Fz", True)])
def test_a_misnamed_or_unpinned_force_in_a_guard_names_the_expected_ones(name, hand):
    """A misspelt force, or the force of a contact the source mode does not pin."""
    with pytest.raises(ModelError) as err:
        _model(guard_of=sp.Symbol(name), hand=hand)
    message = str(err.value)
    assert "\n" not in message
    assert f"transition stance->flight guard uses {name}" in message
    assert "expected names in mode stance: foot_Fx, foot_Fz" in message


# -- the composed guard's derivatives ---------------------------------------------------------

def test_composed_guard_value_and_derivatives(compiled):
    tr = compiled.transition("stance", "flight")
    stance = compiled.mode("stance")
    rng = np.random.default_rng(3)
    y0 = compiled.stack(X0 + 0.1 * rng.standard_normal(6), [U], P_NOMINAL, 0.0)
    y0[3:6] = [0.3, -0.2, 0.7]
    ev = tr.guard(y0, 2)
    # the value is the KKT normal force and equals the mode's own constraint Fz
    np.testing.assert_allclose(ev.value, stance.dynamics(y0, 0)[1].value[1], rtol=1e-12)
    np.testing.assert_allclose(ev.value, stance.constraints(y0, 0).value[0], rtol=1e-12)
    jac = central_differences(lambda y: tr.guard(y, 0).value, y0, 1e-6)
    np.testing.assert_allclose(ev.jac, jac, rtol=1e-6, atol=1e-7)
    hess = central_differences(lambda y: tr.guard(y, 1).jac, y0, 1e-5)
    np.testing.assert_allclose(ev.hess, hess, rtol=1e-5, atol=1e-6)
    assert np.abs(ev.jac[3:6]).max() > 1e-3        # ∂λ/∂q̇ enters g_x (centripetal term)
    # batched evaluation agrees with the single points
    Y = np.stack([y0, y0 + 0.01])
    np.testing.assert_allclose(tr.guard(Y, 2).hess[1], tr.guard(Y[1], 2).hess, rtol=1e-12)


def test_the_guard_matches_the_reference_force(compiled):
    tr = compiled.transition("stance", "flight")
    s = (0.5, 1.1)
    y = compiled.stack(_state(*s, P_NOMINAL), [U], P_NOMINAL, 0.0)
    np.testing.assert_allclose(tr.guard(y).value, _normal_force(s, P_NOMINAL, U), rtol=1e-10)


# -- the plan, the replay, the switch-time sensitivity ----------------------------------------

def _problem(compiled):
    import sqp_robust as sr

    tau, _ = _liftoff_time(P_NOMINAL)
    return sr.load_problem({
        "name": "pendulum_liftoff", "model": "pendulum_liftoff", "x0": list(X0), "substeps": 4,
        "parameters": {"nominal": list(P_NOMINAL), "delta_max": [0.2, 0.01, 0.02]},
        "modes": [
            {"name": "stance", "intervals": 12, "dt_bounds": [0.01, 0.2],
             "input_lower": [U], "input_upper": [U], "input_weights": [0.0],
             "initial_guess": {"u": [U], "dt": 1.1 * tau / 12}},
            {"name": "flight", "intervals": 4, "dt_bounds": [0.01, 0.01],
             "input_lower": [U], "input_upper": [U], "input_weights": [0.0],
             "initial_guess": {"u": [U], "dt": 0.01}}],
        "terminal_cost": {"weights": [0, 0, 0, 0, 0, 0], "target": [0, 0, 0, 0, 0, 0]},
        "constraints": [{"mode": "stance", "name": "Fz", "robust": False,
                         "failure": "early_liftoff"}]}, model=compiled)


@pytest.fixture(scope="module")
def nominal_plan(compiled):
    import sqp_robust as sr

    return sr.solve(_problem(compiled), "nominal")


def test_planned_switch_is_the_event_located_liftoff(nominal_plan):
    tau, s_tau = _liftoff_time(P_NOMINAL)
    assert nominal_plan.status == "solved", nominal_plan.message
    traj = nominal_plan.trajectory
    planned = traj.modes[0].t[-1, -1]
    assert abs(planned - tau) < 1e-5, (planned, tau)
    np.testing.assert_allclose(traj.switches[0].x_minus, _state(*s_tau, P_NOMINAL), atol=1e-5)
    assert abs(traj.switches[0].guard) < 1e-7


def test_switch_time_sensitivity_against_finite_differences(compiled, nominal_plan):
    """∂τ/∂p of eq. 15, with g_x including ∂λ/∂x, against central differences of the
    event-located liftoff time; the same from the planned switch (simulation/reset.py) and
    from the tube's switch_time_tube (tubes/continuous.py)."""
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.tubes.continuous import switch_time_tube

    traj = nominal_plan.trajectory
    _, uncertainty = uncertainty_of(nominal_plan.problem, compiled)
    dtau_tube = switch_time_tube(compiled, traj, 0, uncertainty)[0]
    dtau_switch = traj.switches[0].dtau_dtheta
    fd = []
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1e-4 * P_NOMINAL[i]
        fd.append((_liftoff_time(P_NOMINAL + e)[0] - _liftoff_time(P_NOMINAL - e)[0])
                  / (2 * e[i]))
    assert np.abs(fd).max() > 1e-2
    np.testing.assert_allclose(dtau_switch[:3], fd, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(dtau_tube[:3], dtau_switch[:3], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("integrator", ["accurate", "plan"])
def test_the_replay_detects_the_liftoff(compiled, integrator):
    tau, _ = _liftoff_time(P_NOMINAL)
    n = 12
    plan = ReplayPlan(("stance", "flight"), (n, 4), (1.05 * tau / n, 0.01),
                      (np.full((n, 1), U), np.full((4, 1), U)), X0, substeps=4,
                      checks=(("stance", "Fz", "early_liftoff"),))
    P = np.array([P_NOMINAL, P_NOMINAL * [1.1, 1.0, 1.0], P_NOMINAL * [1.0, 1.2, 1.0]])
    out = replay(compiled, plan, P, options=IntegratorOptions(integrator))
    assert not out.failed.any(), out.failure
    expected = []
    for p in P:
        # the same initial lean φ₀ whatever L, with x₀ the plan's: φ₀ fixed, foot at x = 0
        expected.append(_liftoff_time(p)[0])
    tol = 1e-6 if integrator == "accurate" else 5e-3
    np.testing.assert_allclose(out.switch_times[:, 0], expected, atol=tol)


@pytest.mark.slow
def test_jumping_leg_example_liftoff_guard():
    """examples/jumping_leg.py: its liftoff guard foot_Fz is the push mode's KKT normal force,
    with exact derivatives, at the problem's crouch (the foot on the ground at x = 0)."""
    import json
    from pathlib import Path

    from sqp_robust.compiled.usermodel import load_model_file

    examples = Path(__file__).resolve().parents[2] / "examples"
    model = load_model_file(examples / "jumping_leg.py")
    x0 = np.array(json.loads((examples / "jumping_leg.json").read_text())["x0"])
    tr = model.transition("push", "flight")
    assert tr.guard_uses_forces
    from sqp_robust import kernels
    assert kernels.guard_point(model, tr) is None      # the replay's NumPy loop evaluates it
    y = model.stack(x0 + 0.01 * np.arange(10), [0.5, -6.0], model.nominal_parameters, 0.0)
    ev = tr.guard(y, 2)
    np.testing.assert_allclose(ev.value, model.mode("push").dynamics(y)[1].value[1], rtol=1e-12)
    jac = central_differences(lambda v: tr.guard(v, 0).value, y, 1e-6)
    np.testing.assert_allclose(ev.jac, jac, rtol=1e-6, atol=1e-6)
    hess = central_differences(lambda v: tr.guard(v, 1).jac, y, 1e-5)
    np.testing.assert_allclose(ev.hess, hess, rtol=1e-5, atol=1e-5)
