"""Scenario rows (sqp_robust.tubes.scenarios) and scenario refinement (issue 23)."""

import numpy as np
import pytest

import sqp_robust as sr
from fdcheck import central_differences
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.tubes.scenarios import Scenario, evaluate_scenarios


@pytest.fixture(scope="module")
def slip():
    problem = sr.load_problem("slip_hopper").first_order()
    return problem, sr.solve(problem, "robust").z


def _scenarios(problem):
    p = problem.p_nominal + np.array([0.8, -0.6]) * problem.delta_max
    return [Scenario(p, "stance", "z", 0.001), Scenario(p, "stance", "F_z")]


def test_scenario_rows_are_the_constraints_of_the_plan_simulated_at_theta(slip):
    problem, z = slip
    model, layout = problem.compiled_model(), plan_layout(problem)
    _, uncertainty = uncertainty_of(problem, model)
    scenarios = _scenarios(problem)
    rows = evaluate_scenarios(model, layout, problem.x0, scenarios, z, uncertainty)
    traj = simulate_plan(model, layout, problem.x0, scenarios[0].theta, z)
    stance = traj.modes[1]
    N, K = stance.t.shape
    y = model.stack(stance.x.reshape(N * K, -1), traj.point_inputs(1).reshape(N * K, -1),
                    traj.p, stance.t.reshape(-1))
    values = model.mode("stance").constraints(y).value
    names = model.mode("stance").constraint_names
    assert [r.name for r in rows] == ["z@0", "F_z@1"] and {r.kind for r in rows} == {"scenario"}
    np.testing.assert_allclose(rows[0].value, values[:, names.index("z")] - 0.001, atol=1e-12)
    np.testing.assert_allclose(rows[1].value, values[:, names.index("F_z")], atol=1e-12)
    assert all(np.all(r.radius == 0) for r in rows)


def test_scenario_rows_z_derivatives_match_central_differences(slip):
    problem, z = slip
    model, layout = problem.compiled_model(), plan_layout(problem)
    _, uncertainty = uncertainty_of(problem, model)
    scenarios = _scenarios(problem)
    rows = evaluate_scenarios(model, layout, problem.x0, scenarios, z, uncertainty,
                              linearise=True)

    def values(zz):
        return np.concatenate([r.value for r in evaluate_scenarios(
            model, layout, problem.x0, scenarios, zz, uncertainty)])

    fd = central_differences(values, z, 1e-6)
    exact = np.vstack([r.value_z for r in rows])
    np.testing.assert_allclose(exact, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


def test_the_nlp_stacks_scenario_rows_after_its_own(slip):
    problem, z = slip
    plain = PlanningNLP(problem, "robust")
    with_rows = PlanningNLP(problem, "robust", scenarios=_scenarios(problem))
    a, b = plain.evaluate(z, linearise=True), with_rows.evaluate(z, linearise=True)
    n = a.tightened.size
    np.testing.assert_array_equal(b.tightened[:n], a.tightened)
    extra = 2 * problem.modes[1].intervals * (problem.substeps + 1)
    assert b.tightened.size == n + extra and b.tightened_z.shape[0] == n + extra
    assert with_rows.structure.in_mask.shape[0] == n + extra
    # the causal mask covers the scenario rows' non-zeros
    rows_z = b.tightened_z[n:]
    assert not np.any((np.abs(rows_z) > 0) & ~with_rows.structure.in_mask[n:])

