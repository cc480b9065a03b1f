"""Cold-start robust solves: the cost scale of the iterate, recovery from failed
line searches, continuation in the uncertainty scale, warm starts, infeasibility detection.
The reference costs are those of the built-in SLIP problem (docs/models.md, Table I)."""

import json
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.solver.globalisation import decision_from_init, with_uncertainty_scale
from sqp_robust.problem.layout import initial_guess
from sqp_robust.problem.description import ProblemError, TubeOptions
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.api import solve
from cli_runner import run

VARIANTS = Path(__file__).parents[1] / "data" / "variants"
SLIP_NOMINAL, SLIP_ROBUST = 21.1909, 31.6904        # the paper's first-order tube (REFERENCE-COUNTS)


def slip_with_stance_guess(u: float):
    data = load_problem("slip_hopper").first_order().to_json()
    data["modes"][1]["initial_guess"]["u"] = [u]
    return load_problem(data)


@pytest.mark.parametrize("u", [100.0, -100.0])
@pytest.mark.parametrize("formulation, reference", [("nominal", SLIP_NOMINAL),
                                                    ("robust", SLIP_ROBUST)])
def test_poor_slip_guesses_reach_the_reference_costs(u, formulation, reference):
    # J(z₀) = 0.1·100²·15 = 1.5e4: a cost scale fixed there made these fail or stop early
    result = solve(slip_with_stance_guess(u), formulation, strategy="direct")
    assert result.status == "solved", result.message
    assert result.cost == pytest.approx(reference, abs=1e-4)
    assert result.max_violation <= 1e-6


def test_warm_start_from_a_result_object_or_its_json():
    problem = load_problem("slip_hopper").first_order()
    nominal = solve(problem, "nominal")
    z = decision_from_init(problem, nominal)
    np.testing.assert_array_equal(z, nominal.z)
    np.testing.assert_allclose(decision_from_init(problem, nominal.to_json()), nominal.z,
                               rtol=0, atol=0)
    warm = solve(problem, "robust", init=nominal.to_json())
    assert warm.status == "solved" and warm.cost == pytest.approx(SLIP_ROBUST, abs=1e-4)
    # the robust plan itself is a fixed point: warm-started there, it stops at once
    again = solve(problem, "robust", init=warm)
    assert again.status == "solved" and again.iterations <= 2
    assert again.cost == pytest.approx(warm.cost, rel=1e-9)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["modes"].pop(), "init.modes"),
    (lambda d: d["modes"][0].update(name="stance"), "init.modes[0].name"),
    (lambda d: d["modes"][1].update(u=[[1.0]] * 3), "init.modes[1].u"),
    (lambda d: d["modes"][1].update(dt=None), "init.modes[1].dt"),
])
def test_an_init_of_another_plan_is_refused_naming_the_field(mutate, field):
    problem = load_problem("slip_hopper").first_order()
    data = solve(problem, "nominal").to_json()
    mutate(data)
    with pytest.raises(ProblemError) as info:
        decision_from_init(problem, data)
    assert info.value.field == field




