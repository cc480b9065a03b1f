"""The tube check of a solved robust plan (solver/tube_check.py): the sampled
back-off's pieces against independent computations, the check on the built-in SLIP (it
passes: the plan is returned unchanged) and on the spring-leg hopper with twice the
uncertainty, whose first-order+curvature tube is not conservative (its re-solved plan
replays 0 failures)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.solver.backoff import (ball_minimum, boundary_samples, hessian_stencil,
                                       second_order_bounds, stencil_gradients)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _sphere_and_ball(n: int, count: int, rng) -> np.ndarray:
    s = rng.normal(size=(count, n))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    return np.vstack([s, s * rng.random((count, 1)) ** (1.0 / n)])


@pytest.mark.parametrize("n", [1, 2, 3])
def test_ball_minimum_is_the_trust_region_subproblems_minimum(n):
    """min over ‖s‖ ≤ 1 of g·s + ½ sᵀHs: never above a dense sampling of the ball, and within
    its resolution of it; exact closed forms: an interior minimum −½ gᵀH⁻¹g (H ≻ 0, ‖H⁻¹g‖ <
    1), a linear function −‖g‖, and the hard case g ⟂ the lowest eigenvector (g = 0: ½λ_min)."""
    rng = np.random.default_rng(n)
    A = rng.normal(size=(40, n, n))
    H = A + np.swapaxes(A, 1, 2)
    g = rng.normal(size=(40, n))
    got = ball_minimum(g, H)
    s = _sphere_and_ball(n, 100000, rng)
    sampled = np.array([np.min(s @ g[i] + 0.5 * np.einsum("kj,jl,kl->k", s, H[i], s))
                        for i in range(len(g))])
    assert np.all(got <= sampled + 1e-9)
    np.testing.assert_allclose(got, sampled, atol={1: 1e-8, 2: 1e-4, 3: 2e-3}[n])
    spd = 4.0 * np.eye(n)
    small = 0.1 * np.ones(n)
    assert ball_minimum(small, spd) == pytest.approx(-0.5 * small @ np.linalg.solve(spd, small))
    assert ball_minimum(g[0], np.zeros((n, n))) == pytest.approx(-np.linalg.norm(g[0]))
    assert ball_minimum(np.zeros(n), H[0]) == pytest.approx(
        min(0.0, 0.5 * np.linalg.eigvalsh(H[0])[0]))


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_the_compiled_ball_minimum_is_the_numpy_loop(n):
    """The compiled bisection (kernels._ball) against the NumPy reference on a batch (…, n)
    with indefinite, definite, zero and hard-case (g ⟂ the lowest eigenvector) problems, a
    zero gradient and a non-finite entry: the same minima to 1e-14 (relative), NaN where the
    reference has NaN."""
    pytest.importorskip("numba")
    from sqp_robust.kernels import ball_kernel
    if ball_kernel() is None:
        pytest.skip("compiled kernels off (SQP_ROBUST_KERNELS=numpy)")
    rng = np.random.default_rng(10 + n)
    A = rng.normal(size=(3, 50, n, n))
    H = A + np.swapaxes(A, -1, -2)
    H[0, :10] = np.einsum("bij,bkj->bik", A[0, :10], A[0, :10]) + 0.1 * np.eye(n)
    H[1, :5] = 0.0
    g = rng.normal(size=(3, 50, n)) * 10.0 ** rng.uniform(-6, 2, size=(3, 50, 1))
    g[2, :5] = 0.0
    lam, Q = np.linalg.eigh(H[2, 5:10])
    g[2, 5:10] = np.einsum("bij,bj->bi", Q[..., 1:], rng.normal(size=(5, n - 1))) \
        if n > 1 else 0.0                       # hard case: no component along λ_min
    g[1, 7, 0] = np.nan
    H[1, 8, 0, 0] = np.inf
    with np.errstate(invalid="ignore"):
        ref = ball_minimum(g, H, compiled=False)
        got = ball_minimum(g, H)
    assert got.shape == ref.shape == (3, 50)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    finite = np.isfinite(ref)
    assert finite.sum() >= 140
    np.testing.assert_allclose(got[finite], ref[finite], rtol=1e-14, atol=0.0)
    assert ball_minimum(g[0, 0], H[0, 0]) == pytest.approx(float(ref[0, 0]), rel=1e-14)


def test_boundary_samples_are_on_the_sets_boundary():
    s = boundary_samples(3)
    assert s.shape == (2 * 3 + 4 * 3, 3)
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0)
    box = boundary_samples(3, "box")
    np.testing.assert_allclose(np.max(np.abs(box), axis=1), 1.0)


def test_stencil_gradients_are_exact_on_quadratics():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    H, g = A + A.T, rng.normal(size=3)
    s = hessian_stencil(3, 0.5)
    values = 2.0 + s @ g + 0.5 * np.einsum("bi,ij,bj->b", s, H, s)
    np.testing.assert_allclose(stencil_gradients(values, 3, 0.5), g, atol=1e-12)


def test_sampled_backoff_bounds_every_replayed_boundary_sample():
    """On the SLIP's initial guess: with the β of the boundary check, c₀ − ‖g‖ − β is below the
    true constraint of 24 independent replays on the set's boundary (directions the check
    does not sample), at every fine-grid point where all of them are in the planned mode —
    within the stencil's secant error (5 % of the tube)."""
    import sqp_robust as sr
    from sqp_robust.problem.layout import initial_guess, plan_layout
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.solver.backoff import _fine_factor
    from sqp_robust.solver.nlp import row_structure

    problem = sr.load_problem("slip_hopper")
    z = initial_guess(problem)
    lower, _ = second_order_bounds(problem, z, boundary=True)
    quadratic, _ = second_order_bounds(problem, z)
    assert set(lower) == set(quadratic)
    model, layout = problem.compiled_model(), plan_layout(problem)
    L = _fine_factor(problem.tube_options.between_points)
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * L)
    angles = np.linspace(0.0, 2 * np.pi, 25)[:-1] + 0.1
    ring = np.zeros((24, model.n_p))
    ring[:, 0], ring[:, 1] = np.cos(angles), np.sin(angles)        # the first two parameters
    s = np.vstack([hessian_stencil(model.n_p, 0.5), ring])
    rep = replay(model, plan, problem.p_nominal + s * problem.delta_max, record=True,
                 options=IntegratorOptions())
    structure = row_structure(problem, "robust")
    key = (1, "F_z", "constraint")
    assert key in lower and np.all(lower[key] >= 0)
    rec = rep.modes[1]
    c = rec.constraints[..., rec.constraint_names.index("F_z")]
    g = stencil_gradients(c[:-24], model.n_p, 0.5)
    beta = lower[key].reshape(c.shape[1], -1)
    fine = c[:, :, ::L]                                           # the plan's sub-step points
    valid = rec.in_mode[:, :, ::L].all(axis=0)
    bound = fine[0] - np.linalg.norm(g[:, ::L], axis=-1) - beta
    worst = fine[-24:].min(axis=0)
    tube = np.linalg.norm(g[:, ::L], axis=-1) + beta
    assert valid.sum() > 20
    assert np.all((worst - bound)[valid] >= -0.05 * tube[valid] - 1e-9)
    assert structure is not None


