"""The SQP subproblem (sqp_robust.solver.qp): the DAQP plain-QP path against the OSQP elastic QP.

DAQP solves the QP without slacks and hands it back only when its multipliers certify that it
is the elastic step; otherwise the elastic QP goes to OSQP.  Both backends must give the same
step, slacks and multipliers on consistent, inconsistent and penalty-limited subproblems.
"""

import numpy as np
import pytest

from sqp_robust import solve
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.qp import ElasticQP
from sqp_robust.solver.qp_steps import hinted, still_optimal


def _random_qp(rng, n=12, n_eq=2, n_in=20):
    """A strictly convex QP whose linearisation is consistent (d = 0 satisfies the rows
    c_in + A_in d ≥ 0 strictly; two equality rows in twelve variables)."""
    G = rng.standard_normal((n, n))
    H = G @ G.T + 0.1 * np.eye(n)
    eq_mask = rng.random((n_eq, n)) < 0.6
    in_mask = rng.random((n_in, n)) < 0.6
    A_eq = np.where(eq_mask, rng.standard_normal((n_eq, n)), 0.0)
    A_in = np.where(in_mask, rng.standard_normal((n_in, n)), 0.0)
    return dict(H=H, g=rng.standard_normal(n), c_eq=0.1 * rng.standard_normal(n_eq), A_eq=A_eq,
                c_in=rng.random(n_in) + 0.05, A_in=A_in, lb=-np.full(n, 2.0),
                ub=np.full(n, 2.0)), eq_mask, in_mask


def _solve(backend, data, eq_mask, in_mask, penalty):
    qp = ElasticQP(data["H"].shape[0], eq_mask, in_mask, backend, eps=1e-7,
                   eps_fallback=1e-9, max_iter=200_000)
    return qp, qp.solve(penalty=penalty, **data)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("penalty", [1e4, 0.05])
def test_daqp_step_is_the_elastic_step(seed, penalty):
    """Same step, slacks and multipliers as the OSQP elastic QP (the large penalty: slacks zero
    when consistent; the small one: slacks forced by ν below the multipliers)."""
    data, eq_mask, in_mask = _random_qp(np.random.default_rng(seed))
    _, ref = _solve("osqp", data, eq_mask, in_mask, penalty)
    qp, sol = _solve("daqp", data, eq_mask, in_mask, penalty)
    assert ref.status == "solved" and sol.ok
    assert np.allclose(sol.step, ref.step, atol=1e-6)
    assert np.allclose(sol.slack_eq, ref.slack_eq, atol=1e-6)
    assert np.allclose(sol.slack_in, ref.slack_in, atol=1e-6)
    assert np.allclose(sol.dual_in, ref.dual_in, atol=1e-5 * (1 + penalty))
    assert np.allclose(sol.dual_eq, ref.dual_eq, atol=1e-5 * (1 + penalty))
    elastic = ref.slack_eq.sum() + ref.slack_in.sum() > 1e-7
    assert qp.elastic_solves == int(elastic)     # the plain path is used exactly when it is valid


def test_daqp_multipliers_satisfy_the_kkt_conditions():
    data, eq_mask, in_mask = _random_qp(np.random.default_rng(11))
    qp, sol = _solve("daqp", data, eq_mask, in_mask, 1e6)
    assert qp.elastic_solves == 0
    d = sol.step
    free = (d > data["lb"] + 1e-9) & (d < data["ub"] - 1e-9)
    # H d + g − A_eqᵀ μ_eq − A_inᵀ μ_in = 0 on the variables off their bounds
    stationarity = (data["H"] @ d + data["g"] - data["A_eq"].T @ sol.dual_eq
                    - data["A_in"].T @ sol.dual_in)
    assert np.abs(stationarity[free]).max() < 1e-9
    c_in = data["c_in"] + data["A_in"] @ d
    assert c_in.min() > -1e-9 and np.abs(sol.dual_in * c_in).max() < 1e-9
    assert np.abs(data["c_eq"] + data["A_eq"] @ d).max() < 1e-9


def test_inconsistent_linearisation_goes_elastic():
    """x₀ = 1 and x₀ = −1 cannot both hold: DAQP reports infeasible, the elastic QP answers."""
    n = 3
    data = dict(H=np.eye(n), g=np.zeros(n), c_eq=np.array([-1.0, 1.0]),
                A_eq=np.array([[1.0, 0, 0], [1.0, 0, 0]]), c_in=np.zeros(1),
                A_in=np.array([[0, 1.0, 0]]), lb=-np.full(n, 5.0), ub=np.full(n, 5.0))
    eq_mask, in_mask = data["A_eq"] != 0, data["A_in"] != 0
    qp, sol = _solve("daqp", data, eq_mask, in_mask, 10.0)
    assert qp.elastic_solves == 1 and sol.ok
    assert sol.slack_eq.sum() == pytest.approx(2.0, abs=1e-5)


