"""The guard's valleys kept clear by their tube (issue 33, examples/biped_step): a swing foot
whose height dips towards 0 at mid-stance and rises again is a switch nobody planned for the
part of the set that sinks lower; the contact-robust tube imposes the guard's constraint with
its tube there, and only there."""

from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess
from sqp_robust.solver.nlp import PlanningNLP, row_context
from sqp_robust.tubes.guard_clearance import guard_valley

from fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _problem(name: str, model: str):
    return sr.load_problem(str(EXAMPLES / f"{name}.json"),
                           model=load_model_file(str(EXAMPLES / f"{model}.py")))


@pytest.fixture(scope="module")
def biped():
    return _problem("biped_step", "biped_step")


def test_a_valley_is_between_the_departure_and_the_approach():
    # falls to a dip, rises, falls to its switch: the points after the first fall up to the
    # last rise's top are the valley (the first point and the approach are not)
    g = np.array([0.02, 0.01, 0.001, 0.01, 0.03, 0.04, 0.02, 0.0])
    assert guard_valley(g).tolist() == [False, True, True, True, True, False, False, False]
    # a foot rising after liftoff, then falling to touchdown: no valley
    assert not guard_valley(np.array([0.0, 0.05, 0.08, 0.08, 0.05, 0.0])).any()
    # monotone approach (with repeated interval-boundary points): no valley
    assert not guard_valley(np.array([0.3, 0.2, 0.2, 0.1, 0.0])).any()
    # wiggles below the relative tolerance are not a valley
    flat = 0.1 + 1e-12 * np.array([0.0, -1.0, 1.0, 0.0])
    assert not guard_valley(np.append(flat, 0.0)).any()


def test_the_guard_constraint_is_tightened_at_its_valley_only(biped):
    ctx = row_context(biped, "robust")
    assert ctx.clearance == frozenset({(0, "swing_height")})
    assert row_context(biped, "nominal").clearance == frozenset()
    assert row_context(biped.first_order(), "robust").clearance == frozenset()
    nlp = PlanningNLP(biped, "robust")
    (block,) = [b for b in nlp.structure.blocks if b.key == (0, "swing_height", "constraint")]
    assert block.tightened
    values = nlp.evaluate(initial_guess(biped))
    (g,) = [c for c in values.constraints
            if (c.mode_index, c.name, c.kind) == (0, "swing_height", "constraint")]
    valley = guard_valley(g.value)
    assert valley.any() and not valley.all()
    assert np.all(g.radius[~valley] == 0.0) and np.all(g.radius[valley] > 0.0)
    # the approach to the planned touchdown is left to the event-timing window
    assert not valley[-1]


def test_the_clearance_rows_derivatives_against_central_differences(biped):
    nlp = PlanningNLP(biped, "robust")
    z0 = initial_guess(biped)
    key = (0, "swing_height", "constraint")
    row = nlp.structure.offsets[[b.key for b in nlp.structure.blocks].index(key)]
    size = [b for b in nlp.structure.blocks if b.key == key][0].size
    values = nlp.evaluate(z0, linearise=True)
    rows = slice(row, row + size)
    mask = guard_valley([c for c in values.constraints
                         if (c.mode_index, c.name, c.kind) == key][0].value)
    # the valley's extent is held fixed by the small steps of the differences
    fd = central_differences(lambda z: nlp.evaluate(z).tightened[rows], z0, 1e-6)
    exact = values.tightened_z[rows]
    scale = np.abs(fd[mask]).max()
    assert np.abs(exact[mask] - fd[mask]).max() <= 1e-5 * scale
