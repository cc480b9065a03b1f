"""The continuation's ladder stops descending where a stage could no longer lead to s = 1
(issue 33, item 2: the jumping leg's fifth robust stage at s = 0.0625 crawled 65 iterations
after four failed stages; solver/globalisation.py ``descent_stop``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sqp_robust.solver import globalisation
from sqp_robust.solver.globalisation import (LADDER_FLOOR, MAX_STAGES, descent_stop,
                                             halving_futile)


def test_a_stage_below_one_needs_a_stage_after_it():
    assert descent_stop(1.0, MAX_STAGES - 2) is None           # the last stage: s = 1 only
    assert "spent" in descent_stop(0.5, MAX_STAGES - 2)
    assert descent_stop(0.5, MAX_STAGES - 3) is None
    assert descent_stop(LADDER_FLOOR, 0) is None
    assert "floor" in descent_stop(0.5 * LADDER_FLOOR, 0)


def _result(status, iterations, message, violation=0.0):
    return SimpleNamespace(status=status, success=status == "solved", iterations=iterations,
                           z=np.zeros(1), history=(), solve_time_s=0.0, message=message,
                           max_violation=violation)


def _run(monkeypatch, outcome):
    """The continuation with every robust stage's outcome given by ``outcome(scale)``; the
    scales it ran and its result."""
    ran = []

    def robust_stage(solver, scale, z0, callback=None, fallback=False):
        ran.append((scale, fallback))
        status, iterations, *violation = outcome(scale)
        return _result(status, iterations, f"stage at {scale:g}", *violation)

    monkeypatch.setattr(globalisation, "robust_stage", robust_stage)
    monkeypatch.setattr(globalisation, "with_stage_seconds", lambda result, began: result)
    monkeypatch.setattr(globalisation, "replace",
                        lambda r, **k: SimpleNamespace(**{**vars(r), **k}))
    solver = SimpleNamespace(nominal_stage=lambda z0, callback: _result("solved", 7, "nominal"))
    return ran, globalisation.continuation(solver, None)


def test_a_ladder_that_solves_nothing_stops_before_its_last_stage(monkeypatch):
    # each smaller set stalls closer to feasible (the set's size is what stops the solve)
    ran, result = _run(monkeypatch, lambda scale: ("failed", 12, 0.1 * scale))
    # before: s = 1, 0.5, 0.25, 0.125 and a fifth stage at 0.0625 whose plan could start
    # nothing (no stage left for s = 1)
    assert ran == [(1.0, True), (0.5, True), (0.25, True), (0.125, True)]
    assert result.status == "failed" and result.iterations == 7 + 4 * 12
    assert "no stage at s = 0.0625, the continuation's stages are spent" in result.message
    assert "solved no uncertainty scale (s = 1, 0.5, 0.25, 0.125)" in result.message


def test_a_smaller_set_stalled_no_closer_to_feasible_ends_the_descent(monkeypatch):
    # the jumping leg from its nominal plan: s = 1 stalled at 3.3e-2, s = 0.5 at 8.2e-2
    stalled = {1.0: 3.3e-2, 0.5: 8.2e-2}
    ran, result = _run(monkeypatch, lambda scale: ("failed", 12, stalled.get(scale, 1e-9)))
    assert [s for s, _ in ran] == [1.0, 0.5]
    assert "halving the set did not help: the stage at s = 0.5 stalled at violation 0.082, " \
        "the one at s = 1 at 0.033" in result.message
    assert "solved no uncertainty scale (s = 1, 0.5)" in result.message


def test_halving_is_futile_only_for_a_smaller_set_from_the_same_plan_no_closer():
    assert halving_futile(None, 0.5, 1.0) is None                 # after a solved stage
    assert halving_futile((1.0, 3.3e-2), 0.5, 3.2e-2) is None     # closer: it may help
    assert halving_futile((1.0, 3.3e-2), 0.5, 3.3e-2) is not None
    assert halving_futile((1.0, 3.3e-2), 0.5, float("nan")) is None
    assert halving_futile((0.5, 3.3e-2), 0.75, 1.0) is None       # not a smaller set
    assert halving_futile((1.0, 0.0), 0.5, 0.0) is None           # feasible: says nothing


def test_the_largest_scale_solved_is_reported(monkeypatch):
    solved = {0.5, 0.625}
    ran, result = _run(monkeypatch,
                       lambda scale: ("solved" if scale in solved else "failed", 20))
    assert [s for s, _ in ran] == [1.0, 0.5, 0.75, 0.625]     # not 0.8125: no stage after it
    assert result.status == "failed"
    assert "the continuation solved the uncertainty scale 0.625 at most" in result.message


@pytest.mark.parametrize("solved_at", [0.5, 0.25, 0.125])
def test_a_ladder_that_reaches_one_is_unchanged(monkeypatch, solved_at):
    # a stage solved quickly (≤ LADDER_FAST iterations) sends the next to s = 1
    calls = {"n": 0}

    def outcome(scale):
        calls["n"] += 1
        if scale == 1.0 and calls["n"] > 1:
            return "solved", 5
        return ("solved", 5) if scale == solved_at else ("failed", 9, 0.1 * scale)

    ran, result = _run(monkeypatch, outcome)
    assert [s for s, _ in ran][-2:] == [solved_at, 1.0] and result.status == "solved"
