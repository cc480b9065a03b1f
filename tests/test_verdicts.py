"""Issue 34, "Trust every verdict": answers that were wrong with exit 0 (items 1, 3, 4, 5, 12,
13 and 16 of the issue; docs/notes/2026-12-24-verdicts.md has the table before/after).

Each test fails on the code before the issue and passes after it."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.tubes.scenarios import Scenario, ScenarioRound


# --- item 1: the nominal formulation is refined by scenario rows -------------------------

def test_a_nominal_plan_with_tube_scenarios_is_refined_by_its_verifier():
    """``"tube": {"scenarios": true}`` with the nominal formulation calls the verifier and
    re-solves with its scenario row (before: the plan came back unrefined, ``scenario_rounds``
    empty, with ``tube.scenarios`` true)."""
    problem = sr.load_problem("slip_hopper")
    problem = _with_scenarios(problem)
    theta = problem.p_nominal + np.array([0.6, -0.8]) * problem.delta_max
    calls = []

    def verifier(result, scenarios):
        calls.append(len(scenarios))
        if scenarios:
            return ScenarioRound(False, (), {"verdict": "no_violation_found"})
        return ScenarioRound(True, (Scenario(theta, "stance", "F_z", 0.5),),
                             {"verdict": "falsified"})

    result = sr.SQPSolver(problem, "nominal", verifier=verifier).solve()
    assert calls == [0, 1]
    assert [r["verdict"] for r in result.scenario_rounds] == ["falsified", "no_violation_found"]
    assert len(result.scenarios) == 1 and result.formulation == "nominal"
    rows = [c for c in result.constraints if c.kind == "scenario"]
    assert rows and min(float(r.value.min()) for r in rows) > -1e-6


def _with_scenarios(problem):
    import dataclasses

    return dataclasses.replace(problem, tube_options=dataclasses.replace(
        problem.tube_options, scenarios=True))


@pytest.mark.slow
def test_nominal_refinement_is_not_falsified_by_verify():
    """``solve --mode nominal --refine`` as the library does it: the refined SLIP plan (docs/
    verify.md: "SLIP, nominal + scenarios 30.6690") holds under an independent search
    (another seed, twice the budget); before, the plan was the nominal one (cost 21.2277)
    and verify falsified it by −3.958 N on stance.F_z."""
    from sqp_robust.analysis.refinement import solve_refined

    result = solve_refined("slip_hopper", "nominal", budget=300)
    assert result.scenarios and result.scenario_rounds[-1]["verdict"] == "no_violation_found"
    assert result.cost > 25.0
    report = sr.verify(result, budget=600, seed=1)
    assert report.verdict == "no_violation_found", report.summary()