def test_tube_check_passes_on_the_builtin_slip_and_leaves_its_plan_alone():
    """slip_hopper's contact-robust plan passes the check, and the result is the plan the
    iteration found, its log as before (cost 31.91533666 in 5 iterations)."""
    import sqp_robust as sr

    from sqp_robust.solver.nlp import row_structure
    from sqp_robust.solver.tube_check import check_tube

    problem = sr.load_problem("slip_hopper")
    result = sr.solve(problem, "robust")
    check = check_tube(row_structure(problem, "robust"), result.constraints, result.backoff,
                       problem, result.z)
    assert check.passed and set(check.required) == set(result.backoff)
    assert not any(e.get("check") for e in result.backoff_rounds)
    assert result.iterations == 5 and result.cost == pytest.approx(31.91533666, rel=1e-8)
    assert "tube check" not in result.message


def test_tube_check_does_not_run_for_the_first_order_tube_or_a_fixed_backoff():
    import sqp_robust as sr
    from sqp_robust.solver.sqp import SQPSolver

    problem = sr.load_problem("slip_hopper")
    first = sr.solve(problem.first_order(), "robust")
    assert not any(e.get("check") for e in first.backoff_rounds)
    fixed = SQPSolver(problem, "robust", backoff={}).solve()
    assert not any(e.get("check") for e in fixed.backoff_rounds)


@pytest.mark.slow
def test_wide_spring_leg_hopper_contact_robust_plan_replays_without_failure():
    """spring_leg_hopper_wide: the iteration's plan falls short of the tube its
    boundary samples ask for (it failed 106/1000 before the check); the checked plan is
    solved and fails 0 of 1000 accurate replays at seeds 0, 1, 2, at a cost within 1.5× of
    the first-order plan's."""
    import sqp_robust as sr
    from sqp_robust.compiled.usermodel import load_model_file

    model = load_model_file(str(EXAMPLES / "spring_leg_hopper.py"))
    problem = sr.load_problem(str(EXAMPLES / "spring_leg_hopper_wide.json"), model=model)
    result = sr.solve(problem, "robust")
    assert result.status == "solved"
    checks = [e for e in result.backoff_rounds if e.get("check") == "tube"]
    assert checks[0]["applied"] and checks[0]["excess"] > 0.05 and checks[-1]["excess"] <= 0.05
    assert result.to_json()["second_order"][-1]["check"] == "tube"
    assert "tube check" in result.message
    first = sr.solve(problem.first_order(), "robust")
    assert result.cost <= 1.5 * first.cost
    for seed in (0, 1, 2):
        mc = sr.monte_carlo(problem, result, samples=1000, seed=seed, progress=False,
                            self_check=False, max_traces=0)
        assert mc.to_json()["failed"] == 0, seed


def test_a_sample_that_misses_its_planned_switch_fails_the_solve(monkeypatch):
    """A plan whose tube-check replay has a sample of the set that never makes its planned
    switches is re-solved with the guard-crossing back-off (tubes/guard_crossing.py) at most
    ``ROUNDS`` times; if a sample still misses (here: injected every time), ``failed``,
    saying where."""
    import sqp_robust as sr
    from sqp_robust.solver import tube_check

    real = tube_check.tube_check_bounds

    def with_a_missed_switch(*args, **kwargs):
        required, violation, _ = real(*args, **kwargs)
        return required, violation, ((0.5, 0.0, 0.0),)

    monkeypatch.setattr(tube_check, "tube_check_bounds", with_a_missed_switch)
    result = sr.solve(sr.load_problem("slip_hopper"), "robust")
    assert result.status == "failed" and not result.success
    assert "never make the planned switches" in result.message
    # re-solved with the guard-crossing back-off (ROUNDS times) before it is called failed
    assert sum("missed_switch" in e for e in result.backoff_rounds) == tube_check.ROUNDS + 1
    assert sum(bool(e.get("applied")) for e in result.backoff_rounds
               if "missed_switch" in e) == tube_check.ROUNDS
