"""The multi-secant correction (``solver.hessian: "multi_secant"``, issue 33): its
correction against finite differences of the Lagrangian's gradient, its reduction to the
rank-one secant, its safeguards."""

import dataclasses

import numpy as np
import pytest

from sqp_robust.problem import load_problem
from sqp_robust.solver.curvature import Curvature, MultiSecant, curvature_for
from sqp_robust.solver.records import Scaling
from sqp_robust.solver.sqp import SQPSolver
from tests.solver.test_screening import _lagrangian_gradient


class _UnitCost:
    cost = 1.0


def _filled(pairs):
    secant = MultiSecant()
    secant.pairs = [(np.asarray(s, float), np.asarray(y, float), 1.0) for s, y in pairs]
    return secant


def first_order_slip_step(perturbation=0.0, seed=1):
    """(solver, plan, z, values, scaling, step): the first-order SLIP's plan, a point z near
    it (a normal perturbation of this size, scaled by the variables), its linearisation
    and its QP step (penalty 1e3)."""
    problem = load_problem("slip_hopper").first_order()
    solver = SQPSolver(problem, "robust")
    plan = solver.solve()
    state = solver.begin()
    first = solver.linearise(solver.starting_point(), state)
    scaling = Scaling.at(first, solver.lower, solver.upper)
    noise = np.random.default_rng(seed).normal(0, perturbation, plan.z.size) if perturbation else 0
    z = np.clip(plan.z + noise * scaling.variables, solver.lower, solver.upper)
    values = solver.linearise(z, state)
    scaling = scaling.with_cost(values)
    return solver, plan, z, values, scaling, solver.direction(state, values, scaling, 1e3)


def test_the_correction_is_the_lagrangians_missing_curvature_on_the_steps_span():
    """Two short steps from the first-order SLIP's plan along random directions u, w: the
    correction's bilinear form on their span equals that of ∇²L − H_GN (∇²L by central
    differences of the Lagrangian's gradient, exact Jacobians, the QP's multipliers) —
    uᵀEu, wᵀEw and the symmetrised uᵀEw."""
    solver, plan, _, values, scaling, step = first_order_slip_step()
    lam_eq, lam_in = step.qp.dual_eq, step.qp.dual_in
    assert lam_in.max() > 0
    rng = np.random.default_rng(0)
    at_bound = np.isclose(plan.z, solver.lower) | np.isclose(plan.z, solver.upper)
    directions = []
    for _ in range(2):
        u = rng.normal(size=plan.z.size)
        u[at_bound] = 0.0
        directions.append(u / np.linalg.norm(u))
    v, h = scaling.variables, 1e-5
    jr = values.residual_z * v
    gauss_newton = 2.0 * jr.T @ jr / scaling.cost
    hessian_times = []
    for u in directions:
        g_plus = _lagrangian_gradient(solver.nlp, plan.z + h * u * v, scaling, lam_eq, lam_in)
        g_minus = _lagrangian_gradient(solver.nlp, plan.z - h * u * v, scaling, lam_eq, lam_in)
        hessian_times.append((g_plus - g_minus) / (2 * h) - gauss_newton @ u)
    expected = np.array([[a @ hb for hb in hessian_times] for a in directions])
    expected = 0.5 * (expected + expected.T)

    secant = MultiSecant()
    for u in directions:          # each step from the plan: a pair at the same base point
        new = solver.nlp.evaluate(plan.z + 1e-4 * u * v, linearise=True)
        secant.update(values, step, new, scaling)
    assert len(secant.pairs) == 2
    U, lam = secant.subspace(scaling.cost)
    E = (U * lam) @ U.T
    measured = np.array([[a @ E @ b for b in directions] for a in directions])
    scale = np.abs(expected).max()
    assert scale > 1e-2                                  # there is something to correct
    np.testing.assert_allclose(measured, expected, rtol=0, atol=2e-2 * scale)


