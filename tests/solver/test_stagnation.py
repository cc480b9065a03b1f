"""Continuation that notices stagnation: the crawl test of a run with a
fallback, and the adaptive uncertainty-scale ladder."""

from __future__ import annotations

from dataclasses import replace

import pytest

from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver.globalisation import LADDER_FAST, next_scale
from sqp_robust.solver.records import IterationRecord
from sqp_robust.solver.termination import (STAGNATION_WINDOW, crawled_feasible, stagnated,
                                           termination)

OPTIONS = SolverOptions()


def record(k, violation, alpha):
    return IterationRecord(k, 1.0, violation, 1e-2, alpha, False, 1.0, 100.0, "solved", 10,
                           0.0, 0.0, 0.0, 0.0, 0.0)


def run(violations, alphas):
    return [record(k, v, a) for k, (v, a) in enumerate(zip(violations, alphas))]


def test_short_steps_that_do_not_halve_the_violation_are_a_crawl():
    n = STAGNATION_WINDOW + 1
    assert stagnated(run([1e-2] * n, [0.125] * n), OPTIONS)
    assert stagnated(run([1e-2] + [6e-3] * (n - 1), [0.25] * n), OPTIONS)


@pytest.mark.parametrize("violations, alphas", [
    ([1e-2] * STAGNATION_WINDOW, [0.1] * STAGNATION_WINDOW),            # too few iterations
    ([1e-2] * 7, [0.1] * 6 + [1.0]),                                    # one full step
    ([1e-2] + [4e-3] * STAGNATION_WINDOW, [0.1] * (STAGNATION_WINDOW + 1)),   # halved
    ([1e-2] * 6 + [1e-7], [0.1] * 7),                                   # feasible now
])
def test_progress_or_a_full_step_is_not_a_crawl(violations, alphas):
    assert not stagnated(run(violations, alphas), OPTIONS)


def test_a_crawl_ends_failed_and_says_so():
    class Values:
        @staticmethod
        def max_violation():
            return 3e-2

    status, message = termination("stagnated", 13, Values(), OPTIONS)
    assert status == "failed" and message.startswith("stagnated:") and "iteration 13" in message


def test_the_ladder_adapts_to_how_the_last_stage_went():
    assert next_scale(0.5, LADDER_FAST) == 1.0                 # easy: the full set next
    assert next_scale(0.5, LADDER_FAST + 1) == 0.75            # hard: half-way to it
    assert next_scale(0.0, 40) == 0.5


def feasible_run(costs, alphas, step=0.127):
    return [IterationRecord(k, c, 4e-11, step, a, False, 1.0, 100.0, "solved", 10,
                            0.0, 0.0, 0.0, 0.0, 0.0)
            for k, (c, a) in enumerate(zip(costs, alphas))]


def test_tiny_steps_at_a_feasible_point_that_barely_move_the_cost_are_a_crawl():
    # examples/wheel_box_corner's direct contact-robust solve: α ≈ 1e-4, cost −3e-6 a step
    n = STAGNATION_WINDOW + 1
    costs = [0.489475 - 3e-6 * k for k in range(n)]
    assert crawled_feasible(feasible_run(costs, [1e-4] * n), OPTIONS)


@pytest.mark.parametrize("costs, alphas, step", [
    ([1.0 - 3e-6 * k for k in range(7)], [1e-4] * 6 + [0.5], 0.127),    # one real step
    ([1.0 - 1e-3 * k for k in range(7)], [1e-4] * 7, 0.127),            # the cost moves
    ([1.0 - 3e-6 * k for k in range(7)], [1e-4] * 7, 1e-5),             # a converging tail
    ([1.0] * STAGNATION_WINDOW, [1e-4] * STAGNATION_WINDOW, 0.127),     # too few iterations
])
def test_progress_a_real_step_or_a_short_qp_step_is_not_a_feasible_crawl(costs, alphas, step):
    assert not crawled_feasible(feasible_run(costs, alphas, step), OPTIONS)


def test_three_iterations_of_a_crawl_are_enough():
    # issue 33, lever (b): examples/slope_lander's direct solve crawled 7 iterations at
    # α = 1e-3–4e-3 at violation 5.2e-3, wheel_box_corner's 7 at α ≈ 1e-4 at a feasible point,
    # before a window of 6 ended them; a window of 3 ends both 3 iterations sooner (the
    # same plans after the fallback)
    assert STAGNATION_WINDOW == 3
    assert stagnated(run([2e-2] + [5.2e-3] * 4, [1.0, 0.0039, 0.002, 0.002, 0.0039]), OPTIONS)
    costs = [0.489475, 0.489463, 0.489461, 0.489455]
    assert crawled_feasible(feasible_run(costs, [1.2e-4, 3.1e-5, 6.1e-5, 3.1e-5], step=0.1),
                            OPTIONS)


def zero_step_run(violations, steps):
    return [IterationRecord(k, 8.42998, v, d, 1.0, False, 1.0, 1.6e8, "solved", 10,
                            0.0, 0.0, 0.0, 0.0, 0.0)
            for k, (v, d) in enumerate(zip(violations, steps))]


def test_a_zero_step_at_an_infeasible_point_ends_the_run():
    # examples/jumping_leg.json at s = 0.003 from its nominal plan: from iteration 19 the QP
    # step is exactly 0 at violation 5.509e-3 (α = 1), 22 iterations to the limit
    from sqp_robust.solver.termination import stalled_reason, zero_step_infeasible

    run_ = zero_step_run([7.6e-3, 5.509e-3, 5.509e-3, 5.509e-3], [0.36, 0.0, 0.0, 0.0])
    assert zero_step_infeasible(run_, OPTIONS)
    direction = type("D", (), {"penalty": 1.6e8, "inconsistent": False, "slack": 0.0})()
    assert stalled_reason(run_, direction, OPTIONS) == "zero_step_infeasible"
    status, message = termination("zero_step_infeasible", 22, type(
        "V", (), {"max_violation": staticmethod(lambda: 5.509e-3)})(), OPTIONS)
    assert status == "failed" and "the QP step is 0 at violation 0.00551" in message


def test_a_zero_step_of_an_inconsistent_qp_is_left_to_the_infeasibility_test():
    # tests/interface/test_cli.py's out-of-reach touchdown: the step is 0 because the
    # linearised rows are inconsistent (slack > 0): that is `infeasible`, not a QP blind spot
    from sqp_robust.solver.termination import stalled_reason

    run_ = zero_step_run([0.2, 0.1, 0.1, 0.1], [0.36, 0.0, 0.0, 0.0])
    for slack, inconsistent in ((0.05, False), (0.0, True)):
        direction = type("D", (), {"penalty": 1.0e3, "inconsistent": inconsistent,
                                   "slack": slack})()
        assert stalled_reason(run_, direction, OPTIONS) == ""


@pytest.mark.parametrize("violations, steps", [
    ([5.5e-3] * 2, [0.0] * 2),                                  # too few iterations
    ([5.5e-3] * 3, [0.0, 0.0, 0.2]),                            # it moved
    ([1e-9] * 3, [0.0] * 3),                                    # feasible: converged
    ([5.5e-3, 5.5e-3, 5.0e-3], [0.0] * 3),                      # new rows (a back-off)
])
def test_a_moving_feasible_or_changed_run_is_not_a_zero_step_stall(violations, steps):
    from sqp_robust.solver.termination import zero_step_infeasible

    assert not zero_step_infeasible(zero_step_run(violations, steps), OPTIONS)
