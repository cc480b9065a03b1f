"""The continuation's ladder stops descending where a stage could no longer lead to s = 1
(issue 33, item 2: the jumping leg's fifth robust stage at s = 0.0625 crawled 65 iterations
after four failed stages; solver/globalisation.py ``descent_stop``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sqp_robust.solver import globalisation
from sqp_robust.solver.globalisation import LADDER_FLOOR, MAX_STAGES, descent_stop


def test_a_stage_below_one_needs_a_stage_after_it():
    assert descent_stop(1.0, MAX_STAGES - 2) is None           # the last stage: s = 1 only
    assert "spent" in descent_stop(0.5, MAX_STAGES - 2)
    assert descent_stop(0.5, MAX_STAGES - 3) is None
    assert descent_stop(LADDER_FLOOR, 0) is None
    assert "floor" in descent_stop(0.5 * LADDER_FLOOR, 0)


def _result(status, iterations, message):
    return SimpleNamespace(status=status, success=status == "solved", iterations=iterations,
                           z=np.zeros(1), history=(), solve_time_s=0.0, message=message)


def _run(monkeypatch, outcome):
    """The continuation with every robust stage's outcome given by ``outcome(scale)``; the
    scales it ran and its result."""
    ran = []

    def robust_stage(solver, scale, z0, callback=None, fallback=False):
        ran.append((scale, fallback))
        return _result(*outcome(scale), f"stage at {scale:g}")

    monkeypatch.setattr(globalisation, "robust_stage", robust_stage)
    monkeypatch.setattr(globalisation, "with_stage_seconds", lambda result, began: result)
    monkeypatch.setattr(globalisation, "replace",
                        lambda r, **k: SimpleNamespace(**{**vars(r), **k}))
    solver = SimpleNamespace(nominal_stage=lambda z0, callback: _result("solved", 7, "nominal"))
    return ran, globalisation.continuation(solver, None)


def test_a_ladder_that_solves_nothing_stops_before_its_last_stage(monkeypatch):
    ran, result = _run(monkeypatch, lambda scale: ("failed", 12))
    # before: s = 1, 0.5, 0.25, 0.125 and a fifth stage at 0.0625 whose plan could start
    # nothing (no stage left for s = 1)
    assert ran == [(1.0, True), (0.5, True), (0.25, True), (0.125, True)]
    assert result.status == "failed" and result.iterations == 7 + 4 * 12
    assert "no stage at s = 0.0625: the continuation's stages are spent" in result.message
    assert "solved no uncertainty scale (s = 1, 0.5, 0.25, 0.125)" in result.message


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
        return ("solved", 5) if scale == solved_at else ("failed", 9)

    ran, result = _run(monkeypatch, outcome)
    assert [s for s, _ in ran][-2:] == [solved_at, 1.0] and result.status == "solved"
