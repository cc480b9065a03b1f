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


# --- item 16: smaller checks ----------------------------------------------------------

def test_the_old_and_new_key_pairs_checked_are_the_renamed_keys():
    from sqp_robust.results.checks import OLD_AND_NEW_KEYS
    from sqp_robust.results.solve_result import RENAMED_KEYS

    assert dict(OLD_AND_NEW_KEYS) == RENAMED_KEYS


def test_certify_says_which_bound_is_one_sided(tmp_path, solved):
    """``--certify 0.5``: the certificate is a one-sided upper bound, the interval beside it
    two-sided; both lines say which (before: "upper bound 0.451" beside "95 % CI 0–52 %")."""
    from cli_runner import run

    result = tmp_path / "r.json"
    result.write_text(json.dumps(solved("slip_hopper", "robust").to_json()))
    code, _, err = run(["montecarlo", result, "--certify", "0.5", "--quiet", "--out",
                        tmp_path / "mc.json"])
    lines = err.strip().splitlines()
    assert code == 0, err
    assert "one-sided upper bound 0.451 from 5 samples" in lines[0]
    assert "two-sided 95 % CI 0.00–52.18 %" in lines[1]


# --- item 13: sensitivity on an initial guess off its guard ------------------------------

def _slip_with_short_flight(tmp_path):
    data = sr.load_problem("slip_hopper").to_json()
    data["modes"][0]["initial_guess"]["dt"] *= 0.8       # the guess ends 9 cm above the guard
    path = tmp_path / "short.json"
    path.write_text(json.dumps(data))
    return path


def test_sensitivity_says_when_the_initial_guess_does_not_reach_its_guard(tmp_path):
    """Before: the report of a guess ending 9 cm above the touchdown guard printed its
    "prediction by eq. 15" (the planned time) without a word; now one warning line names the
    switch, g there and why the predictions are not eq. 13/15's, and the JSON says
    ``guards[0].reached`` false."""
    from cli_runner import run

    out = tmp_path / "s.json"
    code, _, err = run(["sensitivity", _slip_with_short_flight(tmp_path), "--perturb",
                        "1.05,100", "--out", out])
    assert code == 0, err
    first = err.splitlines()[0]
    assert first.startswith("sqp-robust sensitivity: warning: the initial guess of "
                            "slip_hopper does not reach the guard of switch 1 "
                            "(flight->stance): g = 0.09002"), first
    guards = json.loads(out.read_text())["guards"]
    assert [g["reached"] for g in guards] == [False]
    code, _, err = run(["sensitivity", "slip_hopper", "--perturb", "1.05,100", "--out", out])
    assert code == 0 and "warning" not in err
    assert [g["reached"] for g in json.loads(out.read_text())["guards"]] == [True]


def test_a_switch_the_perturbed_system_does_not_make_is_not_printed_at_nan():
    from sqp_robust.cli.sensitivity import _switch_text

    assert _switch_text(1, 0.1031, 0.1030, float("nan")) == \
        "switch 2 not made by the perturbed system (planned 0.1031 s)"
    assert _switch_text(1, 0.1031, None, None).startswith("switch 2 not made")
