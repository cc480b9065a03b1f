"""The ``rigid3d`` dynamics and reset kinds on the 3-D Solo-12 model (examples/solo12_3d.py):
every derivative the method uses against central differences of the kind's own values, the
batched evaluation against one point at a time, the guards against the generated kinematics,
and the Euler singularity refused with a message naming it."""

from pathlib import Path

import numpy as np
import pytest

from sqp_robust.compiled.kinds.rigid3d import tree_functions
from sqp_robust.compiled.rigid3d.contact import EulerSingularityError
from sqp_robust.compiled.usermodel import load_model_file
from tests.fdcheck import central_differences

MODEL_FILE = Path(__file__).resolve().parents[2] / "examples" / "solo12_3d.py"
STEP = 1e-6


@pytest.fixture(scope="module")
def model():
    return load_model_file(MODEL_FILE)


def _points(model, count, seed=0):
    """y = (x, u, p, t) near a landing pose: random joints, base attitude and velocities."""
    rng = np.random.default_rng(seed)
    n = model.n_q
    ys = []
    for _ in range(count):
        q = np.zeros(n)
        q[2], q[3:6] = 0.3, rng.uniform(-0.3, 0.3, 3)
        q[6:] = np.tile([0.0, 0.8, -1.6], 4) * np.repeat([1, 1, -1, -1], 3) + \
            rng.uniform(-0.3, 0.3, 12)
        q[6:][::3] = rng.uniform(-0.2, 0.2, 4)
        v = rng.uniform(-1.5, 1.5, n)
        u = rng.uniform(-1, 1, model.n_u)
        p = model.nominal_parameters + rng.uniform(-1, 1, model.n_p) * [0.15, 0.2, 0.02, 0.02]
        ys.append(model.stack(np.concatenate([q, v]), u, p, 0.0))
    return np.array(ys)


def _close(analytic, numeric, rtol):
    scale = max(1.0, float(np.abs(numeric).max()))
    err = float(np.abs(analytic - numeric).max())
    assert err <= rtol * scale, (err, scale)


@pytest.mark.parametrize("mode_name", ["flight", "FL", "FL_FR_HL"])
def test_dynamics_first_and_second_derivatives_match_finite_differences(model, mode_name):
    """∂(ẋ, λ)/∂y against central differences of the values; ∂²/∂y² against central
    differences of the exact first derivatives."""
    mode = model.mode(mode_name)
    y = _points(model, 1, seed=len(mode_name))[0]
    ev, forces = mode.dynamics(y, 2)

    def value(z):
        out, lam = mode.dynamics(z, 0)
        return out.value if lam is None else np.concatenate([out.value, lam.value])

    def jac(z):
        out, lam = mode.dynamics(z, 1)
        return out.jac if lam is None else np.concatenate([out.jac, lam.jac])

    exact_jac = ev.jac if forces is None else np.concatenate([ev.jac, forces.jac])
    exact_hess = ev.hess if forces is None else np.concatenate([ev.hess, forces.hess])
    _close(exact_jac, central_differences(value, y, STEP), 2e-6)
    _close(exact_hess, central_differences(jac, y, STEP), 1e-5)


def test_impact_reset_impulse_and_guard_derivatives_match_finite_differences(model):
    """x⁺ = Δ(y⁻) of the touchdown FL → FL_FR (two feet in the KKT system), its impulses Λ,
    the impact's pyramid rows and the guard: first and second derivatives."""
    tr = model.transition("FL", "FL_FR")
    y = _points(model, 1, seed=7)[0]
    for fun in (tr.reset, tr.impulse, tr.constraints, tr.guard):
        ev = fun(y, 2)
        _close(ev.jac, central_differences(lambda z: fun(z, 0).value, y, STEP), 2e-6)
        _close(ev.hess, central_differences(lambda z: fun(z, 1).jac, y, STEP), 1e-5)


def test_mode_constraints_compose_the_contact_forces(model):
    """c(y, λ(y)) of a stance mode (friction-pyramid rows in λ, foot heights, torques)."""
    mode = model.mode("FL_FR")
    y = _points(model, 1, seed=3)[0]
    ev = mode.constraints(y, 1)
    _close(ev.jac, central_differences(lambda z: mode.constraints(z, 0).value, y, STEP), 2e-6)


