"""The default globalisation (``solver.globalisation: "auto"``) and the exact-stationary stop
(``solver.exact_stationary``), issue 33 (docs/notes/2026-12-25-convergence-default.md).

``auto`` is the ℓ1-merit line search until its search and recovery fail; then the run goes on
with trust-region steps (``merit`` alone ends it failed, and a strategy falls back to
continuation).  The exact-stationary stop ends a stationary window of exact DAQP steps whose
linear tail has, by its contraction, at most the step tolerance to go."""

from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver import termination as T
from sqp_robust.solver.records import IterationRecord

EXAMPLES = Path(__file__).parents[2] / "examples"


def _record(k, step, solves=("daqp:solved",), cost=1.0):
    return IterationRecord(k, cost, 0.0, step, 1.0, False, 1.0, 100.0, "solved", 10, 0.0, 0.0,
                           0.0, 0.0, 0.0, qp_solves=solves)


def test_the_defaults():
    options = SolverOptions()
    assert options.globalisation == "auto" and options.exact_stationary is False


@pytest.mark.parametrize("value", ["auto", "merit"])
def test_globalisation_auto_and_merit_are_read_from_a_problem_file(value):
    data = sr.load_problem("slip_hopper").to_json()
    data["solver"] = {"globalisation": value, "exact_stationary": True}
    problem = sr.load_problem(data)
    assert problem.solver.globalisation == value and problem.solver.exact_stationary


def test_exact_stationary_must_be_a_boolean_naming_the_field():
    data = sr.load_problem("slip_hopper").to_json()
    data["solver"] = {"exact_stationary": "yes"}
    with pytest.raises(ValueError, match="solver.exact_stationary"):
        sr.load_problem(data)


def test_the_exact_stationary_stop_needs_a_contracting_tail_within_tolerance():
    on, off = SolverOptions(exact_stationary=True), SolverOptions()
    window = T.STATIONARY_WINDOW + 1
    fast = [_record(k, 1e-5 * 0.2 ** k) for k in range(window)]       # ρ = 0.2, last 1.6e-8
    assert T.exact_stationary(fast, on)
    assert not T.exact_stationary(fast, off)                           # the option off
    # the bare stationary window (steps below 1e3·tolerance) is not enough: a tail that
    # contracts slowly (ρ = 0.9) or stalls has more than the tolerance to go
    slow = [_record(k, 1e-5 * 0.9 ** k) for k in range(window)]
    assert T.stationary(slow, on) and not T.exact_stationary(slow, on)
    flat = [_record(k, 2e-6) for k in range(window)]
    assert T.stationary(flat, on) and not T.exact_stationary(flat, on)
    # ρ = 0.5 with the last step at 3e-6: the tail's rest 3e-6 > tolerance 1e-6
    half = [_record(k, 2.4e-5 * 0.5 ** k) for k in range(window)]
    assert not T.exact_stationary(half, on)
    inexact = fast[:-1] + [_record(9, fast[-1].step, ("osqp:solved",))]
    assert not T.exact_stationary(inexact, on)                         # an ADMM step
    assert not T.exact_stationary(fast[1:], on)                        # too short for ρ


def _without_uncertainty(name: str, **solver) -> sr.Problem:
    data = sr.load_problem(name).to_json()
    data["parameters"]["delta_max"] = [0.0] * len(data["parameters"]["delta_max"])
    return sr.load_problem(data).with_solver(**solver)


def test_exact_stationary_ends_earlier_and_at_the_nominal_plan():
    """The zero-uncertainty robust quadruped (secant Hessian) and its nominal solve
    (Gauss–Newton) take other linear tails to one plan: with the stop on they still end
    within 1e-5 in z (the bare window left them 1.6e-5 apart), the robust run in fewer
    iterations than without the stop."""
    problem = _without_uncertainty("planar_quadruped", exact_stationary=True)
    nominal, robust = sr.solve(problem, "nominal"), sr.solve(problem, "robust")
    assert nominal.status == robust.status == "solved"
    assert robust.cost == pytest.approx(nominal.cost, rel=1e-9, abs=0.0)
    assert np.max(np.abs(np.asarray(robust.z) - np.asarray(nominal.z))) < 1e-5
    without = sr.solve(problem.with_solver(exact_stationary=False), "robust")
    assert "stationary" in robust.message and robust.iterations < without.iterations
    assert robust.cost == pytest.approx(without.cost, rel=1e-9, abs=0.0)


@pytest.mark.slow
def test_auto_goes_on_with_trust_region_steps_where_the_merit_search_fails():
    """The wide spring-leg hopper's contact-robust direct solve: the merit search fails its
    line search (the run ends failed, a strategy would fall back to continuation); ``auto``
    takes trust-region steps from there and solves it."""
    from sqp_robust.compiled.usermodel import load_model_file

    model = load_model_file(str(EXAMPLES / "spring_leg_hopper.py"))
    problem = sr.load_problem(str(EXAMPLES / "spring_leg_hopper_wide.json"), model=model)
    merit = sr.solve(problem.with_solver(globalisation="merit"), "robust", strategy="direct")
    assert merit.status == "failed" and "line search" in merit.message
    auto = sr.solve(problem.with_solver(globalisation="auto"), "robust", strategy="direct")
    assert auto.status == "solved", auto.message
    assert auto.iterations > merit.iterations       # it went on where merit stopped


@pytest.fixture(scope="module")
def slip_plan():
    problem = sr.load_problem("slip_hopper")
    result = sr.solve(problem, "robust")
    assert result.status == "solved"
    return problem, np.asarray(result.z)


def test_the_converged_check_replays_the_boundary_along_for_the_tube_check(slip_plan):
    """β from a replay with the boundary samples along is β from the stencil alone, and
    the tube check reads that replay instead of making its own: the same numbers."""
    from sqp_robust.solver.backoff import StencilReplays, second_order_bounds, tube_check_bounds
    from sqp_robust.solver.nlp import row_structure

    problem, z = slip_plan
    structure = row_structure(problem, "robust")
    args = (problem, z, 0.5, structure.blocks, structure.context)
    alone = second_order_bounds(*args)
    replays = StencilReplays()
    along = second_order_bounds(*args, replays=replays, replay_boundary=True)
    assert replays.get(problem, z, 0.5) is not None
    for a, b in zip(alone, along):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    kept = replays.get(problem, z, 0.5)
    fresh = tube_check_bounds(problem, z, structure.blocks, structure.context)
    read = tube_check_bounds(problem, z, structure.blocks, structure.context, replays=replays)
    assert replays.get(problem, z, 0.5) is kept                       # read, not replayed
    for a, b in zip(fresh[:2], read[:2]):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    assert fresh[2] == read[2]
    assert replays.get(problem, z + 1e-9, 0.5) is None                 # another plan: replay
