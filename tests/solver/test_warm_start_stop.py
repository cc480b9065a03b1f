"""Intermediate stages stop at their first stationary window (issue 33): a stage whose plan
only warm-starts the next one (the first-order stage before s = 1, the continuation's nominal
stage and its scales below 1) does not run its linear tail down to the step tolerance."""

from __future__ import annotations

import pytest

from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver.records import IterationRecord
from sqp_robust.solver.termination import (STATIONARY_WINDOW, settled_for_warm_start,
                                           termination)

OPTIONS = SolverOptions()


def tail(costs, steps, violation=1e-9):
    return [IterationRecord(k, c, violation, s, 1.0, False, 1.0, 100.0, "solved", 10,
                            0.0, 0.0, 0.0, 0.0, 0.0)
            for k, (c, s) in enumerate(zip(costs, steps))]


# examples/slope_lander's first-order stage, its iterations 25–27 (feasible from 25; the
# cost 1.60894 unchanged, steps 2e-5 → 6e-6): on main 5 more iterations to the tolerance
SLOPE_TAIL = tail([1.6089401, 1.6089400, 1.6089400], [2e-5, 1e-5, 6e-6], violation=6e-7)


def test_a_feasible_tail_at_an_unchanged_cost_settles_an_intermediate_stage():
    assert settled_for_warm_start(SLOPE_TAIL, OPTIONS, warm_start=True)


def test_a_stage_whose_plan_is_the_result_runs_its_tail_to_the_tolerance():
    assert not settled_for_warm_start(SLOPE_TAIL, OPTIONS, warm_start=False)


@pytest.mark.parametrize("records", [
    tail([1.0] * (STATIONARY_WINDOW - 1), [1e-4] * (STATIONARY_WINDOW - 1)),   # too few
    tail([1.0, 0.999, 0.998], [1e-4] * 3),                                   # the cost moves
    tail([1.0] * 3, [1e-4] * 3, violation=1e-3),                             # infeasible
    tail([1.0] * 3, [1e-4, 1e-4, 2e-3]),                                     # a real step
])
def test_progress_or_infeasibility_does_not_settle_a_stage(records):
    assert not settled_for_warm_start(records, OPTIONS, warm_start=True)


def test_a_settled_stage_is_solved_and_says_why():
    class Values:
        @staticmethod
        def max_violation():
            return 1e-9

    class Direction:
        norm = 2.3e-4

    status, message = termination("settled_for_warm_start", 17, Values(), OPTIONS,
                                  direction=Direction())
    assert status == "solved" and message.startswith("settled for a warm start:")


def test_only_the_intermediate_stages_run_as_warm_starts(monkeypatch):
    # the wiring: the first-order stage, the nominal stage and the scales below 1 pass
    # warm_start; the direct solve and s = 1 do not
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.problem.description import TubeOptions
    from sqp_robust.solver import iteration
    from sqp_robust.solver.globalisation import robust_stage
    from sqp_robust.solver.sqp import SQPSolver
    from dataclasses import replace

    seen = []

    def iterate(self, z0=None, callback=None, data=None, fallback=False, warm_start=False):
        seen.append((self.formulation, data.problem.tube_options.is_first_order, warm_start))
        return "ran"

    monkeypatch.setattr(iteration.SQPIteration, "iterate", iterate)
    problem = replace(load_problem("slip_hopper"), tube_options=TubeOptions())
    solver = SQPSolver(problem, "robust")
    solver.first_order_stage(None)
    solver.nominal_stage(None)
    solver.stage(0.5, None)
    solver.stage(1.0, None)
    monkeypatch.setattr("sqp_robust.solver.globalisation.grazing_switches", lambda r: [])
    seen_before = len(seen)
    for scale in (0.5, 1.0):
        try:
            robust_stage(solver, scale, None)
        except AttributeError:          # "ran" is no result; the call is what is checked
            pass
    assert seen[:4] == [("robust", True, True), ("nominal", False, True),
                        ("robust", False, False), ("robust", False, False)]
    assert [w for _, _, w in seen[seen_before:]] == [True, False]


# examples/slope_lander's first-order stage, its iterations 17–19 (main: 27 iterations, the
# violation falling 0.4× an iteration to the tolerance at an unchanged cost)
SLOPE_NEAR = [IterationRecord(k, c, v, s, 1.0, False, 1.0, 100.0, "solved", 10,
                              0.0, 0.0, 0.0, 0.0, 0.0)
              for k, (c, v, s) in enumerate(zip([1.608935191, 1.60893452, 1.608936918],
                                                [3.963e-4, 2.545e-4, 1.028e-4],
                                                [5.554e-4, 3.723e-4, 2.257e-4]))]


