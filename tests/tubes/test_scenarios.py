"""Scenario rows (sqp_robust.tubes.scenarios) and scenario refinement."""

import dataclasses
import json

import numpy as np
import pytest

import sqp_robust as sr
from fdcheck import central_differences
from sqp_robust.analysis.refinement import SCENARIO_TARGET, scenario_verifier
from sqp_robust.cli import main
from sqp_robust.common.io import dumps_json
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.replays import IntegratorOptions, ReplayPlan, replay
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.solver.refinement import solve_with_scenarios
from sqp_robust.tubes.scenarios import Scenario, ScenarioRound, evaluate_scenarios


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


def test_refinement_meets_its_scenarios_on_the_true_system():
    """The nominal SLIP plan fails; one round of refinement adds the worst cases as
    scenario rows with the planned-vs-true offset, and the re-solved plan's true margin at
    each scenario is the 1 % of a tube radius the rows ask for (SCENARIO_TARGET of that
    constraint's largest radius), to within another 1 % (the offset is frozen at the first
    plan, and the plan moved) — where the worst one was −4 N before."""
    problem = sr.load_problem("slip_hopper").first_order()
    first = sr.solve(problem, "nominal")
    result = solve_with_scenarios(problem, "nominal", first, scenario_verifier(budget=300),
                                  rounds=1)
    first_round, last_round = result.scenario_rounds
    assert first_round["falsified"] and first_round["added"] == len(result.scenarios) >= 1
    assert first_round["worst_margin"] < -1.0 and result.cost > first.cost
    plan = ReplayPlan.from_result(result.to_json(), problem)
    rep = replay(problem.compiled_model(), plan, np.array([s.theta for s in result.scenarios]),
                 record=False, options=IntegratorOptions(), margins=True)
    names = [c for _, c, _ in plan.checks]
    for k, s in enumerate(result.scenarios):
        radius = max(c.radius.max() for c in result.constraints
                     if c.kind == "constraint" and c.name == s.constraint)
        margin = rep.margins[k, names.index(s.constraint)]
        assert abs(margin - SCENARIO_TARGET * radius) < 0.01 * radius
    assert last_round["worst_margin"] > first_round["worst_margin"]
    data = result.to_json()
    assert len(data["scenarios"]) == len(result.scenarios) and len(data["scenario_rounds"]) == 2
    assert all(len(s["value"]) == problem.modes[1].intervals * (problem.substeps + 1)
               for s in data["scenarios"])


def test_refinement_stops_at_once_when_the_search_finds_no_violation(slip):
    problem, _ = slip
    first = sr.solve(problem, "robust")
    calls = []

    def verifier(result, scenarios):
        calls.append(scenarios)
        return ScenarioRound(False, (), {"verdict": "no_violation_found"})

    result = solve_with_scenarios(problem, "robust", first, verifier)
    assert calls == [()] and result.scenarios == () and np.array_equal(result.z, first.z)
    assert result.scenario_rounds[0]["verdict"] == "no_violation_found"


def test_solve_refine_on_the_command_line(tmp_path, capsys):
    problem = tmp_path / "slip.json"
    data = sr.load_problem("slip_hopper").first_order().to_json()
    problem.write_text(dumps_json(data))
    out = tmp_path / "plan.json"
    assert main(["solve", str(problem), "--refine", "--quiet", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["tube"]["scenarios"] is True
    assert result["scenario_rounds"][0]["verdict"] == "no_violation_found"
    assert result["scenarios"] == []


def test_solve_without_a_verifier_says_the_plan_is_not_refined(slip):
    problem, z = slip
    with_scenarios = dataclasses.replace(problem, tube_options=dataclasses.replace(
        problem.tube_options, scenarios=True))
    with pytest.warns(UserWarning, match="not refined"):
        result = sr.solve(with_scenarios, "robust")
    assert result.scenario_rounds == () and np.allclose(result.z, z)
    refined = sr.solve_refined(with_scenarios, "robust", budget=200)
    assert refined.scenario_rounds[0]["verdict"] == "no_violation_found"
