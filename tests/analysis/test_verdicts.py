"""Verdicts that must not be wrong with exit 0: a solve, replay, verify or sensitivity report
that would have claimed success where it had none (the cases and their history:
docs/notes/2026-12-24-verdicts.md).  Each test fails on the code before the fix."""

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


# --- item 5: a closed-loop result without its gains ------------------------------------

def test_a_closed_loop_result_without_gains_is_not_replayed_open_loop(tmp_path, solved):
    """Before: ``feedback: null`` in a slip_closed_loop result was replayed open loop under
    the closed-loop problem (verify falsified, Monte Carlo 136/200) without a word."""
    import dataclasses

    from cli_runner import run
    from sqp_robust.replays import ReplayPlan

    result = solved("slip_closed_loop", "robust")
    data = result.to_json()
    data["feedback"] = None
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))
    for command in ("verify", "montecarlo"):
        code, _, err = run([command, path, "--quiet", "--out", tmp_path / "out.json"])
        assert code == 2, err
        assert "feedback: is null, but its problem_definition plans a closed-loop tracking " \
               "law (feedback: lqr)" in err
    assert not (tmp_path / "out.json").exists()
    with pytest.raises(ValueError, match="holds no gains, but problem slip_closed_loop"):
        ReplayPlan.from_result(dataclasses.replace(result, gains=None))


# --- item 4: one failure rule for the margins and the replay ----------------------------

def _jump_plan():
    """The SLIP with flight.foot_height checked, its flight input jumping from −10 N to 0 at
    t = 0.231 s, when the body is below the rest length: the longer leg puts the foot 1.2 cm
    under the ground at once — an input jump that fires the touchdown guard (the replay rule:
    a switch, not a failure)."""
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.problem.schema import problem_from_dict
    from sqp_robust.solver.nlp import evaluate_plan

    data = sr.load_problem("slip_hopper").to_json()
    data["constraints"].append({"mode": "flight", "name": "foot_height", "robust": False,
                                "failure": "foot_strike"})
    problem = problem_from_dict(data)
    layout = plan_layout(problem)
    inputs, dts = layout.unpack(sr.solve(problem.first_order(), "robust").z)
    inputs[0][:14], inputs[0][14:] = -10.0, 0.0
    return problem, evaluate_plan(problem, "robust", layout.pack(inputs, [0.0165, dts[1]]))


@pytest.mark.parametrize("kernels", ["compiled", "numpy"])
def test_a_sample_fails_exactly_when_a_margin_is_below_zero_at_an_input_jump(kernels,
                                                                            monkeypatch):
    """Before: margin −0.0117 m on flight.foot_height at the jump with failure None (the
    replay switches there); now the margin there is 0, and on both loops a sample fails
    exactly when one of its margins is < 0."""
    from sqp_robust.replays import IntegratorOptions, ReplayPlan, replay

    if kernels == "numpy":
        monkeypatch.setenv("SQP_ROBUST_KERNELS", "numpy")
    problem, result = _jump_plan()
    plan = ReplayPlan.from_result(result, problem)
    P = problem.p_nominal + np.array([[0, 0], [0.5, 0.5], [-1, 0], [1, 0], [0, 1], [0, -1],
                                      [0.6, -0.8]]) * problem.delta_max
    rep = replay(problem.compiled_model(), plan, P, record=False, margins=True,
                 options=IntegratorOptions())
    column = [c for _, c, _ in plan.checks].index("foot_height")
    assert np.allclose(rep.switch_times[:, 0], 0.231)
    assert np.all(rep.margins[:, column] == 0.0) and np.allclose(rep.margin_times[:, column],
                                                                 0.231)
    failed = rep.failure != None  # noqa: E711
    lowest = np.minimum(rep.margins.min(axis=1), rep.contact_margin)
    assert failed.any() and not failed.all()
    assert np.array_equal(failed, lowest < 0)


def test_the_fixed_step_confirmation_follows_the_same_rule_and_says_when_it_disagrees():
    """The fixed-step replay's grid margin at the jump is 0 (before: −0.0117 beside "holds");
    a confirmation that disagrees with the search says so, and "holds" is never printed
    beside a margin < 0."""
    from sqp_robust.analysis.verify import margin_columns
    from sqp_robust.analysis.verify_report import WorstCase, _check_text, confirm
    from sqp_robust.analysis.worst_case import ScaledSet
    from sqp_robust.replays import IntegratorOptions, ReplayPlan

    problem, result = _jump_plan()
    plan = ReplayPlan.from_result(result, problem)
    sset = ScaledSet.of(problem)
    theta = sset.theta(np.zeros((1, sset.n)))[0]
    worst = WorstCase("flight", "foot_height", "foot_strike", 1.0, 0.0, theta,
                      np.zeros(sset.n), 0.231, False, 0)
    out = confirm(problem.compiled_model(), plan, sset, worst, margin_columns(plan),
                  IntegratorOptions(), 1e-4)
    assert out["fixed_step"]["failure"] is None and out["fixed_step"]["margin"] >= 0.0
    assert out["fixed_step"]["agrees"] and out["tighter"]["margin"] == 0.0
    text = _check_text({"fixed_step": {"method_short": "fixed-step RK4 replay",
                                       "failure": None, "margin": -0.007543,
                                       "agrees": False}})
    assert text == ("fixed-step RK4 replay: no failure counted, margin -0.007543 — "
                    "disagrees with the search")


