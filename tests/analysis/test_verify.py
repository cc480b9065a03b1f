"""The worst-case search over the uncertainty set (sqp_robust.analysis.verify)."""

import json
import math

import numpy as np
import pytest
import sympy as sp

import sqp_robust as sr
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.analysis.verify import verify
from sqp_robust.analysis.verify_report import VerifyResult
from sqp_robust.analysis.worst_case import ScaledSet, trust_region_minimiser
from sqp_robust.cli import main
from sqp_robust.common.io import dumps_json
from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.model import ExplicitDynamics, Mode, make_model
from sqp_robust.compiled.usermodel import compile_model
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.solver.nlp import evaluate_plan

NOMINAL, DELTA = (1.0, 2.0, 0.0), (0.1, 0.2, 0.05)
# closed forms over the unit ball in s = (p − p_n)/Δ:
LINEAR_MIN = 1.0 - math.sqrt(0.2 ** 2 + 0.3 ** 2 + 0.2 ** 2)     # 1 + (0.2, −0.3, 0.2)·s
QUADRATIC_MIN = 0.455      # 1 + 0.3 s₁ − 0.5 s₂² + 0.1 s₃²: s₂² = 1 − s₁², s₁ = −0.3, s₃ = 0
PLANTED_DEPTH = 0.002      # planted = quadratic − (0.455 + depth): fails only near its minimum


def _tiny_model():
    """ẋ = u (the plan holds u = 1, so x = t); constraints in p, with (x − ½)² so that the
    minimum over time is at t = ½, between monitor points."""
    x, u, t = sp.symbols("x u t")
    p1, p2, p3 = sp.symbols("p1 p2 p3")
    s1, s2, s3 = (p1 - NOMINAL[0]) / DELTA[0], (p2 - NOMINAL[1]) / DELTA[1], p3 / DELTA[2]
    half = sp.Rational(1, 2)
    quadratic = 1 + sp.Rational(3, 10) * s1 - s2 ** 2 / 2 + s3 ** 2 / 10 + (x - half) ** 2
    constraints = (("linear", 1 + sp.Rational(1, 5) * s1 - sp.Rational(3, 10) * s2
                    + sp.Rational(1, 5) * s3),
                   ("quadratic", quadratic),
                   ("planted", quadratic - sp.Rational(455, 1000) - sp.Rational(2, 1000)))
    return compile_model(make_model(
        "tiny_worst_case", states=[x], inputs=[u], parameters=[p1, p2, p3],
        nominal_parameters=NOMINAL, time=t,
        modes=[Mode("only", ExplicitDynamics(sp.Matrix([u])), constraints)], transitions=[]))


def _tiny_result(checked):
    model = _tiny_model()
    data = {"name": "tiny", "model": "tiny_worst_case", "x0": [0.0], "substeps": 4,
            "parameters": {"nominal": list(NOMINAL), "delta_max": list(DELTA)},
            "modes": [{"name": "only", "intervals": 4, "dt_bounds": [0.25, 0.25],
                       "initial_guess": {"u": [1.0], "dt": 0.25}}],
            "constraints": [{"mode": "only", "name": c, "robust": True, "failure": c}
                            for c in checked]}
    problem = problem_from_dict(data, model=model)
    return evaluate_plan(problem, "robust", np.array([1.0, 1.0, 1.0, 1.0, 0.25]))


@pytest.fixture(scope="module")
def closed_form():
    return verify(None, _tiny_result(["linear", "quadratic"]), budget=1500)


def test_the_worst_case_of_a_linear_and_a_quadratic_constraint_is_found_to_1e_6(closed_form):
    r = closed_form
    assert r.verdict == "no_violation_found"
    linear, quadratic, contact = r.constraints
    assert (linear.constraint, quadratic.constraint, contact.constraint) == \
        ("linear", "quadratic", "contact")
    assert abs(linear.margin - LINEAR_MIN) < 1e-6
    assert abs(quadratic.margin - QUADRATIC_MIN) < 1e-6
    # at the closed-form minimisers, and at the time of the minimum (t = ½)
    g = np.array([0.2, -0.3, 0.2])
    assert np.linalg.norm(linear.s + g / np.linalg.norm(g)) < 1e-3
    assert abs(quadratic.s[0] + 0.3) < 1e-3 and abs(abs(quadratic.s[1]) - math.sqrt(0.91)) < 1e-3
    assert abs(quadratic.time - 0.5) < 1e-6
    # the worst in tube radii (ρ_max 0.412 and 0.3): linear 1.43, quadratic 1.52 (its
    # first-order start, s = −e₁, was 0.245 above its minimum)
    assert abs(linear.scale - math.sqrt(0.17)) < 1e-9 and abs(quadratic.scale - 0.3) < 1e-9
    assert r.worst is linear and r.worst_margin == linear.margin
    np.testing.assert_allclose(r.theta_worst, np.array(NOMINAL) + np.array(DELTA) * linear.s)
    evidence = r.search
    assert evidence["converged"] >= 2 and evidence["ended_at_best"] >= 1
    best = evidence["local_searches"][evidence["best_search"]]
    assert best["converged"] and best["projected_gradient_norm"] < 1e-3
    assert r.replays <= 1500
    tight = r.confirmation["tighter"]
    assert abs(tight["difference"]) < 1e-9 and r.confirmation["fixed_step"]["failure"] is None