def test_a_settled_cost_near_feasibility_ends_an_intermediate_stage():
    from sqp_robust.solver.termination import settled_near_feasible, warm_start_reason

    assert settled_near_feasible(SLOPE_NEAR, OPTIONS)
    assert not settled_for_warm_start(SLOPE_NEAR, OPTIONS, warm_start=True)  # infeasible
    assert warm_start_reason(SLOPE_NEAR, OPTIONS, True) == "settled_near_feasible"
    assert warm_start_reason(SLOPE_NEAR, OPTIONS, False) == ""    # the plan is the result
    assert warm_start_reason(SLOPE_TAIL, OPTIONS, True) == "settled_for_warm_start"
    assert warm_start_reason(SLOPE_NEAR[:2], OPTIONS, True) == ""  # too few iterations


def _near(costs, violations, steps):
    return [IterationRecord(k, c, v, s, 1.0, False, 1.0, 100.0, "solved", 10,
                            0.0, 0.0, 0.0, 0.0, 0.0)
            for k, (c, v, s) in enumerate(zip(costs, violations, steps))]


@pytest.mark.parametrize("records", [
    _near([1.0] * 3, [6e-4, 5.5e-4, 5.2e-4], [1e-4] * 3),              # above 5e-4
    _near([1.0] * 3, [1e-4, 2e-4, 3e-4], [1e-4] * 3),                  # rising
    _near([1.0, 1.0001, 1.0002], [3e-4, 2e-4, 1e-4], [1e-4] * 3),      # the cost moves 2e-4
    _near([1.0] * 3, [3e-4, 2e-4, 1e-4], [1e-4, 2e-3, 1e-4]),          # a real step
    _near([1.0, 1.000001, 1.0], [3e-4, 2e-4, 1e-7], [1e-4] * 3),       # feasible: the
    # stationary window's test (cost to 1e-7) judges a feasible tail
])
def test_a_moving_cost_a_large_or_rising_violation_or_a_real_step_does_not(records):
    from sqp_robust.solver.termination import settled_near_feasible

    assert not settled_near_feasible(records, OPTIONS)


def test_a_stage_settled_near_feasibility_is_solved_and_gives_its_violation(monkeypatch):
    from sqp_robust.solver import termination as T

    class Values:
        value = 1.03e-4

        @classmethod
        def max_violation(cls):
            return cls.value

    status, message = termination("settled_near_feasible", 19, Values(), OPTIONS)
    assert status == "solved" and "1.03e-04" in message and "near feasibility" in message
    Values.value = 2e-3                  # never solved above the threshold
    assert termination("settled_near_feasible", 19, Values(), OPTIONS)[0] == "infeasible"
    monkeypatch.setattr(T, "WARM_START_NEAR", False)
    assert not T.settled_near_feasible(SLOPE_NEAR, OPTIONS)


@pytest.mark.slow    # two first-order solves of a user model: 91 s at load 12 on 2 cores
def test_slope_landers_first_order_stage_settles_near_feasibility(monkeypatch):
    """The real case (examples/slope_lander, a user model of issue 33): its first-order
    stage — the paper's tube, from the problem's guess — ends at its iteration 19 at a
    violation ≤ 5e-4 instead of running 8 more iterations to the tolerance at a cost that no
    longer moves (main: 27); the plan's cost is that of the full run to 1e-5."""
    from pathlib import Path

    import sqp_robust as sr
    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.solver import termination as T
    from sqp_robust.solver.sqp import SQPSolver

    examples = Path(__file__).parents[2] / "examples"
    problem = sr.load_problem(str(examples / "slope_lander.json"),
                              model=load_model_file(str(examples / "slope_lander.py")))
    near = SQPSolver(problem, "robust").first_order_stage(None)
    assert near.status == "solved" and "near feasibility" in near.message, near.message
    assert 1e-6 < near.max_violation <= T.WARM_START_VIOLATION
    monkeypatch.setattr(T, "WARM_START_NEAR", False)
    full = SQPSolver(problem, "robust").first_order_stage(None)
    assert full.status == "solved" and full.max_violation <= 1e-6
    assert near.iterations < full.iterations
    assert near.cost == pytest.approx(full.cost, rel=1e-5)