def test_batched_evaluation_is_the_pointwise_one(model):
    """The kinds evaluate a batch (the simulation's stage points, the replay's samples) as
    they evaluate each point alone."""
    Y = _points(model, 5, seed=11).reshape(5, 1, -1)
    mode, tr = model.mode("FL_FR"), model.transition("flight", "FL")
    ev, lam = mode.dynamics(Y, 1)
    x_plus = tr.reset(Y, 1)
    assert ev.value.shape == (5, 1, model.n_x) and lam.jac.shape == (5, 1, 6, model.n_y)
    for i in range(5):
        one, one_lam = mode.dynamics(Y[i, 0], 1)
        np.testing.assert_allclose(ev.jac[i, 0], one.jac, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lam.value[i, 0], one_lam.value, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_plus.jac[i, 0], tr.reset(Y[i, 0], 1).jac,
                                   rtol=1e-12, atol=1e-12)


def test_stance_holds_the_feet_and_impact_stops_them(model):
    """Physics of the kinds: in a stance the held feet do not accelerate (J q̈ + J̇ q̇ = 0);
    after a plastic impact the target mode's feet are at rest (J q̇⁺ = 0) and the guards are
    the generated point heights minus the ground height."""
    f = tree_functions(model.module)
    n = model.n_q
    y = _points(model, 1, seed=5)[0]
    q, v, p = y[:n], y[n:2 * n], y[model.p_slice]
    ev, _ = model.mode("FL_FR_HL").dynamics(y, 0)
    acc = f.point_accelerations(q, v, ev.value[n:])
    np.testing.assert_allclose(acc[:3], 0.0, atol=1e-9)
    assert np.abs(acc[3]).max() > 1e-3
    x_plus = model.transition("FL_FR", "FL_FR_HL").reset(y, 0).value
    foot_v = f.point_jacobians(q) @ x_plus[n:]
    np.testing.assert_allclose(foot_v[:3], 0.0, atol=1e-10)
    np.testing.assert_allclose(x_plus[:n], q)
    heights = f.point_positions(q)[:, 2] - p[3]
    assert model.transition("flight", "FL").guard(y, 0).value == pytest.approx(heights[0],
                                                                             abs=1e-12)
    assert model.transition("FL", "FL_FR").guard(y, 0).value == pytest.approx(heights[1],
                                                                            abs=1e-12)


@pytest.mark.parametrize("pitch", [np.pi / 2, 1.7, -np.pi / 2 - 1e-9])
def test_euler_singularity_is_refused_naming_it(model, pitch):
    """At pitch ±π/2, or past it, the dynamics and the impact raise an error that names the
    ZYX-Euler singularity (never evaluated across)."""
    Y = _points(model, 3, seed=2)
    Y[1, 4] = pitch
    with pytest.raises(EulerSingularityError, match="ZYX-Euler singularity"):
        model.mode("FL").dynamics(Y, 0)
    with pytest.raises(EulerSingularityError, match="pitch"):
        model.transition("flight", "FL").reset(Y[1], 1)


def _problem(model, tmp_path, **changes):
    import json

    from sqp_robust.problem.loading import load_problem

    data = json.loads((MODEL_FILE.parent / "solo12_3d_landing.json").read_text())
    data.update(changes)
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(data))
    return load_problem(str(path), model=model)


def test_planned_simulation_reports_the_euler_singularity(model, tmp_path):
    """A plan whose base pitch reaches π/2 is a SimulationError naming the mode, the time and
    the singularity; a solve starting there fails with that message (no traceback)."""
    from sqp_robust.problem.layout import initial_guess, plan_layout
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.simulation.trajectory import SingularStateError

    x0 = list(_problem(model, tmp_path).x0)
    x0[4] = np.pi / 2
    problem = _problem(model, tmp_path, x0=x0)
    with pytest.raises(SingularStateError, match=r"mode flight \(from t = 0\).*ZYX-Euler"):
        simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal,
                      initial_guess(problem))
