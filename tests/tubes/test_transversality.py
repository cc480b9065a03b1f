"""Transversality of the planned switches over the uncertainty set (eq. 10).

ġ and its tube ρ_ġ against an independent computation (the plan re-simulated at perturbed
parameters, ġ differenced in p — no Θ); the rows' z-derivatives are checked with the other
contact-robust rows in tests/tubes/test_continuous_tubes.py.  A plan whose cost drives its
touchdown speed to 0 (tests/data/soft_lander.*) is stationary at a grazing switch: the robust
solves say ``failed``, never ``solved``, and the replay confirms that systems of the set miss
the touchdown.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.sanity import guard_rate
from sqp_robust.tubes.transversality import grazes, guard_rate_tube

DATA = Path(__file__).parents[1] / "data"


def _rate_at(problem, z, p, j):
    """ġ at the plan's switch j state, the plan simulated at parameters p (no Θ)."""
    model = problem.compiled_model()
    traj = simulate_plan(model, plan_layout(problem), problem.x0, p, z)
    mt = traj.modes[j]
    tr = model.transition(mt.name, traj.modes[j + 1].name)
    y = model.stack(mt.x[-1, -1], mt.inputs[-1], p, mt.t[-1, -1])
    return float(guard_rate(model, tr, y[None])[0])


@pytest.mark.parametrize("name, j", [("slip_hopper", 0), ("planar_quadruped", 0),
                                     ("planar_quadruped", 1)])
def test_guard_rate_and_its_tube_match_the_plan_resimulated_at_other_parameters(name, j):
    problem = load_problem(name)
    model = problem.compiled_model()
    z = initial_guess(problem)
    sensitivity, uncertainty = uncertainty_of(problem, model)
    traj = simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal, z,
                         sensitivity=sensitivity)
    rate, rho, _, _ = guard_rate_tube(model, traj, j, uncertainty)
    assert rate == pytest.approx(_rate_at(problem, z, problem.p_nominal, j), rel=1e-12)
    columns = []
    for i, half_width in enumerate(problem.delta_max):
        h = 1e-6 * max(1.0, abs(problem.p_nominal[i]))
        up, down = problem.p_nominal.copy(), problem.p_nominal.copy()
        up[i] += h
        down[i] -= h
        columns.append(half_width * (_rate_at(problem, z, up, j) - _rate_at(problem, z, down, j))
                       / (2 * h))
    assert rate < 0
    assert rho == pytest.approx(np.linalg.norm(columns), rel=1e-6, abs=1e-9)   # eq. 7


def test_grazes_only_where_the_margin_vanishes():
    # relative to the rate and its tube: ġ + ρ_ġ ≥ −0.1 % of (|ġ| + ρ_ġ)
    assert grazes(-1.0, 1.0) and grazes(-1.0, 0.999) and grazes(0.5, 0.1)
    assert not grazes(-1.0, 0.99) and not grazes(-1e-9, 0.0)   # no set: sanity's rule


@pytest.fixture(scope="module")
def lander():
    from sqp_robust.compiled.usermodel import load_model_file

    model = load_model_file(str(DATA / "soft_lander.py"))
    return sr.load_problem(str(DATA / "soft_lander.json"), model=model)


def test_a_plan_stationary_at_a_grazing_touchdown_is_not_solved(lander):
    nominal = sr.solve(lander, "nominal")
    assert nominal.status == "solved"          # crosses, barely: ż⁻ = −3.5e-3 m/s
    assert -0.01 < nominal.trajectory.switches[0].x_minus[1] < 0
    first_order = sr.solve(lander.first_order(), "robust", strategy="direct")
    assert first_order.status == "failed", first_order.message
    assert "meets transversality (eq. 10) only at ε = 0" in first_order.message
    assert "flight->landed" in first_order.message
    # what the report says is true: perturbed systems never reach the ground in time
    mc = sr.monte_carlo(lander.first_order(), first_order, samples=200, progress=False,
                        max_traces=0).to_json()
    assert mc["failures"]["missed_touchdown"] > 20
    contact_robust = sr.solve(lander, "robust", strategy="direct")   # binds: ġ = −ρ_ġ
    assert contact_robust.status == "failed", contact_robust.message
    assert "only at ε = 0" in contact_robust.message
    data = contact_robust.to_json()
    rows = [c for c in data["check_points"] if c["kind"] == "transversality"]
    assert len(rows) == 1 and rows[0]["mode"] == "flight"
    assert rows[0]["value"][0] - rows[0]["radius"][0] == pytest.approx(0.0, abs=1e-6)


