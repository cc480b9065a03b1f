"""Continuation that notices stagnation (issue 33, lever 2): the crawl test of a run with a
fallback, and the adaptive uncertainty-scale ladder."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import pytest

from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver.globalisation import LADDER_FAST, next_scale
from sqp_robust.solver.records import IterationRecord
from sqp_robust.solver.termination import STAGNATION_WINDOW, stagnated, termination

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
    ([1e-2] + [4e-3] * 6, [0.1] * 7),                                   # halved: progress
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


def _slip_at_guess():
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.solver.records import Scaling
    from sqp_robust.solver.sqp import SQPSolver

    solver = SQPSolver(load_problem("slip_hopper").first_order(), "nominal")
    state = solver.begin()
    state.values = solver.linearise(solver.starting_point(None), state)
    scaling = Scaling.at(state.values, state.lower, state.upper)
    direction = solver.direction(state, state.values, scaling, state.penalty)
    return solver, state, scaling, direction


def test_the_watchdog_accepts_against_the_worst_recent_merit_and_only_a_few_times():
    """Non-monotone acceptance (lever 1): the full step's merit against the worst of the
    last iterates' (at the current penalty); never without a memory, never more than
    WATCHDOG_STEPS times in a row."""
    from sqp_robust.solver.iteration import WATCHDOG_STEPS

    solver, state, scaling, direction = _slip_at_guess()
    full = solver._trial(state.values.z + direction.step, state, False)
    merit = (lambda v: solver.merit(v, scaling, direction.penalty))
    assert solver.watchdog(state, direction, scaling) == (None, 0.0)      # no memory yet
    assert direction.predicted > 0
    state.recent = [full]          # the reference is the full step's own merit: it is refused
    assert solver.watchdog(state, direction, scaling)[1] != 1.0
    state.watchdog_steps = 0
    worse = solver._trial(state.values.z + 3.0 * direction.step, state, False)
    assert merit(worse) > merit(full)
    state.recent = [worse, full]        # the worst recent merit is above the full step's
    accepted, alpha = solver.watchdog(state, direction, scaling)
    assert alpha == 1.0 and np.allclose(accepted.z, full.z)
    assert state.watchdog_steps == 1
    state.watchdog_steps = WATCHDOG_STEPS
    assert solver.watchdog(state, direction, scaling) == (None, 0.0)