def test_a_planted_failure_that_uniform_sampling_misses_is_found():
    """planted < 0 only within ≈ 0.002 of the sphere near s = (−0.3, ±0.954, 0): a
    fraction 6.2e-6 of the ball (2·10⁷ uniform samples), which 1000 uniform samples miss
    with probability 0.994 (they do, here); the search finds it, inside the set, and the
    fixed-step replay fails there too."""
    result = _tiny_result(["planted"])
    P = sample_parameters(NOMINAL, DELTA, 1000, "ellipsoid", 0)
    s = (P - np.array(NOMINAL)) / np.array(DELTA)
    sampled = 1 + 0.3 * s[:, 0] - 0.5 * s[:, 1] ** 2 + 0.1 * s[:, 2] ** 2 - 0.457
    assert sampled.min() > 0                                  # uniform sampling: 0 / 1000
    mc = sr.monte_carlo(result.problem, result, samples=1000, seed=0, progress=False,
                        self_check=False)
    assert mc.failed == 0
    r = verify(result.problem, result, budget=1000)
    assert r.verdict == "falsified"
    planted = r.constraints[0]
    assert planted.failed and abs(planted.margin + PLANTED_DEPTH) < 1e-6
    assert np.linalg.norm(planted.s) <= 1.0 + 1e-12
    assert r.replays_to_failure is not None and r.replays_to_failure <= r.replays <= 1000
    fixed = r.confirmation["fixed_step"]
    assert fixed["failure"] == "planted" and fixed["agrees"]
    assert abs(fixed["margin"] + PLANTED_DEPTH) < 1e-6


def test_the_report_round_trips_through_strict_json(closed_form):
    text = dumps_json(closed_form.to_json())
    data = json.loads(text)
    assert data["kind"] == "verify" and data["schema_version"] == SCHEMA_VERSION
    again = VerifyResult.from_json(data)
    assert dumps_json(again.to_json()) == text
    assert again.worst_margin == closed_form.worst_margin
    with pytest.raises(ValueError, match="schema_version"):
        VerifyResult.from_json({**data, "schema_version": "9.9"})
    with pytest.raises(ValueError, match="kind"):
        VerifyResult.from_json({**data, "kind": "montecarlo"})


def test_the_trust_region_minimiser_is_no_worse_than_any_point_of_the_ball():
    rng = np.random.default_rng(3)
    m, n = 60, 4
    g = rng.normal(size=(m, n))
    A = rng.normal(size=(m, n, n))
    H = A + np.swapaxes(A, 1, 2)
    H[:20] = A[:20] @ np.swapaxes(A[:20], 1, 2) + 0.1 * np.eye(n)     # convex …
    g[:10] *= 0.01                                                   # … with interior minima
    lam, Q = np.linalg.eigh(H[40:50])                                # the hard case
    g[40:50] -= np.einsum("mi,mi->m", g[40:50], Q[:, :, 0])[:, None] * Q[:, :, 0]
    s = trust_region_minimiser(g, H)
    def model(S):
        return np.einsum("mi,mi->m", g, S) + 0.5 * np.einsum("mi,mij,mj->m", S, H, S)

    assert np.all(np.linalg.norm(s, axis=1) <= 1 + 1e-9)
    assert np.all(np.linalg.norm(s[:10], axis=1) < 1)                # interior
    for _ in range(20):
        d = rng.normal(size=(m, n))
        d *= rng.uniform(size=(m, 1)) ** (1 / n) / np.linalg.norm(d, axis=1, keepdims=True)
        assert np.all(model(s) <= model(d) + 1e-10)


def test_the_scaled_set_projects_fills_and_frames():
    problem = sr.load_problem("planar_quadruped")
    ball = ScaledSet.of(problem)
    S = ball.space_filling(64, 0)
    assert S.shape == (64, 4) and np.all(np.linalg.norm(S, axis=1) <= 1)
    assert np.all(np.linalg.norm(ball.project(3 * S), axis=1) <= 1 + 1e-12)
    s = ball.project(np.array([[0.3, -2.0, 0.5, 1.0]]))[0]
    B = ball.frame(s)
    np.testing.assert_allclose(B.T @ B, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(abs(B[:, 0] @ s), 1.0, atol=1e-12)    # the radial direction
    np.testing.assert_allclose(ball.theta(np.zeros((1, 4)))[0], problem.p_nominal)
    box = ScaledSet.of(problem_from_dict({**problem.to_json(), "tube": "box"}))
    assert np.all(np.abs(box.space_filling(32, 1)) <= 1)
    np.testing.assert_array_equal(box.worst_direction([[1.0, -2.0, 0.0, 3.0]]),
                                  [[-1.0, 1.0, 0.0, -1.0]])


# ---------------------------------------------------------------------------------------
# the command

@pytest.fixture(scope="module")
def slip_plans(tmp_path_factory):
    root = tmp_path_factory.mktemp("verify")
    paths = {}
    for formulation in ("nominal", "robust"):
        path = root / f"slip_{formulation}.json"
        path.write_text(dumps_json(sr.solve(sr.load_problem("slip_hopper"),
                                            formulation).to_json()))
        paths[formulation] = path
    return paths


@pytest.mark.parametrize("formulation, verdict", [("nominal", "falsified"),
                                                  ("robust", "no_violation_found")])
def test_the_command_exits_0_for_either_verdict(slip_plans, tmp_path, capsys, formulation,
                                                verdict):
    out = tmp_path / "verify.json"
    code = main(["verify", str(slip_plans[formulation]), "--budget", "300", "--quiet",
                 "--out", str(out)])
    assert code == 0
    report = json.loads(out.read_text())
    assert report["verdict"] == verdict and report["replays"] <= 300
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"slip_hopper: {verdict}")