def test_one_pair_is_the_rank_one_secant():
    """With one kept step the correction is Curvature's μŝŝᵀ (both signs)."""
    rng = np.random.default_rng(4)
    B = rng.normal(size=(7, 7))
    H = B @ B.T + 0.2 * np.eye(7)
    s = rng.normal(size=7)
    for sign in (1.0, -1.0):
        y = sign * (3.0 * s + 0.1 * rng.normal(size=7))
        multi = _filled([(s, y)])
        single = Curvature()
        single.direction, single.mu = s / np.linalg.norm(s), float(s @ y) / float(s @ s)
        np.testing.assert_allclose(multi.corrected(H, _UnitCost()),
                                   single.corrected(H, _UnitCost()), rtol=1e-12, atol=1e-12)


def test_it_reproduces_a_quadratics_curvature_error_on_the_span():
    """Pairs of an exact quadratic error E (y = E s): the correction equals P E P on the
    span of the steps (P its orthogonal projector), whatever the steps' lengths."""
    rng = np.random.default_rng(5)
    n = 9
    E = rng.normal(size=(n, n))
    E = E @ E.T
    steps = [rng.normal(size=n) * 10.0 ** -k for k in range(3)]
    secant = _filled([(s, E @ s) for s in steps])
    U, lam = secant.subspace(1.0)
    Q, _ = np.linalg.qr(np.array(steps).T)
    P = Q @ Q.T
    np.testing.assert_allclose((U * lam) @ U.T, P @ E @ P, rtol=0, atol=1e-9 * np.abs(E).max())


def test_nearly_parallel_steps_keep_one_direction():
    """A tail of nearly parallel steps: only the newest of them is kept (no ill-conditioned
    R), so the correction is rank one along it."""
    rng = np.random.default_rng(6)
    n = 6
    base = rng.normal(size=n)
    E = np.diag(np.arange(1.0, n + 1))
    steps = [base + 1e-4 * rng.normal(size=n) for _ in range(4)]
    secant = _filled([(s, E @ s) for s in steps])
    U, lam = secant.subspace(1.0)
    assert U.shape[1] == 1
    newest = steps[-1] / np.linalg.norm(steps[-1])
    assert abs(U[:, 0] @ newest) == pytest.approx(1.0, abs=1e-12)


def test_a_negative_correction_keeps_the_hessian_positive_definite():
    """Strongly negative measured curvature on two directions: the QP's Hessian stays
    positive definite (each negative direction bounded as the rank-one one is)."""
    rng = np.random.default_rng(7)
    n = 8
    B = rng.normal(size=(n, n))
    H = B @ B.T + 0.1 * np.eye(n)
    steps = [rng.normal(size=n) for _ in range(2)]
    secant = _filled([(s, -1e6 * s) for s in steps])
    corrected = secant.corrected(H, _UnitCost())
    assert np.linalg.eigvalsh(corrected).min() > 0
    assert np.linalg.eigvalsh(H - corrected).max() > 1e-3   # a real (negative) correction


def test_long_steps_fall_back_to_the_rank_one_correction():
    """Far from the limit (a step above TAIL_STEP) the pairs are forgotten: the last step's
    rank-one correction is what the QP gets; the memory holds the last MEMORY pairs."""
    secant = MultiSecant()
    for k in range(MultiSecant.MEMORY + 2):
        secant.keep(np.full(3, 1e-3 / (k + 1)), np.ones(3), 1.0)
    assert len(secant.pairs) == MultiSecant.MEMORY
    assert secant.pairs[-1][0][0] == pytest.approx(1e-3 / (MultiSecant.MEMORY + 2))
    secant.keep(np.full(3, 2 * MultiSecant.TAIL_STEP), np.ones(3), 1.0)
    assert secant.pairs == []
    rng = np.random.default_rng(8)
    B = rng.normal(size=(3, 3))
    H = B @ B.T + np.eye(3)
    secant.direction, secant.mu = np.array([1.0, 0.0, 0.0]), 2.0
    np.testing.assert_allclose(secant.corrected(H, _UnitCost()),
                               Curvature.corrected(secant, H, _UnitCost()))


def test_the_option_selects_it():
    problem = load_problem("slip_hopper")
    problem = dataclasses.replace(problem, solver=dataclasses.replace(problem.solver,
                                                                      hessian="multi_secant"))
    assert isinstance(curvature_for(problem, "robust"), MultiSecant)
