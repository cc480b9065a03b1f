"""The jumping leg's zero QP step at an infeasible point ends the run (issue 33, item 2;
solver/termination.py ``zero_step_infeasible``): its contact-robust run at uncertainty scale
s = 0.003 from the stored nominal plan made the step 0 from iteration 19 at violation
5.509e-3 and went on to the iteration limit (40 given: 22 zero steps)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_jumping_leg_stalled_at_a_zero_step_ends_within_a_few_iterations():
    import sqp_robust as sr
    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.solver.sqp import SQPSolver

    model = load_model_file(str(ROOT / "examples" / "jumping_leg.py"))
    problem = sr.load_problem(str(ROOT / "examples" / "jumping_leg.json"), model=model)
    problem = replace(problem, solver=replace(problem.solver, max_iterations=40))
    nominal = json.loads((ROOT / "tests" / "data" / "jumping_leg_nominal_plan.json").read_text())
    solver = SQPSolver(problem, "robust", strategy="direct")
    result = solver.stage(0.003, np.asarray(nominal["z"], float))
    assert result.status == "failed", result.message
    assert result.message.startswith("the QP step is 0 at violation"), result.message
    assert result.iterations <= 22, result.message       # before: 40, the limit
    assert result.max_violation > problem.solver.constraint_tolerance
    assert [r.step for r in result.history[-3:]] == [0.0, 0.0, 0.0]
