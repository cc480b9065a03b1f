"""The solver keeps no per-run state: runs through one object do not see each other, and
``update(x0=…)`` re-solves from a new initial state without rebuilding anything."""

from dataclasses import replace

import numpy as np
import pytest

from sqp_robust.problem import load_problem
from sqp_robust.solver.records import Scaling
from sqp_robust.solver.sqp import SQPSolver


def _same(a, b):
    assert a.status == b.status and a.iterations == b.iterations
    assert a.cost == pytest.approx(b.cost, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-12)
    assert (a.backoff is None) == (b.backoff is None)
    if a.backoff is not None:
        assert set(a.backoff) == set(b.backoff)
        for key in a.backoff:
            np.testing.assert_allclose(a.backoff[key], b.backoff[key], rtol=0, atol=1e-12)


def test_two_solves_interleaved_through_one_solver_are_two_solvers_solves():
    """A solve started inside another's callback (one object, the contact-robust SLIP: β
    schedule, secant pairs, screening and QP tolerance all in play) gives, for both, what
    two separate objects give."""
    problem = load_problem("slip_hopper")
    nominal = SQPSolver(problem, "nominal").solve()
    shared = SQPSolver(problem, "robust", strategy="direct")
    inner = []

    def interleave(record):
        if getattr(record, "iteration", None) == 2 and not inner:
            inner.append(shared.solve(z0=nominal.z))

    outer = shared.solve(callbacks=[interleave])
    assert inner and outer.status == "solved"
    _same(outer, SQPSolver(problem, "robust", strategy="direct").solve())
    _same(inner[0], SQPSolver(problem, "robust", strategy="direct").solve(z0=nominal.z))


def test_a_continuation_stage_does_not_change_the_solver():
    """stage() runs with the uncertainty set scaled without swapping the solver's problem."""
    problem = load_problem("slip_hopper").first_order()
    solver = SQPSolver(problem, "robust", strategy="direct")
    before = solver.problem
    half = solver.stage(0.5, None)
    assert solver.problem is before
    np.testing.assert_array_equal(half.problem.delta_max, 0.5 * problem.delta_max)
    fresh = SQPSolver(replace(problem, delta_max=0.5 * problem.delta_max), "robust",
                      strategy="direct").solve()
    assert half.cost == pytest.approx(fresh.cost, rel=1e-10)


def test_update_x0_resolves_from_a_new_state_warm_started():
    """update(x0=…) then solve(z0=last plan) gives the plan of a solver built for that x0
    (to 1e-10), keeping the NLP and QP structure; from the plan of the same x0 the
    warm-started re-solve converges at once."""
    problem = load_problem("slip_hopper").first_order()
    solver = SQPSolver(problem, "robust", strategy="direct")
    structure, qp = solver.nlp.structure, solver.qp
    first = solver.solve()
    x0 = problem.x0 + np.array([0.01, -0.05] + [0.0] * (problem.x0.size - 2))
    again = solver.solve(z0=first.z, x0=x0)
    fresh = SQPSolver(replace(problem, x0=x0), "robust", strategy="direct").solve(z0=first.z)
    assert solver.nlp.structure is structure and solver.qp is qp
    assert again.status == fresh.status == "solved"
    np.testing.assert_array_equal(again.problem.x0, x0)
    assert again.cost == pytest.approx(fresh.cost, rel=1e-10)
    np.testing.assert_allclose(again.z, fresh.z, atol=1e-10)
    assert abs(again.cost - first.cost) > 1e-6             # the new state changes the plan
    settled = solver.solve(z0=again.z)
    assert settled.status == "solved" and settled.iterations <= 1


def test_update_target_and_dt_bounds_match_a_fresh_solver():
    problem = load_problem("slip_hopper").first_order()
    target = problem.terminal_target + 0.01
    bounds = [(lo, 0.9 * hi) for lo, hi in (m.dt_bounds for m in problem.modes)]
    solver = SQPSolver(problem, "robust", strategy="direct").update(target=target,
                                                                    dt_bounds=bounds)
    modes = tuple(replace(m, dt_bounds=b) for m, b in zip(problem.modes, bounds))
    fresh = SQPSolver(replace(problem, terminal_target=target, modes=modes), "robust",
                      strategy="direct").solve()
    result = solver.solve()
    assert result.status == fresh.status
    assert result.cost == pytest.approx(fresh.cost, rel=1e-10)