def _switch_point(problem, j):
    from sqp_robust.tubes.continuous import _switch_side

    model = problem.compiled_model()
    z = initial_guess(problem)
    traj = simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal, z)
    mt, _, st = _switch_side(model, traj, j, post=False)
    return model, mt.name, model.stack(st.x[0], st.u[0], traj.p, st.t[0]), traj


@pytest.mark.parametrize("name, model_file, j", [
    ("planar_quadruped", None, 0),                      # built-in, Lagrangian
    ("two_mass_hopper", "two_mass_hopper", 1),          # model file, explicit
    ("slope_lander", "slope_lander", 0),                # model file, Lagrangian
])
def test_the_batched_gradient_jacobian_is_the_per_point_loop(name, model_file, j):
    # ∂ċ_y/∂y of ρ_ġ's z-derivative: all 2·n_y shifted points in one batched call, the same
    # central differences as one point at a time (the loop it replaced)
    from sqp_robust.compiled.usermodel import load_model_file

    examples = Path(__file__).parents[2] / "examples"
    problem = load_problem(name) if model_file is None else sr.load_problem(
        str(examples / f"{name}.json"), model=load_model_file(str(examples / f"{model_file}.py")))
    model, mode, y, traj = _switch_point(problem, j)
    tr = model.transition(mode, traj.layout.modes[j + 1])
    _agree(model, tr.guard, mode, y)


def _agree(model, scalar, mode, y):
    """ċ, ċ_y batched at the 2·n_y shifted points = one point at a time (≤ 1e-12), and the
    difference quotients within what rounding of ċ_y allows once divided by 2h."""
    from sqp_robust.tubes.transversality import (FD_STEP, _gradient_jacobian,
                                                 _rate_and_gradient, gradient_jacobian_per_point)

    h = FD_STEP * np.maximum(1.0, np.abs(y))
    points = np.concatenate([y + np.diag(h), y - np.diag(h)])
    rates, grads = _rate_and_gradient(model, scalar, mode, points)
    for k, point in enumerate(points):
        rate, grad = _rate_and_gradient(model, scalar, mode, point)
        scale = max(1.0, np.max(np.abs(grad)))
        assert abs(rates[k] - rate) <= 1e-12 * max(1.0, abs(rate))
        assert np.max(np.abs(grads[k] - grad)) <= 1e-12 * scale
    batched = _gradient_jacobian(model, scalar, mode, y)
    reference = gradient_jacobian_per_point(model, scalar, mode, y)
    assert batched.shape == reference.shape == (y.size, y.size)
    rounding = 1e-12 * max(1.0, np.max(np.abs(grads))) / np.min(h)
    assert np.max(np.abs(batched - reference)) <= rounding
    assert np.max(np.abs(reference)) > 10 * rounding         # not a comparison of noise


def test_the_batched_entry_rate_scalar_is_the_per_point_loop():
    # entry_rate's scalar (one constraint of the mode) evaluated on a batch of points
    from sqp_robust.compiled.usermodel import load_model_file

    examples = Path(__file__).parents[2] / "examples"
    problem = sr.load_problem(str(examples / "clutched_leg_hopper.json"),
                              model=load_model_file(str(examples / "clutched_leg_hopper.py")))
    model, _, _, traj = _switch_point(problem, 0)
    from sqp_robust.tubes.continuous import _switch_side

    mt, _, st = _switch_side(model, traj, 1, post=True)
    mode = model.mode(mt.name)
    index = list(mode.constraint_names).index("F")

    def scalar(y, order):
        ev = mode.constraints(y, order)
        return type(ev)(ev.value[..., index], ev.jac[..., index, :], ev.hess[..., index, :, :])

    _agree(model, scalar, mt.name, model.stack(st.x[0], st.u[0], traj.p, st.t[0]))
