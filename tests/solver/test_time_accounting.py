"""Every second of a solve in its iteration records (issue 33, lever 5).

``SolveResult.solve_time_s`` of a whole solve — the runs of its strategy (the direct solve,
a continuation's stages), their set-up and grazing checks, the tube check of the solved plan
and its re-solves — against the sum of its records' parts (``IterationRecord.accounted_s``):
the two are measured independently (one clock around the solve; per-part clocks inside it),
so a part left out of the records shows as a gap.
"""

from __future__ import annotations

import pytest

from sqp_robust.problem.loading import load_problem
from sqp_robust.solver import tube_check
from sqp_robust.solver.records import IterationRecord, with_check_seconds
from sqp_robust.solver.sqp import SQPSolver
from sqp_robust.solver.trust_region import converged_as_far_as_it_can, stalled_trust_region


def _gap(result) -> tuple[float, float]:
    accounted = sum(h.accounted_s for h in result.history)
    return accounted, result.solve_time_s


def _assert_accounted(result):
    accounted, total = _gap(result)
    assert len(result.history) == result.iterations
    assert accounted <= total + 1e-9
    assert total - accounted <= 0.03 * total + 0.02, (accounted, total)


@pytest.mark.parametrize("strategy", ["auto", "continuation"])
def test_the_records_account_for_a_whole_solve(strategy):
    """The contact-robust SLIP (tube check included; the continuation: nominal stage, its
    set-up and the stage at s = 1)."""
    result = SQPSolver(load_problem("slip_hopper"), "robust", strategy=strategy).solve()
    assert result.success
    _assert_accounted(result)
    # the tube check ran on the solved plan: its seconds are on the last record
    assert result.history[-1].check_time_s > 0.0


def test_the_records_of_every_tube_check_re_solve_are_kept(monkeypatch):
    """A tube check that never passes (its tolerance below any shortfall) re-solves
    ROUNDS times: every run's records are in the result, and every second."""
    monkeypatch.setattr(tube_check, "TOLERANCE", -1.0)
    result = SQPSolver(load_problem("slip_hopper"), "robust", strategy="direct").solve()
    checks = [e for e in result.backoff_rounds if e.get("check") == "tube"]
    assert sum(1 for e in checks if e.get("applied")) == tube_check.ROUNDS
    # one record per iteration of every run; the runs restart their count
    assert len(result.history) == result.iterations
    assert sum(1 for h in result.history if h.iteration == 1) == tube_check.ROUNDS + 1
    assert sum(1 for h in result.history if h.check_time_s > 0) == tube_check.ROUNDS + 1
    _assert_accounted(result)


def _record(check=0.0):
    return IterationRecord(1, 1.0, 0.0, 1e-5, 1.0, False, 1.0, 100.0, "solved", 10, 0.001,
                           0.1, 0.2, 0.0, 0.3, direction_time_s=0.4, backoff_time_s=0.5,
                           other_time_s=0.6, check_time_s=check)


def test_check_seconds_go_to_the_last_record():
    history = (_record(), _record(0.25))
    out = with_check_seconds(history, 0.5)
    assert out[0] == history[0]
    assert out[1].check_time_s == pytest.approx(0.75)
    assert out[1].accounted_s == pytest.approx(0.1 + 0.2 + 0.3 + 0.4 + 0.5 + 0.6 + 0.75)
    assert with_check_seconds((), 1.0) == ()
    assert with_check_seconds(history, 0.0) == history


class _Values:
    def __init__(self, violation):
        self.violation = violation

    def max_violation(self):
        return self.violation


class _Direction:
    def __init__(self, norm):
        self.norm = norm


class _State:
    def __init__(self, violation, radius):
        self.values, self.radius = _Values(violation), radius


def test_a_trust_region_run_stops_only_where_a_failed_search_ends_it_solved():
    """converged_as_far_as_it_can is failed_search_reason's ``stalled_feasible`` test:
    feasible and the step below 1e3·tolerance — nothing else."""
    from sqp_robust.problem.description import SolverOptions
    from sqp_robust.solver.termination import failed_search_reason

    class _QPDirection(_Direction):
        slack, penalty = 0.0, 1.0

    opts = SolverOptions()
    for violation in (0.0, 0.5 * opts.constraint_tolerance, 2 * opts.constraint_tolerance):
        for norm in (1e-9, 0.5e3 * opts.tolerance, 2e3 * opts.tolerance):
            d = _QPDirection(norm)
            expect = failed_search_reason(_Values(violation), d, opts) == "stalled_feasible"
            assert converged_as_far_as_it_can(_Values(violation), d, opts) is expect
            assert stalled_trust_region(_State(violation, 1e-3), d, opts) is expect
            assert stalled_trust_region(_State(violation, None), d, opts) is False