@pytest.mark.parametrize("args, message", [
    (["--budget", "0"], "--budget must be at least 1"),
    (["--rtol", "-1"], "--rtol must be positive"),
    (["--workers", "0"], "--workers must be a positive integer"),
])
def test_the_command_rejects_bad_input_in_one_line(slip_plans, tmp_path, capsys, args,
                                                   message):
    out = tmp_path / "kept.json"
    out.write_text("{}")
    assert main(["verify", str(slip_plans["nominal"]), "--out", str(out)] + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]
    assert out.read_text() == "{}"                         # the existing output untouched


def test_the_command_names_a_file_that_is_not_a_result(tmp_path, capsys):
    problem = tmp_path / "problem.json"
    problem.write_text(dumps_json(sr.load_problem("slip_hopper").to_json()))
    assert main(["verify", str(problem)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a problem file" in err[0]


@pytest.mark.parametrize("extra", [{"tube": "box"},
                                   {"initial_state_uncertainty": {"delta_max": [0.01, 0.05]}}])
def test_the_search_covers_a_box_set_and_an_initial_state_set(extra):
    """A box tube's set is the box (its worst z at a corner); with an x₀ set θ = (p, x₀) and
    both balls are searched (the worst case on both spheres)."""
    base = sr.load_problem("slip_hopper").first_order().to_json()
    problem = problem_from_dict({**base, **extra})
    r = verify(problem, sr.solve(problem, "robust"), budget=300)
    z = r.constraints[0]
    assert z.constraint == "z" and r.replays <= 300
    if "tube" in extra:
        assert r.uncertainty_set["shape"] == "box"
        np.testing.assert_allclose(np.abs(z.s), 1.0)          # a corner of the box
    else:
        assert r.uncertainty_set["groups"] == [["m", "k"], ["x0_z", "x0_zdot"]]
        assert z.theta.size == 4 and not np.allclose(z.theta[2:], problem.x0)
        norms = [np.linalg.norm(z.s[:2]), np.linalg.norm(z.s[2:])]
        assert max(norms) <= 1 + 1e-12 and min(norms) > 0.99


def test_verify_takes_the_problem_first_and_the_0_2_order_warns(closed_form):
    """verify(problem, result) as monte_carlo(problem, result); verify(result) of 0.2 warns
    and gives the same report."""
    result = _tiny_result(["linear", "quadratic"])
    with pytest.warns(DeprecationWarning, match=r"verify\(result, problem\) is deprecated"):
        old = verify(result, budget=1500)
    assert old.to_json()["theta_worst"] == closed_form.to_json()["theta_worst"]
    assert old.verdict == closed_form.verdict and old.replays == closed_form.replays
    with pytest.raises(TypeError, match="the result"):
        verify(result.problem)


def test_a_sample_that_never_reaches_its_last_contact_falsifies():
    """The contact margin of a replay that never makes its planned switches is −inf: the
    worst case of the contact column is that sample, failed — not "no margin" (+inf, which
    only a numerical failure means).  Found on examples/clutched_leg_hopper: Monte Carlo
    failed half the samples (missed_touchdown) and verify said no_violation_found."""
    from sqp_robust.analysis.verify import worst_cases

    class Archive:                   # what worst_cases reads of the search's archive
        class sset:
            @staticmethod
            def theta(s):
                return np.atleast_2d(s)

        def stacked(self):
            S = np.array([[0.1, 0.0], [0.9, 0.2]])
            margins = np.array([[0.5, 0.3], [0.4, -np.inf]])
            times = np.array([[0.1, 0.5], [0.2, np.nan]])
            labels = np.array([None, "missed_touchdown"], dtype=object)
            switches = np.array([[0.3], [np.nan]])
            return S, margins, times, labels, switches

        def normalised(self, margins, labels):
            return margins / np.array([1.0, 1.0])

    columns = [("stance", "F", "liftoff"), ("flight", "contact", "missed_touchdown")]
    worst = worst_cases(Archive(), columns, np.array([1.0, 1.0]), [[0], []])
    contact = worst[1]
    assert contact.failed and contact.margin == -np.inf and contact.replay == 1
    assert not worst[0].failed
