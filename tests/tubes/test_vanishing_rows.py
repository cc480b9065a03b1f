"""Constraints that vanish at their mode's start by construction: the
clutched spring-leg hopper's ground force F = k(ℓ₀ − z) + a is 0 at touchdown for every
mass and stiffness (the leg at rest length, the actuator unloaded by the reset).  Found by
the zero-at-switch check, treated by the rows (no tube at the switch instant nor on the
early-switch branch) instead of refused, and said in the result."""

import warnings
from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess
from sqp_robust.solver.nlp import PlanningNLP, row_context
from sqp_robust.solver.sanity import vanishing_at_entry

from fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _problem(name: str, model: str):
    return sr.load_problem(str(EXAMPLES / f"{name}.json"),
                           model=load_model_file(str(EXAMPLES / f"{model}.py")))


@pytest.fixture(scope="module")
def clutched():
    return _problem("clutched_leg_hopper", "clutched_leg_hopper")


def test_the_zero_at_switch_check_finds_the_force_that_ramps_from_zero(clutched):
    found = vanishing_at_entry(clutched)
    assert [(f.switch, f.mode, f.constraint, f.at_start) for f in found] == [
        (1, "stance2", "F", True)]
    assert "identically 0 on the guard surface of transition flight->stance2" in \
        found[0].describe()
    # the spring-leg hopper's F = u at touchdown: not identically 0 (the input may push)
    assert vanishing_at_entry(_problem("spring_leg_hopper", "spring_leg_hopper")) == ()


def test_rows_of_a_vanishing_constraint(clutched):
    """Robust formulation: F has no post-window rows and no tube at stance 2's first point
    (0 there once the flight ends on its guard), its tube everywhere else; nominal: nothing
    treated."""
    ctx = row_context(clutched, "robust")
    assert ctx.vanishing == frozenset({(2, "F")})
    post = ctx.windows[1][1]
    assert "F" not in post and "stroke" in post
    assert row_context(clutched, "nominal").vanishing == frozenset()
    nlp = PlanningNLP(clutched, "robust")
    values = nlp.evaluate(initial_guess(clutched))
    (F,) = [c for c in values.constraints if (c.mode_index, c.name, c.kind) == (2, "F",
                                                                                  "constraint")]
    assert F.radius[0] == 0.0 and np.all(F.radius[1:] > 0.0)


def test_the_treated_rows_derivatives_against_central_differences(clutched):
    """∂(c − ρ)/∂z of every stacked row (the untightened first point of stance 2's F
    included) against central differences of the rows."""
    nlp = PlanningNLP(clutched, "robust")
    z = initial_guess(clutched)
    lin = nlp.evaluate(z, linearise=True)
    fd = central_differences(lambda v: nlp.evaluate(v).tightened, z, 1e-6)
    scale = 1.0 + np.abs(fd).max(axis=1, keepdims=True)
    assert np.max(np.abs(lin.tightened_z - fd) / scale) < 1e-4


def test_the_robust_solve_treats_it_and_says_so(clutched):
    """The robust solve no longer stops at the model check; it warns and its message says
    what the rows do (its replay: docs/notes/2026-12-24-convergence-robust.md)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = sr.solve(clutched.first_order(), "robust")
    assert result.trajectory is not None
    assert "stance2.F (at flight->stance2) vanish(es) at the mode's start" in result.message
    assert any("vanish(es) at the mode's start" in str(w.message) for w in caught)
    (F,) = [c for c in result.constraints if (c.mode_index, c.name, c.kind) == (2, "F",
                                                                                 "constraint")]
    assert F.radius[0] == 0.0 and F.value[0] == pytest.approx(0.0, abs=1e-6)
    assert np.all(F.value[1:] - F.radius[1:] >= -1e-6)