def _time_consistent(problem, scales):
    """The problem with its modes' input weights × ``scales`` and a tighter first δt bound
    (what the controller's remaining problem changes from period to period,
    control/horizon.py)."""
    modes = [replace(m, input_weights=m.input_weights * s) for m, s in zip(problem.modes, scales)]
    lo, hi = modes[0].dt_bounds
    modes[0] = replace(modes[0], dt_bounds=(lo, 0.8 * hi))
    return replace(problem, modes=tuple(modes))


def test_update_input_weights_gives_the_fresh_solvers_nlp_and_qp():
    """update(input_weights=…, dt_bounds=…, x0=…) of a solver built for one problem gives, at
    one z, the NLP values and Jacobians and the QP step of a solver built for the updated
    problem — equal bit for bit — without rebuilding the NLP or the QP structure; the cost's
    gradient in the new weights matches central finite differences."""
    problem = load_problem("slip_hopper")
    changed = replace(_time_consistent(problem, (0.7, 1.3)),
                      x0=problem.x0 + np.array([0.01, -0.05] + [0.0] * (problem.x0.size - 2)))
    solver = SQPSolver(problem, "robust", strategy="direct")
    structure, qp = solver.nlp.structure, solver.qp
    solver.update(x0=changed.x0, dt_bounds=[m.dt_bounds for m in changed.modes],
                  input_weights=[m.input_weights for m in changed.modes])
    fresh = SQPSolver(changed, "robust", strategy="direct")
    assert solver.nlp.structure is structure and solver.qp is qp
    np.testing.assert_array_equal(solver.problem.modes[0].input_weights,
                                  changed.modes[0].input_weights)
    z = solver.starting_point()
    z = solver.starting_point(np.concatenate([z[:solver.layout.n_inputs] + 0.5,
                                              z[solver.layout.n_inputs:]]))   # u ≠ 0
    steps = []
    for s in (solver, fresh):
        state = s.begin()
        values = s.linearise(z, state)
        scaling = Scaling.at(values, state.lower, state.upper).with_cost(values)
        steps.append((values, s.direction(state, values, scaling, state.penalty)))
    (a, da), (b, db) = steps
    assert a.cost == b.cost
    for name in ("residual", "guards", "tightened", "residual_z", "guards_z", "tightened_z"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(da.step, db.step)
    own_weights = solver.nlp.data_for(replace(changed, modes=problem.modes))
    assert solver.nlp.evaluate(z, data=own_weights).cost != a.cost    # the weights count
    gradient = 2.0 * a.residual_z.T @ a.residual
    h = 1e-6
    for j in (0, 1, solver.layout.n_inputs - 1):      # first-mode inputs, the last input
        e = np.zeros_like(z)
        e[j] = h
        plus, minus = (solver.nlp.evaluate(z + s * e, data=solver.data).cost for s in (1, -1))
        assert gradient[j] == pytest.approx((plus - minus) / (2 * h), rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("kwargs, match", [
    ({}, "nothing to update"),
    ({"x0": [0.1, 0.2, 0.3]}, "x0: expected"),
    ({"x0": [np.nan, 0.0]}, "x0: expected"),
    ({"target": "up"}, "target: expected"),
    ({"delta_max": [-1.0, 0.0]}, "delta_max: expected"),
    ({"dt_bounds": [(0.01, 0.001), (0.01, 0.02)]}, "dt_bounds"),
    ({"input_weights": [[1.0]]}, "input_weights: expected 2 rows of 1"),
    ({"input_weights": [[1.0], [-1.0]]}, "input_weights: expected"),
    ({"input_weights": [[1.0], [np.inf]]}, "input_weights: expected"),
    ({"input_weights": [[1.0], [1.0, 2.0]]}, "input_weights: expected"),
    ({"input_weights": "heavy"}, "input_weights: expected"),
])
def test_update_is_checked(kwargs, match):
    solver = SQPSolver(load_problem("slip_hopper").first_order(), "robust")
    before = solver.data
    with pytest.raises(ValueError, match=match):
        solver.update(**kwargs)
    assert solver.data is before                       # a refused update changes nothing


def test_update_refuses_a_structural_change():
    solver = SQPSolver(load_problem("slip_hopper").first_order(), "robust")
    with pytest.raises(TypeError):
        solver.update(substeps=2)
    other = replace(solver.problem, substeps=2)
    with pytest.raises(ValueError, match="build a new NLP"):
        solver.nlp.data_for(other)
