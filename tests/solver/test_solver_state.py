"""The solver keeps no per-run state: runs through one object do not see each other, and
``update(x0=…)`` re-solves from a new initial state without rebuilding anything."""

from dataclasses import replace

import numpy as np
import pytest

from sqp_robust.problem import load_problem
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
        if record.iteration == 2 and not inner:
            inner.append(shared.solve(z0=nominal.z))

    outer = shared.solve(callback=interleave)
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


@pytest.mark.parametrize("kwargs, match", [
    ({}, "nothing to update"),
    ({"x0": [0.1, 0.2, 0.3]}, "x0: expected"),
    ({"x0": [np.nan, 0.0]}, "x0: expected"),
    ({"target": "up"}, "target: expected"),
    ({"delta_max": [-1.0, 0.0]}, "delta_max: expected"),
    ({"dt_bounds": [(0.01, 0.001), (0.01, 0.02)]}, "dt_bounds"),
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
