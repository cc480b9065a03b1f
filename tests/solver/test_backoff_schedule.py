"""The β schedule's update rules (issue 33: fewer re-convergences after β updates).

Levers (a) and (b) of docs/notes/2026-12-25-robust-iterations-3.md on
:class:`sqp_robust.solver.backoff.BackoffSchedule`: an update held until the iterate meets
the rows of the β imposed, and β predicted along the plan's motion.  The rules are pure
functions of the schedule's state; what they do to the corpus is measured in the note.
"""

from __future__ import annotations

import numpy as np
import pytest

from sqp_robust.solver import backoff
from sqp_robust.solver.backoff import BackoffSchedule

KEY = (0, "foot_height", "path")


def schedule(beta=None) -> BackoffSchedule:
    """A schedule whose problem is never touched by the rules under test."""
    return BackoffSchedule(problem=None, blocks=(), context=None, beta=beta)


def test_an_update_is_held_while_the_iterate_misses_the_rows_of_the_imposed_beta():
    s = schedule({KEY: np.array([0.5, 2.0])})         # largest β 2: an update moves ≥ 0.1
    assert s.holds(step=1e-3, violation=0.2)            # still converging onto the rows
    assert not s.holds(step=1e-3, violation=0.05)       # meets them to a tenth of an update
    assert s.holds(step=2e-2, violation=0.0)            # a long step: the plan still moves


def test_due_waits_while_held_and_the_motion_adds_up(monkeypatch):
    monkeypatch.setattr(backoff, "HOLD_UPDATES", True)
    s = schedule({KEY: np.array([2.0])})
    assert not s.due(5e-3, violation=1.0)               # held (on main: not yet 1e-2 either)
    assert not s.due(6e-3, violation=1.0)               # 1.1e-2 moved, but held
    assert s.due(1e-3, violation=0.0)                   # feasible, short step: one update
    monkeypatch.setattr(backoff, "HOLD_UPDATES", False)
    s = schedule({KEY: np.array([2.0])})
    s.due(5e-3, violation=1.0)
    assert s.due(6e-3, violation=1.0)                   # the lever off: the motion alone


def test_the_first_beta_is_never_held():
    s = schedule()
    assert s.due(5e-3, violation=1e3)                   # no β yet: the first once a step < 1e-2


def test_beta_is_extrapolated_along_a_contracting_motion():
    s = schedule()
    first = {KEY: np.array([1.0, 3.0])}
    assert s._extrapolated(first, 0.04) is first        # the first computation: as computed
    # the plan moved 0.01 since, a quarter of the motion before: r/(1 − r) = 1/3 more growth
    out = s._extrapolated({KEY: np.array([1.2, 2.5])}, 0.01)
    np.testing.assert_allclose(out[KEY], [1.2 + 0.2 / 3.0, 2.5])   # only upwards


def test_extrapolation_is_at_most_one_more_motion_of_growth():
    s = schedule()
    s._extrapolated({KEY: np.array([1.0])}, 0.01)
    out = s._extrapolated({KEY: np.array([1.5])}, 0.02)             # not contracting
    np.testing.assert_allclose(out[KEY], [2.0])


def test_a_converged_plan_is_not_extrapolated():
    s = schedule()
    s._extrapolated({KEY: np.array([1.0])}, 0.04)
    new = {KEY: np.array([1.3])}
    assert s._extrapolated(new, 0.0) is new


@pytest.mark.parametrize("flag", ["HOLD_UPDATES", "EXTRAPOLATE"])
def test_the_levers_are_on_by_default(flag):
    assert getattr(backoff, flag) is True


def _slip():
    import sqp_robust as sr
    from sqp_robust.solver.nlp import row_structure

    problem = sr.load_problem("slip_hopper")
    return problem, row_structure(problem, "robust")


def test_the_first_beta_check_agrees_with_the_tube_check_on_a_plan_that_passes():
    """slip_hopper's solved plan passes the tube check (tests/solver/test_tube_check.py):
    the check at a first β (lever (c)) finds nothing there either; with every boundary
    sample's violation made 10× its row's tube, it asks for the samples' β."""
    import sqp_robust as sr
    from sqp_robust.solver import tube_check

    problem, structure = _slip()
    result = sr.solve(problem, "robust")
    check = tube_check.samples_check(structure, problem, None, 1e-6)
    assert check(result.z, result.constraints, result.backoff) is None
    real = tube_check.tube_check_bounds

    def violated(*args, **kwargs):
        required, violation, missed = real(*args, **kwargs)
        return required, {k: 10.0 * (1.0 + v) for k, v in violation.items()}, missed

    tube_check.tube_check_bounds = violated
    try:
        required = check(result.z, result.constraints, result.backoff)
    finally:
        tube_check.tube_check_bounds = real
    assert required is not None and set(required) >= set(result.backoff)


def test_a_failed_first_beta_check_puts_the_samples_into_every_update():
    """The schedule's first computation with a samples check that asks for more: β is at
    least what it asks for, and the boundary samples are in every later update."""
    from sqp_robust.problem.layout import initial_guess

    problem, structure = _slip()
    z = initial_guess(problem)
    plain = BackoffSchedule(problem, structure.blocks, structure.context)
    plain.update(z, 0.0, 1)
    asked = {k: v + 1.0 for k, v in plain.beta.items()}
    seen = []
    s = BackoffSchedule(problem, structure.blocks, structure.context,
                        samples_check=lambda z, c, beta: seen.append(beta) or asked)
    assert not s.boundary
    s.update(z, 0.0, 1, constraints=())
    assert s.boundary and len(seen) == 1
    for k, v in asked.items():
        assert np.all(s.beta[k] >= v)
    s.update(z + 1e-3, 0.0, 2, constraints=())
    assert len(seen) == 1                               # checked at the first β only