# --- item 3: replays that fail numerically are counted ----------------------------------

def _nan_slip(tmp_path, threshold: float):
    """The SLIP whose stance dynamics are NaN for k < ``threshold`` (+1e-12·√(k − threshold)
    elsewhere: the same system to round-off)."""
    from pathlib import Path

    source = (Path(__file__).resolve().parents[2] / "models" / "slip_hopper.py").read_text()
    old = "ExplicitDynamics(sp.Matrix([zd, ground_force / m - g]))"
    assert old in source
    path = tmp_path / f"slip_nan{threshold:g}.py"
    path.write_text(source.replace(old, "ExplicitDynamics(sp.Matrix([zd, ground_force / m - g "
                                        f"+ sp.Float(1e-12) * sp.sqrt(k - {threshold})]))"))
    return path


def test_verify_counts_the_replays_that_fail_numerically(tmp_path):
    """Before: a model NaN for k < 95 (a quarter of the set) gave "no_violation_found —
    worst margin …" with no count (Monte Carlo: 51/300 numerical); now they are failures, as
    Monte Carlo counts them: falsified, the count and the first θ in the report and the line."""
    from cli_runner import run

    model = _nan_slip(tmp_path, 95)
    result, report = tmp_path / "r.json", tmp_path / "v.json"
    code, _, err = run(["solve", "slip_hopper", "--model-file", model, "--quiet", "--out",
                        result])
    assert code == 0, err
    code, _, err = run(["verify", result, "--model-file", model, "--budget", "200", "--quiet",
                        "--out", report])
    assert code == 0, err
    data = json.loads(report.read_text())
    numerical = data["numerical_failures"]
    assert data["verdict"] == "falsified" and numerical["count"] > 0
    assert numerical["theta"][1] < 95.0 and data["replays_to_failure"] <= \
        numerical["first_replay"]
    assert f"{numerical['count']} of {data['replays']} replays failed numerically" in err
    assert data["worst_margin"] is not None and data["worst_margin"] > 0


def test_a_search_whose_every_replay_failed_numerically_has_no_margin_and_is_falsified():
    """Before: "no_violation_found — worst margin −3.111e+12" (the margin of a NaN replay)."""
    from sqp_robust.analysis.verify_report import VerifyResult, WorstCase

    worst = [WorstCase("stance", "z", "body", 1.0, np.inf, np.zeros(2), np.zeros(2), np.nan,
                       False, 0),
             WorstCase("stance", "contact", "missed", 1.0, np.inf, np.zeros(2), np.zeros(2),
                       np.nan, False, 0)]

    class Stub:
        name, tube_json, formulation, cost = "p", {}, "robust", 1.0

    sset = type("S", (), {"to_json": lambda self: {"shape": "ellipsoid", "groups": [["m"]],
                                                   "uncertain": ["m"], "names": ["m", "k"]}})()
    options = type("O", (), {"to_json": lambda self: {}})()
    check = {"tighter": {"method_short": "10x tighter replay", "failure": "numerical",
                         "margin": None}}
    report = VerifyResult.build(Stub, Stub, sset, options, worst, 40, 1, {}, lambda w: check,
                                (0.0, 0.0), {"count": 40, "first_replay": 1, "theta": [1, 2],
                                           "s": [0, 0]})
    assert report.verdict == "falsified"
    line = report.summary()
    assert "every replay failed numerically (first at replay 1)" in line
    assert "no margin (no replay gave one)" in line and "e+12" not in line
    assert VerifyResult.from_json(json.loads(json.dumps(report.to_json()))).numerical == 40


# --- item 12: the worst informative margin, and its wording -----------------------------

def test_the_worst_margin_is_not_a_guard_at_its_own_switch(solved):
    """With flight.foot_height (the touchdown guard itself) checked, its margin is 0 at every
    touchdown by construction; before, verify reported it as the worst margin ("worst margin
    0 (flight.foot_height, 0 tube radii)"); now the worst informative one (stance.z, +2 mm),
    and the guard's column says ``informative: false``."""
    from sqp_robust.problem.schema import problem_from_dict

    data = sr.load_problem("slip_hopper").to_json()
    data["constraints"].append({"mode": "flight", "name": "foot_height", "robust": False,
                                "failure": "foot_strike"})
    problem = problem_from_dict(data)
    result = sr.solve(problem, "robust")
    report = sr.verify(result, budget=300)
    columns = {(w.mode, w.constraint): w for w in report.constraints}
    guard = columns[("flight", "foot_height")]
    assert abs(guard.margin) <= 1e-12 and not guard.informative
    assert report.worst.constraint == "z" and report.worst.margin > 1e-3
    assert report.to_json()["worst_constraint"]["constraint"] == "z"
    assert "worst margin 0.002" in report.summary()


def test_margins_are_written_without_a_negative_zero():
    from sqp_robust.analysis.verify_report import _text

    assert _text(-0.0) == "0" and _text(0.0) == "0" and _text(None) == "n/a"
    assert _text(-0.0075432) == "-0.007543"
