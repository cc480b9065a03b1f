"""Screened check-point rows, the back-off inside the iteration, the secant
correction of the Gauss–Newton Hessian."""

import numpy as np
import pytest
from scipy.linalg import null_space

import sqp_robust as sr
from sqp_robust.problem import load_problem
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.solver.backoff import second_order_bounds
from sqp_robust.solver.curvature import KEEP, Curvature
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.solver.sqp import SQPSolver


@pytest.fixture(scope="module")
def slip_plan():
    return sr.solve(load_problem("slip_hopper"), "robust")


@pytest.mark.parametrize("name", ["slip_hopper", "planar_quadruped"])
def test_refined_rows_are_the_exact_rows(name, slip_plan):
    """Screened rows made exact (refine) have the derivatives of the unscreened NLP to
    1e-12, and the values of every row agree whether screened or not."""
    problem = load_problem(name)
    nlp = PlanningNLP(problem, "robust")
    z = (slip_plan.z if name == "slip_hopper" else sr.solve(problem.first_order(), "robust").z)
    z = z + np.random.default_rng(3).normal(0, 1e-4, z.size)
    exact = nlp.evaluate(z, linearise=True)
    screened = nlp.evaluate(z, linearise=True, exact_points={})
    assert exact.exact_rows is None and screened.exact_rows is not None
    approx = np.nonzero(~screened.exact_rows)[0]
    assert approx.size > 0.5 * np.sum([b.size for b in nlp.structure.blocks
                                       if b.kind == "between"])
    np.testing.assert_allclose(screened.tightened, exact.tightened, rtol=1e-12, atol=1e-12)
    refined = nlp.refine(screened, approx)
    assert refined.exact_rows.all()
    scale = np.abs(exact.tightened_z).max()
    np.testing.assert_allclose(refined.tightened_z, exact.tightened_z, rtol=0, atol=1e-12 * scale)
    # interpolated derivatives are an approximation, not the derivative
    assert np.abs(screened.tightened_z[approx] - exact.tightened_z[approx]).max() > 0


def test_refining_rows_of_one_mode_in_one_batch_is_bit_for_bit(slip_plan, monkeypatch):
    """PlanningNLP.refine evaluates the exact between points of every constraint of a mode
    in one batch (the union of the points asked for): the refined values, Jacobians and
    exact flags equal, bit for bit, those of one batch per constraint — different points
    for different constraints, as the QP's active rows give them."""
    from sqp_robust.solver import nlp as nlpmod

    problem = load_problem("slip_hopper")
    nlp = PlanningNLP(problem, "robust")
    z = slip_plan.z + np.random.default_rng(5).normal(0, 1e-4, slip_plan.z.size)
    screened = nlp.evaluate(z, linearise=True, exact_points={})
    offsets = nlp.structure.offsets
    between = [b for b, block in enumerate(nlp.structure.blocks) if block.kind == "between"]
    first_mode = nlp.structure.blocks[between[0]].mode_index
    same_mode = [b for b in between if nlp.structure.blocks[b].mode_index == first_mode]
    assert len(same_mode) >= 2
    rows = np.concatenate([offsets[same_mode[0]] + np.array([1, 5]),     # other points for
                           offsets[same_mode[1]] + np.array([5, 9, 12])])  # each constraint
    from sqp_robust.tubes import between_points as between_kind

    batches = []

    def counted(*args, **kwargs):
        batches.append(len(args[4]))
        return step(*args, **kwargs)

    step = between_kind.between_points
    monkeypatch.setattr(between_kind, "between_points", counted)
    batched = nlp.refine(screened, rows)
    assert batches == [4]                     # points 1, 5, 9, 12 of the mode at once
    monkeypatch.setattr(nlpmod, "refine_batch_key", lambda mode, kind: ("off", mode, kind))
    alone = nlp.refine(screened, rows)
    assert batches == [4, 2, 3]
    assert np.array_equal(batched.exact_rows, alone.exact_rows)
    assert batched.exact_rows[rows].all()
    assert batched.exact_rows.sum() == screened.exact_rows.sum() + rows.size
    assert np.array_equal(batched.tightened_z, alone.tightened_z)
    assert not np.array_equal(batched.tightened_z, screened.tightened_z)


def test_a_screened_solve_gives_the_unscreened_plan(slip_plan):
    """Screening changes the work, not the plan: the contact-robust SLIP with every row's
    derivatives exact ends at the same cost (1e-8) and plan (1e-6)."""
    problem = load_problem("slip_hopper")
    solver = SQPSolver(problem, "robust")
    solver.screening.active = False
    full = solver.solve()
    assert full.status == slip_plan.status == "solved"
    assert abs(full.cost - slip_plan.cost) <= 1e-8 * slip_plan.cost
    np.testing.assert_allclose(full.z, slip_plan.z, atol=1e-6)


