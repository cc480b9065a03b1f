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
    from sqp_robust.model.usermodel import load_model_file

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
