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
