"""The Ipopt benchmark (benchmarks/compare_ipopt.py) builds the paper's formulation correctly.

Needs the optional ``bench`` extra (CasADi); skipped without it, so ``make test`` does not.
"""

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from sqp_robust.solver.api import solve  # noqa: E402
from sqp_robust.model.compiled import load_model  # noqa: E402
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.problem.layout import initial_guess
from sqp_robust.problem.loading import load_problem

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "compare_ipopt.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("compare_ipopt", _PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module      # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def _casadi_model(bench, name):
    return bench.CasadiModel(importlib.import_module(f"sqp_robust.models.{name}").build_model())


@pytest.mark.parametrize("name", ["slip_hopper", "planar_quadruped"])
def test_casadi_model_matches_generated_code(bench, name):
    """f, constraints (with λ of the KKT solve), guards and resets agree with the NumPy model."""
    cm, model = _casadi_model(bench, name), load_model(name)
    rng = np.random.default_rng(3)
    for trial in range(3):
        x = 0.3 * rng.standard_normal(model.n_x)
        if name == "planar_quadruped":
            x[:7] += np.array([0, 0.25, 0, -2.36, -0.79, -2.36, -0.79])
        u = rng.standard_normal(model.n_u)
        p = model.nominal_parameters * (1 + 0.1 * rng.standard_normal(model.n_p))
        y = model.stack(x, u, p, 0.1)
        for mode in model.modes:
            f = np.asarray(cm.f[mode.name](x, u, p, 0.1)).ravel()
            np.testing.assert_allclose(f, mode.dynamics(y, 0)[0].value, rtol=1e-9, atol=1e-9)
            c = np.asarray(cm.c[mode.name](x, u, p, 0.1)).ravel()
            np.testing.assert_allclose(c, mode.constraints(y, 0).value, rtol=1e-9, atol=1e-9)
        for tr in model.transitions:
            key = (tr.source, tr.target)
            assert float(cm.guard[key](x, u, p, 0.1)) == pytest.approx(
                float(tr.guard(y).value), abs=1e-12)
            np.testing.assert_allclose(np.asarray(cm.reset[key](x, u, p, 0.1)).ravel(),
                                       tr.reset(y).value, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["slip_hopper", "planar_quadruped"])
@pytest.mark.parametrize("mode", ["nominal", "robust"])
def test_paper_nlp_is_our_discretisation(bench, name, mode):
    """At the initial guess (x, Π simulated), the multiple-shooting defects vanish and the cost
    and every path-constraint row equal our single-shooting evaluator's (robust: up to ε)."""
    problem = load_problem(name).first_order()
    nlp = bench.PaperNLP(problem, _casadi_model(bench, problem.model), mode == "robust",
                         structure="leaf")
    z0 = initial_guess(problem)
    w0 = nlp.pack(z0)
    np.testing.assert_allclose(nlp.decision(w0), z0)
    g = np.asarray(nlp._violation(w0)).ravel()
    ev = PlanningNLP(problem, mode).evaluate(z0)
    eq = nlp.lbg == nlp.ubg
    # the only non-zero equality rows are the guards, which the guess does not satisfy exactly
    residual = np.sort(np.abs(g[eq]))
    n_guards = len(problem.modes) - 1
    assert residual[:-n_guards].max() < 1e-9
    np.testing.assert_allclose(residual[-n_guards:], np.sort(np.abs(ev.guards)), rtol=1e-6,
                               atol=1e-12)
    tol = 1e-9 if mode == "nominal" else 1.01 * bench.RHO_EPS
    np.testing.assert_allclose(np.sort(g[~eq]), np.sort(ev.tightened), atol=tol, rtol=0)
    cost = float(ca.Function("J", [nlp.w], [nlp.cost])(w0))
    assert cost == pytest.approx(ev.cost, rel=1e-12)


def test_slip_ipopt_reaches_our_plans(bench):
    """Both formulations land on the same SLIP plans (cost within 0.1 %)."""
    problem = load_problem("slip_hopper").first_order()    # the paper's formulation
    cm = _casadi_model(bench, "slip_hopper")
    nominal = bench.PaperNLP(problem, cm, False, structure="nlp")
    robust = bench.PaperNLP(problem, cm, True, structure="nlp")
    base = nominal.solve(nominal.pack(initial_guess(problem)))
    rob = robust.solve(base.w, base.lam_g, base.lam_x)
    assert base.success and rob.success
    ours_nominal = solve(problem, "nominal")
    ours_robust = solve(problem, "robust")
    assert base.cost == pytest.approx(ours_nominal.cost, rel=1e-3)
    assert rob.cost == pytest.approx(ours_robust.cost, rel=1e-3)
    _, violation, result = bench.common_evaluation(problem, "robust", rob.z)
    assert violation <= 2 * bench.RHO_EPS
    assert result["constraints"] and result["robust"]


def test_profile_adds_up_to_the_solve_time(bench):
    """The per-phase profile comes from the solver's own timings and accounts for its time."""
    profile = bench.profile_ours(load_problem("slip_hopper").first_order(), "robust")
    assert profile["status"] == "solved"
    parts = profile["total_s"]
    assert parts["simulation"] > 0 and parts["qp"] > 0 and parts["tubes"] > 0
    assert sum(parts.values()) == pytest.approx(profile["solve_time_s"], rel=0.05)
    assert parts["other"] < 0.5 * profile["solve_time_s"]