def test_the_backoff_at_the_plan_is_the_imposed_one(slip_plan):
    """The converged plan was checked against β at the plan itself: within 5 % of the imposed
    β, which is ≥ it (β only grows), and every imposed margin is ≥ 0."""
    beta = slip_plan.backoff
    fresh, _ = second_order_bounds(slip_plan.problem, slip_plan.z)
    scale = max(float(np.max(v)) for v in beta.values())
    assert scale > 1.0                                   # the SLIP's F_z curves (≈ 2.1 N)
    for key, value in fresh.items():
        assert np.max(np.abs(value - beta[key])) <= 0.05 * scale, key
        assert np.all(beta[key] >= value - 0.05 * scale)
    data = slip_plan.to_json()
    for row in data["constraints"] + data["check_points"]:
        if row.get("tightened", True):
            assert min(row["imposed_margin"]) >= -1e-6, (row["name"], row.get("kind"))
    assert data["second_order"] and data["second_order"][0]["applied"]


def test_the_stencil_replay_is_the_fixed_step_replays_back_off(slip_plan):
    """β from the accurate replay (error-controlled DOPRI5) against β from the fixed-step
    RK4 replay on the fine grid (what the stencil used before): two integrators, one β
    (to 1e-5 of its size)."""
    problem, z = slip_plan.problem, slip_plan.z
    accurate, _ = second_order_bounds(problem, z)
    fixed, _ = second_order_bounds(problem, z, integrator=IntegratorOptions("plan"))
    scale = max(float(np.max(v)) for v in fixed.values())
    assert set(accurate) == set(fixed)
    assert max(float(np.max(np.abs(accurate[k] - fixed[k]))) for k in fixed) <= 1e-5 * scale


def _lagrangian_gradient(nlp, z, scaling, lam_eq, lam_in):
    values = nlp.evaluate(z, linearise=True)
    v = scaling.variables
    jr = values.residual_z * v
    A_eq = scaling.eq_rows[:, None] * values.guards_z * v
    A_in = scaling.in_rows[:, None] * values.tightened_z * v
    return 2.0 * jr.T @ values.residual / scaling.cost - A_eq.T @ lam_eq - A_in.T @ lam_in


def test_the_secant_measures_the_lagrangians_missing_curvature():
    """μ of the secant pair of a short step along ŝ equals ŝᵀ(∇²L − H_GN)ŝ, with ∇²L ŝ by
    central differences of the Lagrangian's gradient (exact Jacobians, the QP's
    multipliers), on the first-order SLIP at its plan (where the rows carry multipliers)."""
    from tests.solver.test_multi_secant import first_order_slip_step

    solver, plan, _, values, scaling, step = first_order_slip_step()
    lam_eq, lam_in = step.qp.dual_eq, step.qp.dual_in
    assert lam_in.max() > 0
    direction = np.random.default_rng(0).normal(size=plan.z.size)
    direction[np.isclose(plan.z, solver.lower) | np.isclose(plan.z, solver.upper)] = 0.0
    direction /= np.linalg.norm(direction)
    v = scaling.variables
    h = 1e-5
    g_plus = _lagrangian_gradient(solver.nlp, plan.z + h * direction * v, scaling, lam_eq, lam_in)
    g_minus = _lagrangian_gradient(solver.nlp, plan.z - h * direction * v, scaling, lam_eq,
                                   lam_in)
    curvature = direction @ (g_plus - g_minus) / (2 * h)
    jr = values.residual_z * v
    gauss_newton = direction @ (2.0 * jr.T @ jr / scaling.cost) @ direction
    secant = Curvature()
    new = solver.nlp.evaluate(plan.z + 1e-4 * direction * v, linearise=True)
    secant.update(values, step, new, scaling)
    assert secant.mu == pytest.approx(curvature - gauss_newton, rel=2e-2, abs=1e-3)
    assert abs(curvature - gauss_newton) > 1e-2          # there is something to correct


class _UnitCost:
    """A scaling with J_s = 1: all that Curvature.corrected reads of it."""

    cost = 1.0


_UNIT_COST = _UnitCost()


def test_a_negative_correction_keeps_the_hessian_positive_definite():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 6))
    H = A @ A.T + 0.1 * np.eye(6)

    secant = Curvature()
    secant.direction = rng.normal(size=6)
    secant.direction /= np.linalg.norm(secant.direction)
    secant.mu, secant.cost_scale = -1e6, 1.0
    corrected = secant.corrected(H, _UNIT_COST)
    assert np.linalg.eigvalsh(corrected).min() > 0
    s = secant.direction
    # the bound: the curvature left, 1/(ŝᵀH_c⁻¹ŝ), is KEEP of the one H had, 1/(ŝᵀH⁻¹ŝ)
    left = 1.0 / (s @ np.linalg.solve(corrected, s))
    assert left == pytest.approx(KEEP / (s @ np.linalg.solve(H, s)), rel=1e-8)
    secant.mu = 3.0
    np.testing.assert_allclose(secant.corrected(H, _UNIT_COST), H + 3.0 * np.outer(s, s))