def test_cli_init(tmp_path):
    slip = tmp_path / "slip_first_order.json"          # the paper's tube: its reference cost
    slip.write_text(json.dumps(load_problem("slip_hopper").first_order().to_json()))
    nominal = tmp_path / "n.json"
    assert run(["solve", slip, "--formulation", "nominal", "--out", nominal])[0] == 0
    robust = tmp_path / "r.json"
    code, _, err = run(["solve", slip, "--init", nominal, "--out", robust])
    assert code == 0, err
    assert json.loads(robust.read_text())["cost"] == pytest.approx(SLIP_ROBUST, abs=1e-4)
    code, _, err = run(["solve", "planar_quadruped", "--init", nominal, "--out",
                        tmp_path / "q.json"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--init" in err and "does not fit problem planar_quadruped" in err
    code, _, err = run(["solve", "slip_hopper", "--init", tmp_path / "missing.json"])
    assert code == 2 and "--init" in err


def test_continuation_reaches_the_same_robust_plan():
    problem = slip_with_stance_guess(100.0)
    result = solve(problem, "robust", strategy="continuation")
    assert result.status == "solved" and result.cost == pytest.approx(SLIP_ROBUST, abs=1e-4)
    assert "[continuation: nominal" in result.message and "s=1" in result.message
    assert result.problem is problem
    assert result.iterations == len(result.history)


def test_uncertainty_scale():
    problem = load_problem("slip_closed_loop")
    half = with_uncertainty_scale(problem, 0.5)
    np.testing.assert_allclose(half.delta_max, 0.5 * problem.delta_max)
    if problem.x0_delta is not None:
        np.testing.assert_allclose(half.x0_delta, 0.5 * problem.x0_delta)
    assert with_uncertainty_scale(problem, 1.0) is problem


def test_an_infeasible_uncertainty_set_ends_infeasible_fast():
    data = load_problem("slip_hopper").first_order().to_json()
    data["parameters"]["delta_max"] = [1e3, 1e6]      # tubes far wider than any force
    result = solve(load_problem(data), "robust")
    assert result.status == "infeasible", result.message
    # tens of iterations, not the hundreds of a ladder: 23 when an inconsistent QP sent the
    # penalty straight to its cap; 27 since the penalty grows only as its multipliers ask
    # (solver.qp.penalty_steered_solve), each stage's verdict 2 iterations later
    assert result.iterations <= 30


@pytest.mark.parametrize("formulation", ["nominal", "robust"])
def test_slip_variant_with_a_poor_guess_solves(formulation):
    result = solve(load_problem(VARIANTS / "slip_N30_guess.json"), formulation)
    assert result.status == "solved", result.message
    assert result.max_violation <= 1e-6


def test_quadruped_variant_without_a_false_failure():
    # converged cost and violation; the step used to stall just above the stall threshold
    result = solve(load_problem(VARIANTS / "quad_z0.225.json"), "nominal")
    assert result.status == "solved", result.message
    assert result.max_violation <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(p.stem for p in VARIANTS.glob("*.json")))
@pytest.mark.parametrize("formulation", ["nominal", "robust"])
def test_every_variant_solves_from_its_own_guess(name, formulation):
    result = solve(load_problem(VARIANTS / f"{name}.json"), formulation)
    assert result.status == "solved", result.message
    assert result.max_violation <= 1e-6
    assert np.all(np.isfinite(initial_guess(result.problem)))


def test_the_user_model_example_solves_robust_from_its_cold_guess():
    import sqp_robust as sr
    from sqp_robust.compiled.usermodel import load_model_file

    root = Path(__file__).resolve().parents[2] / "examples"
    model = load_model_file(root / "pogo_cart.py")
    problem = load_problem(root / "pogo_cart.json", model=model)
    baseline, robust = (solve(problem, f) for f in ("nominal", "robust"))
    assert baseline.status == robust.status == "solved", (baseline.message, robust.message)
    assert robust.cost > baseline.cost             # robustness costs something
    reports = [sr.monte_carlo(problem, r.to_json(), samples=100, seed=0)
               for r in (baseline, robust)]
    failed = [r["failed"] if isinstance(r, dict) else r.failed for r in reports]
    assert failed[1] == 0 and failed[0] > failed[1]


def test_restoration_step_reduces_the_violation_alone():
    from dataclasses import replace

    from sqp_robust.solver.sqp import Scaling, SQPSolver

    problem = slip_with_stance_guess(100.0)
    solver = SQPSolver(problem, "robust")
    state = solver.begin()
    state.values = solver.linearise(solver.starting_point(), state)
    scaling = Scaling.at(state.values, state.lower, state.upper)
    violation = scaling.violation(state.values)
    assert violation > 1e-3                               # the cold guess is infeasible
    step = solver.direction(state, state.values, scaling, 1e3, restoration=True)
    assert step.restoration and step.qp.ok and step.predicted > 0
    assert np.all(step.gradient == 0)                     # the cost plays no part
    accepted, alpha, _ = solver.line_search(state, step, replace(scaling, cost=np.inf))
    assert accepted is not None and scaling.violation(accepted) < violation


def test_cost_scale_follows_the_cost_by_decades():
    from dataclasses import replace

    from sqp_robust.solver.sqp import Scaling, SQPSolver

    problem = slip_with_stance_guess(100.0)
    solver = SQPSolver(problem, "nominal")
    state = solver.begin()
    values = solver.linearise(solver.starting_point(), state)
    scaling = Scaling.at(values, state.lower, state.upper)
    assert scaling.cost == pytest.approx(values.cost) and values.cost > 1e4
    assert scaling.with_cost(replace(values, cost=0.5 * values.cost)) is scaling
    assert scaling.with_cost(replace(values, cost=30.0)).cost == 30.0
    assert scaling.with_cost(replace(values, cost=1e-3)).cost == 1.0


@pytest.mark.parametrize("strategy", ["auto", "continuation"])
def test_a_robust_solve_whose_nominal_stage_stops_is_never_the_nominal_plan(strategy):
    # issue 34, item 6: at 2 iterations the direct solve and the continuation's nominal stage
    # both stop at the limit; the robust command used to return the nominal stage's plan
    # (formulation nominal, no tubes) as its result
    from dataclasses import replace

    problem = slip_with_stance_guess(100.0)
    problem = replace(problem, solver=replace(problem.solver, max_iterations=2))
    result = solve(problem, "robust", strategy=strategy)
    nominal = solve(problem, "nominal", strategy="direct")
    assert nominal.status == "max_iterations"
    assert result.formulation == "robust" and result.status == "max_iterations"
    assert "not solved: the continuation's nominal stage ended max_iterations" in result.message
    assert any(c.radius is not None and np.any(np.asarray(c.radius) > 0)
               for c in result.constraints)        # the robust tubes, not c ≥ 0
    data = result.to_json()
    assert data["formulation"] == "robust" and data["status"] == "max_iterations"
    if strategy == "auto":      # the direct robust solve's last iterate
        direct = solve(problem, "robust", strategy="direct")
        np.testing.assert_array_equal(result.z, direct.z)
        assert result.iterations == direct.iterations + nominal.iterations
    else:                       # the nominal stage's iterate, evaluated with the tubes
        np.testing.assert_array_equal(result.z, nominal.z)
        assert result.cost == pytest.approx(nominal.cost, rel=1e-12)


@pytest.mark.parametrize("status", ["infeasible", "failed", "max_iterations"])
def test_auto_continues_after_a_direct_solve_that_is_not_solved(monkeypatch, status):
    # a cold start's local infeasibility is not the problem's (examples/wheel_box_corner:
    # the direct solve ended infeasible where the first-order plan meets every row)
    from types import SimpleNamespace

    from sqp_robust.solver import globalisation

    direct = SimpleNamespace(status=status, success=False)
    calls = []
    monkeypatch.setattr(globalisation, "robust_stage", lambda *a, **k: direct)
    monkeypatch.setattr(globalisation, "continuation",
                        lambda solver, z0, callback, started, before: calls.append(before)
                        or "continued")
    problem = SimpleNamespace(tube_options=TubeOptions.first_order())  # no first-order stage
    solver = SimpleNamespace(formulation="robust", strategy="auto", problem=problem)
    assert globalisation.solve_globalised(solver, None) == "continued"
    assert calls == [[("direct", direct)]]
    solved = SimpleNamespace(status="solved", success=True)
    monkeypatch.setattr(globalisation, "robust_stage", lambda *a, **k: solved)
    assert globalisation.solve_globalised(solver, None) is solved


def _stage_result(status, iterations, z):
    from types import SimpleNamespace

    return SimpleNamespace(status=status, success=status == "solved", iterations=iterations,
                           z=z, history=(), solve_time_s=0.0, message=status)


@pytest.mark.parametrize("first_solved, warm_solved", [(True, True), (True, False),
                                                       (False, None)])
def test_auto_tries_the_first_order_plan_before_the_nominal_ladder(monkeypatch, first_solved,
                                                                   warm_solved):
    # issue 33 (wheel_box_corner): after a failed direct solve of a contact-robust problem,
    # the first-order plan from the same guess and the robust solve at s = 1 warm-started
    # from it; only when that fails the nominal continuation (with every stage counted)
    from types import SimpleNamespace

    from sqp_robust.solver import globalisation

    direct = _stage_result("infeasible", 11, np.zeros(2))
    first = _stage_result("solved" if first_solved else "failed", 14, np.array([1.0, 2.0]))
    warm = _stage_result("solved" if warm_solved else "failed", 5, np.array([1.5, 2.5]))
    starts, continued = [], []

    def robust_stage(solver, scale, z0, callback=None, fallback=False):
        starts.append((scale, None if z0 is None else tuple(z0), fallback))
        return direct if z0 is None else warm

    monkeypatch.setattr(globalisation, "robust_stage", robust_stage)
    monkeypatch.setattr(globalisation, "with_stage_seconds", lambda result, began: result)
    monkeypatch.setattr(globalisation, "continuation",
                        lambda solver, z0, callback, started, before:
                        continued.append(list(before)) or "continued")
    monkeypatch.setattr(globalisation, "replace",
                        lambda r, **k: SimpleNamespace(**{**vars(r), **k}))
    guesses = []
    solver = SimpleNamespace(formulation="robust", strategy="auto",
                             problem=SimpleNamespace(tube_options=TubeOptions()),
                             first_order_stage=lambda z0, callback: guesses.append(z0)
                             or first)
    result = globalisation.solve_globalised(solver, None)
    assert guesses == [None]                        # the first-order plan from the same guess
    if first_solved and warm_solved:
        assert starts == [(1.0, None, True), (1.0, (1.0, 2.0), True)]
        assert result.iterations == 11 + 14 + 5 and result.status == "solved"
        assert "direct 11 it (infeasible), first_order 14 it (solved), s=1 5 it (solved)" \
            in result.message
        assert continued == []
    else:
        assert result == "continued"
        labels = [label for label, _ in continued[0]]
        assert labels == (["direct", "first_order", "s=1"] if first_solved else
                          ["direct", "first_order"])
    # the paper's tube already: no first-order stage, straight to the nominal ladder
    guesses.clear()
    solver.problem = SimpleNamespace(tube_options=TubeOptions.first_order())
    assert globalisation.solve_globalised(solver, None) == "continued" and guesses == []


def test_the_first_order_stage_is_the_first_order_plan():
    # SQPSolver.first_order_stage: the robust solve of Problem.first_order() (its own NLP),
    # for the solver's current data (an updated uncertainty set included)
    from dataclasses import replace

    from sqp_robust.solver.sqp import SQPSolver

    problem = replace(load_problem("slip_hopper"), tube_options=TubeOptions())
    solver = SQPSolver(problem, "robust")
    stage = solver.first_order_stage(None)
    plan = solve(problem.first_order(), "robust", strategy="direct")
    assert stage.status == plan.status == "solved"
    assert stage.problem.tube_options.is_first_order
    np.testing.assert_allclose(stage.z, plan.z, rtol=0, atol=1e-9)
    solver.update(delta_max=0.5 * problem.delta_max)
    half = solve(replace(problem, delta_max=0.5 * problem.delta_max).first_order(), "robust",
                 strategy="direct")
    np.testing.assert_allclose(solver.first_order_stage(None).z, half.z, rtol=0, atol=1e-9)
    assert not np.allclose(half.z, plan.z, atol=1e-6)
