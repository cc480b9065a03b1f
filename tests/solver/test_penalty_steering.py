"""The elastic QP's penalty loop (solver.qp.penalty_steered_solve): ν is raised while
it buys a smaller linearised violation, and not beyond (the steering rule's test)."""
from types import SimpleNamespace

import numpy as np

from sqp_robust.solver.iteration import PENALTY_RETRIES
from sqp_robust.solver.qp import penalty_steered_solve
from sqp_robust.solver.termination import PENALTY_CAP


def _stub(slack_of_penalty):
    calls = []

    def solve(nu):
        calls.append(nu)
        return SimpleNamespace(ok=True, slack_eq=np.zeros(1),
                               slack_in=np.array([slack_of_penalty(nu)]), nu=nu)
    return solve, calls


def test_an_inconsistent_linearisation_keeps_the_smaller_penalty():
    # the slack sum cannot go below 0.66 (the QP has no consistent step in its box): the
    # old loop went on to ν = 1e8 (7 solves); the steered one stops at the first stall
    solve, calls = _stub(lambda nu: 0.66 + 1e-6 / nu)
    sol, slack, nu, inconsistent = penalty_steered_solve(
        solve, 100.0, viol0=1.0, retries=PENALTY_RETRIES, cap=PENALTY_CAP)
    assert calls == [100.0, 1000.0]
    assert nu == 100.0 and sol.nu == 100.0 and inconsistent
    assert slack == 0.66 + 1e-8


def test_the_penalty_still_rises_while_it_removes_the_slack():
    # slack ∝ 1/ν² until ν = 1e4, where the step becomes consistent
    solve, calls = _stub(lambda nu: 0.0 if nu >= 1e4 else 1e4 / nu ** 2)
    sol, slack, nu, inconsistent = penalty_steered_solve(
        solve, 100.0, viol0=1.0, retries=PENALTY_RETRIES, cap=PENALTY_CAP)
    assert calls == [100.0, 1000.0, 10000.0]
    assert nu == 1e4 and slack == 0.0 and not inconsistent


def test_the_loop_is_bounded_by_the_retries_and_the_cap():
    solve, calls = _stub(lambda nu: 1.0 / nu)          # always 10× smaller: never stalls
    penalty_steered_solve(solve, 100.0, viol0=1.0, retries=PENALTY_RETRIES, cap=PENALTY_CAP)
    assert len(calls) == PENALTY_RETRIES and max(calls) <= PENALTY_CAP
    solve, calls = _stub(lambda nu: 1.0 / nu)
    penalty_steered_solve(solve, 1e7, viol0=1.0, retries=PENALTY_RETRIES, cap=PENALTY_CAP)
    assert calls == [1e7, 1e8]