def test_auto_picks_dense_for_small_and_sparse_for_large_steps():
    from sqp_robust.solver.qp import DENSE_QP_MAX_VARIABLES
    small = ElasticQP(4, np.ones((1, 4), bool), np.ones((2, 4), bool), "auto")
    n = DENSE_QP_MAX_VARIABLES + 1
    large = ElasticQP(n, np.ones((1, n), bool), np.ones((2, n), bool), "auto")
    assert (small.solver, large.solver) == ("daqp", "osqp")
    assert small.exact and not large.exact


@pytest.mark.parametrize("formulation", ["nominal", "robust"])
def test_slip_plans_agree_across_backends(formulation):
    problem = load_problem("slip_hopper").first_order()
    dense = solve(problem, formulation)
    sparse = solve(problem.with_solver(qp_solver="osqp"), formulation)
    assert dense.status == sparse.status == "solved"
    assert abs(dense.cost - sparse.cost) <= 1e-8 * abs(sparse.cost)


@pytest.mark.parametrize("seed", range(4))
def test_an_inexact_admm_elastic_step_is_replaced_by_daqps_exact_one(seed):
    """Where DAQP declines the plain QP (ν below a multiplier) and ADMM stops at its
    iteration limit ("inaccurate"), DAQP solves the elastic QP itself: the same step,
    slacks and multipliers as OSQP run to a tight tolerance, reported exact."""
    data, eq_mask, in_mask = _random_qp(np.random.default_rng(seed))
    penalty = 0.05
    _, ref = _solve("osqp", data, eq_mask, in_mask, penalty)
    crude = ElasticQP(data["H"].shape[0], eq_mask, in_mask, "osqp", eps=1e-7,
                      eps_fallback=1e-9, max_iter=5)
    assert crude.solve(penalty=penalty, **data).status == "inaccurate"
    qp = ElasticQP(data["H"].shape[0], eq_mask, in_mask, "daqp", eps=1e-7,
                   eps_fallback=1e-9, max_iter=5)
    sol = qp.solve(penalty=penalty, **data)
    assert qp.elastic_solves == 1 and ref.status == "solved"
    assert sol.status == "solved" and sol.exact and qp.take_solves() == ("daqp:solved",)
    assert np.allclose(sol.step, ref.step, atol=1e-6)
    assert np.allclose(sol.slack_eq, ref.slack_eq, atol=1e-6)
    assert np.allclose(sol.slack_in, ref.slack_in, atol=1e-6)
    assert np.allclose(sol.dual_in, ref.dual_in, atol=1e-5)
    assert np.allclose(sol.dual_eq, ref.dual_eq, atol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_an_inexact_admm_step_too_large_for_dense_daqp_is_made_exact(seed, monkeypatch):
    """wheel_box_corner's first iteration (issue 33, item 5): too many rows violated at d₀
    for DAQP's working set, too many variables for DAQP over every slack, and ADMM stops
    "inaccurate" — then the working set starts from the rows the ADMM iterate violates: the
    step, slacks and multipliers of the elastic QP with one slack per row (DAQP, to 1e-9),
    reported exact (before: OSQP's inexact iterate, "osqp:inaccurate")."""
    import sqp_robust.solver.qp as qp_module
    rng = np.random.default_rng(300 + seed)
    data, eq_mask, in_mask = _random_qp(rng, n=12, n_eq=2, n_in=60)
    violated = rng.random(60) < 0.5
    data["c_in"] = np.where(violated, -rng.random(60) - 0.1, data["c_in"])
    args = [data[k] for k in ("H", "g", "c_eq", "A_eq", "c_in", "A_in", "lb", "ub")]
    penalty = 1.0
    full = ElasticQP(12, eq_mask, in_mask, "daqp")._solve_daqp_elastic(*args, penalty)
    assert full is not None and full.slack_in.sum() > 0.1
    monkeypatch.setattr(qp_module, "WORKING_SET_MAX_VARIABLES", 12 + 2 + int(violated.sum()) - 1)
    monkeypatch.setattr(qp_module, "DENSE_ELASTIC_MAX_VARIABLES", 12 + 2 + 60 - 1)
    crude = ElasticQP(12, eq_mask, in_mask, "osqp", eps=1e-3, eps_fallback=1e-3, max_iter=60)
    assert crude.solve(penalty=penalty, **data).status == "inaccurate"
    qp = ElasticQP(12, eq_mask, in_mask, "daqp", eps=1e-3, eps_fallback=1e-3, max_iter=60)
    sol = qp.solve(penalty=penalty, **data)
    assert qp.take_solves() == ("daqp:solved",) and sol.exact and sol.status == "solved"
    assert np.allclose(sol.step, full.step, atol=1e-9)
    assert np.allclose(sol.slack_in, full.slack_in, atol=1e-9)
    assert np.allclose(sol.slack_eq, full.slack_eq, atol=1e-9)
    assert np.allclose(sol.dual_in, full.dual_in, atol=1e-8 * (1 + penalty))


@pytest.mark.parametrize("backend", ["osqp", "daqp"])
def test_crossed_bounds_are_refused_not_solved_with_the_previous_qp(backend):
    # OSQP's update keeps its previous data when lower > upper (one line on stderr), and its
    # solve then returns the previous QP's solution as "solved"
    data, eq_mask, in_mask = _random_qp(np.random.default_rng(3))
    qp, first = _solve(backend, data, eq_mask, in_mask, 1e4)
    assert first.ok
    crossed = dict(data, lb=data["lb"].copy())
    crossed["lb"][0] = data["ub"][0] + 1e-6
    sol = qp.solve(penalty=1e4, **crossed)
    assert not sol.ok and sol.status == "invalid_bounds"


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("penalty", [1e3, 0.05])
def test_the_working_set_elastic_step_is_the_full_elastic_step(seed, penalty):
    """An inconsistent linearisation (a quarter of the rows violated at d = 0, the bounds
    excluding d = 0 by 1e-16 as a rounded iterate does): the elastic QP with slacks on the
    working set alone (the violated rows, then those whose multiplier exceeds ν) is the
    elastic QP with one slack per row — solved independently by DAQP over all slacks and
    (where it converges) by OSQP to 1e-9 — and is what the DAQP backend returns, exact, without OSQP."""
    rng = np.random.default_rng(100 + seed)
    data, eq_mask, in_mask = _random_qp(rng, n=12, n_eq=2, n_in=40)
    violated = rng.random(40) < 0.25
    data["c_in"] = np.where(violated, -rng.random(40) - 0.1, data["c_in"])
    data["lb"][:2] = 1e-16
    qp = ElasticQP(12, eq_mask, in_mask, "daqp", eps=1e-7, eps_fallback=1e-9, max_iter=200_000)
    args = [data[k] for k in ("H", "g", "c_eq", "A_eq", "c_in", "A_in", "lb", "ub")]
    full = qp._solve_daqp_elastic(*args, penalty)
    _, ref = _solve("osqp", data, eq_mask, in_mask, penalty)
    sol = qp.solve(penalty=penalty, **data)
    assert qp.elastic_solves == 1 and qp.take_solves() == ("daqp:solved",) and sol.exact
    assert full is not None
    # OSQP polishes some of these only to "inaccurate" (ν = 1e3): compared where it solves
    for other, tol in ((full, 1e-9),) + (((ref, 1e-6),) if ref.status == "solved" else ()):
        assert np.allclose(sol.step, other.step, atol=tol)
        assert np.allclose(sol.slack_in, other.slack_in, atol=tol)
        assert np.allclose(sol.slack_eq, other.slack_eq, atol=tol)
        assert np.allclose(sol.dual_in, other.dual_in, atol=10 * tol * (1 + penalty))
    assert sol.slack_in.sum() > 0.1


def test_working_set_rows_join_where_their_multiplier_exceeds_the_penalty():
    """A consistent QP (d = 0 feasible: the set starts empty) with ν below some multipliers:
    those rows join the set and get slacks, as in the full elastic QP."""
    data, eq_mask, in_mask = _random_qp(np.random.default_rng(3))
    qp = ElasticQP(12, eq_mask, in_mask, "daqp")
    args = [data[k] for k in ("H", "g", "c_eq", "A_eq", "c_in", "A_in", "lb", "ub")]
    full = qp._solve_daqp_elastic(*args, 0.05)
    working = qp._solve_daqp_working_set(*args, 0.05)
    assert full.slack_in.sum() + full.slack_eq.sum() > 1e-3
    assert np.allclose(working.step, full.step, atol=1e-9)
    assert np.allclose(working.slack_in, full.slack_in, atol=1e-9)


def _inconsistent_qp(rng):
    """A quarter of 40 rows violated at d = 0 (12 variables, 2 guards): the QP data, its masks,
    a DAQP ElasticQP and the positional arguments of its solves."""
    data, eq_mask, in_mask = _random_qp(rng, n=12, n_eq=2, n_in=40)
    violated = rng.random(40) < 0.25
    data["c_in"] = np.where(violated, -rng.random(40) - 0.1, data["c_in"])
    qp = ElasticQP(12, eq_mask, in_mask, "daqp")
    args = [data[k] for k in ("H", "g", "c_eq", "A_eq", "c_in", "A_in", "lb", "ub")]
    return data, eq_mask, in_mask, qp, args


@pytest.mark.parametrize("seed", range(4))
def test_a_working_set_started_from_a_hint_gives_the_same_elastic_step(seed):
    """The DAQP working set started from an earlier solve's set (a higher penalty, refined
    rows: solver/qp.py ``hinted``) or from rows that need no slack: the same elastic step as
    the cold start and as the elastic QP with one slack per row, in no more DAQP solves."""
    rng = np.random.default_rng(200 + seed)
    data, eq_mask, in_mask, qp, args = _inconsistent_qp(rng)
    calls = []
    original = qp._solve_daqp_elastic
    qp._solve_daqp_elastic = lambda *a, **k: calls.append(1) or original(*a, **k)
    for penalty in (1e3, 0.05):
        full = original(*args, penalty)
        calls.clear()
        cold = qp._solve_daqp_working_set(*args, penalty)
        cold_calls = len(calls)
        calls.clear()
        warm = qp._solve_daqp_working_set(*args, penalty, cold.working_set)
        assert len(calls) == 1 <= cold_calls            # the set is complete at once
        extra = cold.working_set | (rng.random(40) < 0.3)     # rows with zero slacks too
        padded = qp._solve_daqp_working_set(*args, penalty, extra)
        for other in (cold, padded, full):
            assert np.allclose(warm.step, other.step, atol=1e-9)
            assert np.allclose(warm.slack_in, other.slack_in, atol=1e-9)
            assert np.allclose(warm.slack_eq, other.slack_eq, atol=1e-9)
        assert warm.working_set.shape == (40,) and warm.working_set.any()
    # the iteration's solve(ν) carries the set from one penalty to the next
    seen, plain_solve = [], qp.solve
    qp.solve = lambda *a: seen.append(a[-1]) or plain_solve(*a)
    solve = hinted(qp, None, *args)
    first = solve(0.05)
    solve(0.5)
    assert seen[0] is None and seen[1] is first.working_set is not None


@pytest.mark.parametrize("seed", range(3))
def test_a_refined_qp_that_differs_in_inactive_rows_reuses_the_earlier_solution(seed):
    """The refined QP step of an iteration (qp_steps.hinted with the earlier step's solution
    as hint): rows whose Jacobian changed but that are strictly inactive with zero slack and
    multiplier at the earlier solution — that solution is the new QP's (the same step as a
    fresh DAQP solve of the changed QP to 1e-9), returned without solving; a changed row
    that was active makes it solve again."""
    rng = np.random.default_rng(400 + seed)
    data, eq_mask, in_mask, qp, args = _inconsistent_qp(rng)
    first = hinted(qp, None, *args)(1.0)
    r = data["c_in"] + data["A_in"] @ first.step
    inactive = (r > 1e-3) & (first.dual_in == 0.0) & (first.slack_in == 0.0)
    active = first.dual_in > 1e-6
    assert inactive.sum() >= 3 and active.any()
    for rows, reused in ((inactive, True), (active, False)):
        A_in = data["A_in"].copy()
        k = np.flatnonzero(rows)[:3]
        A_in[k] *= 1.0 + 1e-4 * rng.standard_normal(A_in[k].shape)   # a refined row
        assert (still_optimal(first.earlier, 1.0, tuple(args[:5] + [A_in] + args[6:]))
                is not None) == reused
        calls = []
        original = qp.solve
        qp.solve = lambda *a: calls.append(1) or original(*a)
        got = hinted(qp, first, *args[:5], A_in, *args[6:])(1.0)
        qp.solve = original
        fresh = ElasticQP(12, eq_mask, in_mask, "daqp").solve(*args[:5], A_in, *args[6:], 1.0)
        assert len(calls) == (0 if reused else 1)
        assert (got.step is first.step) == reused
        assert np.allclose(got.step, fresh.step, atol=1e-9)
        assert np.allclose(got.slack_in, fresh.slack_in, atol=1e-9)
    assert hinted(qp, first, *args)(10.0).step is not first.step    # another penalty: solved