def _near_singular_case(seed=2, n=8, m=3):
    """H with one regularisation-level eigenvalue (a time step the cost sees only through
    a terminal residual) along a direction that active rows A fix, and a step ŝ with a
    small component along it."""
    rng = np.random.default_rng(seed)
    B = rng.normal(size=(n, n))
    H = B @ B.T + 0.5 * np.eye(n)
    w, Q = np.linalg.eigh(H)
    w[0] = 1e-5
    H = Q @ np.diag(w) @ Q.T
    A = np.vstack([Q[:, 0] + 0.1 * rng.normal(size=n), rng.normal(size=(m - 1, n))])
    s = rng.normal(size=n) + 0.3 * Q[:, 0]
    return H, A, s / np.linalg.norm(s)


class _Step:
    """The parts of a Direction that Curvature.update reads."""

    def __init__(self, dual_in, lower, upper, d):
        self.restoration = False
        self.d, self.d_lower, self.d_upper = d, lower, upper
        self.qp = type("QP", (), {"dual_in": dual_in})()


def test_the_bound_is_taken_on_the_active_rows_null_space():
    """A negative correction keeps KEEP of the curvature that the Hessian reduced to the
    null space of the last step's active rows has along ŝ — not of the whole space's,
    which a regularisation-level eigenvalue would make ~0 (the correction silently off)."""
    H, A, s = _near_singular_case()
    n = H.shape[0]

    secant = Curvature()
    secant.direction, secant.mu, secant.cost_scale = s, -1e6, 1.0
    secant.active_rows = np.arange(A.shape[0])
    whole = secant.corrected(H, _UNIT_COST)
    reduced = secant.corrected(H, _UNIT_COST, np.zeros((0, n)), A)
    assert np.linalg.eigvalsh(reduced).min() > 0
    # the whole-space bound leaves the correction near zero here …
    assert np.abs(whole - H).max() < 1e-4
    # … the reduced one keeps KEEP of the reduced curvature along ŝ_Z
    Z = null_space(A)
    s_z = Z.T @ s
    had = 1.0 / (s_z @ np.linalg.solve(Z.T @ H @ Z, s_z))
    left = 1.0 / (s_z @ np.linalg.solve(Z.T @ reduced @ Z, s_z))
    assert left == pytest.approx(KEEP * had, rel=1e-8)
    assert had - left > 0.1 * had                        # a real correction, not ~0


def test_the_convexification_does_not_change_a_step_on_the_same_active_rows():
    """σAᵀA is constant on {A d = −c}: the QP step with the active rows as equalities is the
    one H + μŝŝᵀ itself gives there (KKT systems solved directly)."""
    H, A, s = _near_singular_case()
    n, m = H.shape[0], A.shape[0]

    secant = Curvature()
    secant.direction, secant.mu, secant.cost_scale = s, -1e6, 1.0
    secant.active_rows = np.arange(m)
    convexified = secant.corrected(H, _UNIT_COST, np.zeros((0, n)), A)
    Z = null_space(A)
    s_z = Z.T @ s
    mu = -(1.0 - KEEP) / float(s_z @ np.linalg.solve(Z.T @ H @ Z, s_z))
    plain = H + mu * np.outer(s, s)
    assert np.linalg.eigvalsh(plain).min() < 0           # the σ term was needed
    rng = np.random.default_rng(3)
    g, c = rng.normal(size=n), rng.normal(size=m)

    def kkt_step(hessian):
        K = np.block([[hessian, A.T], [A, np.zeros((m, m))]])
        return np.linalg.solve(K, np.concatenate([-g, -c]))[:n]

    np.testing.assert_allclose(kkt_step(convexified), kkt_step(plain), rtol=1e-8, atol=1e-10)


def test_the_secant_pair_records_the_active_rows_and_bounds():
    n = 4
    secant = Curvature()
    values = type("V", (), {})

    def linearised(z):
        v = values()
        v.z, v.linearised = np.asarray(z, float), True
        v.residual, v.residual_z = np.zeros(1), np.zeros((1, n))
        v.guards_z, v.tightened_z = np.zeros((0, n)), np.zeros((3, n))
        return v

    scaling = type("S", (), {"variables": np.ones(n), "cost": 1.0, "eq_rows": np.zeros(0),
                             "in_rows": np.ones(3)})()
    step = _Step(np.array([0.0, 2.0, 1e-12]), -np.ones(n), np.array([1.0, 1.0, 0.5, 1.0]),
                 np.array([0.1, 0.0, 0.5, -1.0]))
    step.A_eq, step.A_in = np.zeros((0, n)), np.zeros((3, n))
    step.qp.dual_eq = np.zeros(0)
    secant.update(linearised(np.zeros(n)), step, linearised(np.ones(n)), scaling)
    np.testing.assert_array_equal(secant.active_rows, [1])
    np.testing.assert_array_equal(secant.active_bounds, [2, 3])
