"""The tube check inside the run (issue 33, lever (c) of
docs/notes/2026-12-25-robust-iterations-3.md): :func:`sqp_robust.solver.tube_check.
samples_check` and how :class:`sqp_robust.solver.backoff.BackoffSchedule` uses it at a
converged iterate."""

from __future__ import annotations

import numpy as np

from sqp_robust.solver.backoff import BackoffSchedule


def _slip():
    import sqp_robust as sr
    from sqp_robust.solver.nlp import row_structure

    problem = sr.load_problem("slip_hopper")
    return problem, row_structure(problem, "robust")


def test_the_in_run_check_agrees_with_the_tube_check_on_a_plan_that_passes():
    """slip_hopper's solved plan passes the tube check (tests/solver/test_tube_check.py):
    the in-run check finds nothing there either; with every boundary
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


def test_a_failed_in_run_check_puts_the_samples_into_every_later_update():
    """Only a converged iterate's computation (``final``) is checked; where the check asks
    for more, β is at least what it asks for, imposed, and the boundary samples are in
    every later update (checked once: the samples' β needs no second check)."""
    from sqp_robust.problem.layout import initial_guess

    problem, structure = _slip()
    z = initial_guess(problem)
    plain = BackoffSchedule(problem, structure.blocks, structure.context)
    plain.update(z, 0.0, 1)
    asked = {k: v + 1.0 for k, v in plain.beta.items()}
    seen = []
    s = BackoffSchedule(problem, structure.blocks, structure.context,
                        samples_check=lambda z, c, beta: seen.append(beta) or asked)
    s.update(z, 0.0, 1, constraints=())
    assert not s.boundary and not seen                  # not a converged iterate
    assert s.update(z + 1e-3, 0.0, 2, final=True, constraints=())
    assert s.boundary and len(seen) == 1
    for k, v in asked.items():
        assert np.all(s.beta[k] >= v)
    s.update(z + 2e-3, 0.0, 3, final=True, constraints=())
    assert len(seen) == 1


def test_a_passing_in_run_check_changes_nothing():
    """A check that finds nothing leaves the schedule as without it (β, no samples)."""
    from sqp_robust.problem.layout import initial_guess

    problem, structure = _slip()
    z = initial_guess(problem)
    runs = []
    for check in (None, lambda z, c, beta: None):
        s = BackoffSchedule(problem, structure.blocks, structure.context, samples_check=check)
        s.update(z, 0.0, 1)
        s.update(z + 1e-3, 0.0, 2, final=True, constraints=())
        runs.append(s)
    assert not runs[1].boundary
    assert set(runs[0].beta) == set(runs[1].beta)
    for k in runs[0].beta:
        np.testing.assert_array_equal(runs[0].beta[k], runs[1].beta[k])
