"""The compiled contact KKT derivatives (``sqp_robust.kernels.kkt_solver``, ``kernels/_kkt.py``)
against the NumPy reference of ``LagrangianField.accelerations`` and against finite
differences, on every mode of the built-in planar quadruped; and the quadruped's robust plan
with the kernel against the plan with the NumPy reference (slow)."""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust import kernels

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba not installed")


def _points(model, n=5, seed=3):
    rng = np.random.default_rng(seed)
    problem = sr.load_problem("planar_quadruped")
    y0 = model.stack(problem.x0, np.zeros(model.n_u), problem.p_nominal, 0.0)
    return y0 + 0.1 * rng.standard_normal((n, model.n_y)) * np.maximum(np.abs(y0), 0.1)


@pytest.fixture(scope="module")
def quadruped():
    return sr.load_problem("planar_quadruped").compiled_model()


def test_compiled_kkt_is_the_numpy_reference(quadruped):
    """At order 2 (w, w_y, w_yy all from the kernel) the kernel is the NumPy solve to 1e-12;
    at orders 0 and 1 the NumPy solve runs with or without it (bit for bit)."""
    kkt = kernels.kkt_solver()
    assert kkt is not None
    Y = _points(quadruped)
    for mode in quadruped.modes:
        for low in (0, 1):
            ref, got = mode.field.accelerations(Y, low), mode.field.accelerations(Y, low, kkt)
            assert np.array_equal(got.value, ref.value)
            assert low == 0 or np.array_equal(got.jac, ref.jac)
    order = 2
    for mode in quadruped.modes:
        ref = mode.field.accelerations(Y, order)
        got = mode.field.accelerations(Y, order, kkt)
        for a, b in zip((got.value, got.jac, got.hess), (ref.value, ref.jac, ref.hess)):
            if b is None:
                assert a is None
                continue
            scale = max(1.0, float(np.abs(b).max()))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale, err_msg=mode.name)
        # the mode's whole field and forces through CompiledMode.dynamics
        (f_ref, l_ref), (f_got, l_got) = mode.dynamics(Y, order), mode.dynamics(Y, order, kkt)
        np.testing.assert_allclose(f_got.jac, f_ref.jac, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(f_ref.jac).max()))
        if l_ref is not None:
            np.testing.assert_allclose(l_got.jac, l_ref.jac, rtol=0,
                                       atol=1e-12 * max(1.0, np.abs(l_ref.jac).max()))


def test_compiled_kkt_derivatives_are_finite_differences(quadruped):
    """w_y and w_yy of the kernel against central differences of w (order 0) and of w_y
    (order 1), both the NumPy solve."""
    kkt = kernels.kkt_solver()
    y = _points(quadruped, 1, seed=7)[0]
    h = 1e-6
    for mode in quadruped.modes:
        got = mode.field.accelerations(y[None], 2, kkt)
        fd_jac = np.empty_like(got.jac[0])
        fd_hess = np.empty_like(got.hess[0])
        for a in range(quadruped.n_y):
            e = np.zeros(quadruped.n_y)
            e[a] = h
            fd_jac[:, a] = (mode.field.accelerations(y + e, 0).value
                            - mode.field.accelerations(y - e, 0).value) / (2 * h)
            both = mode.field.accelerations(np.stack([y + e, y - e]), 1, kkt).jac
            fd_hess[:, :, a] = (both[0] - both[1]) / (2 * h)
        scale_j = max(1.0, np.abs(got.jac).max())
        scale_h = max(1.0, np.abs(got.hess).max())
        np.testing.assert_allclose(got.jac[0], fd_jac, rtol=0, atol=1e-6 * scale_j,
                                   err_msg=mode.name)
        np.testing.assert_allclose(got.hess[0], fd_hess, rtol=0, atol=1e-6 * scale_h,
                                   err_msg=mode.name)


@pytest.mark.slow
def test_quadruped_plan_with_the_compiled_kkt_is_the_reference_plan(monkeypatch):
    """The built-in quadruped's robust plan: the same iterations and the cost to 1e-11
    (relative) with the compiled KKT derivatives as with the NumPy ones (every other kernel
    the same: the two callers' ``kkt_solver`` replaced by None).  Measured 2.2e-12 — the
    round-off of the converged plan (the last step 3e-7): the compiled simulation loops
    against SQP_ROBUST_KERNELS=numpy differ by 1.4e-12 on this plan."""
    from sqp_robust.simulation import planned
    from sqp_robust.tubes import continuous

    problem = sr.load_problem("planar_quadruped")
    assert kernels.kkt_solver() is not None
    compiled = sr.solve(problem, "robust")
    for module in (planned, continuous):
        monkeypatch.setattr(module, "kkt_solver", lambda: None)
    reference = sr.solve(problem, "robust")
    assert compiled.status == reference.status == "solved"
    assert compiled.iterations == reference.iterations
    assert abs(compiled.cost - reference.cost) <= 1e-11 * max(1.0, abs(reference.cost))
    np.testing.assert_allclose(compiled.z, reference.z, rtol=0, atol=1e-9)


def test_constraint_tubes_forces_by_the_kernel_are_the_numpy_reference(monkeypatch):
    """The path constraints' contact forces at order 2 (the robust linearisation's
    ∂ρ_c/∂z needs λ_yy) by the compiled KKT derivatives (``tubes.path``) against the NumPy
    solve: every row of the quadruped's robust NLP linearised at its initial guess, values
    and Jacobians, to 1e-12 of their scale; the value-only evaluation (orders 0 and 1, the
    NumPy solve either way) bit for bit."""
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.solver.nlp import PlanningNLP
    from sqp_robust.tubes import path

    problem = sr.load_problem("planar_quadruped")
    nlp = PlanningNLP(problem, "robust")
    z = initial_guess(problem)
    asked = []

    def counted():
        asked.append(1)
        return kernels.kkt_solver()

    monkeypatch.setattr(path, "kkt_solver", counted)
    got, got_value = nlp.evaluate(z, linearise=True), nlp.evaluate(z)
    assert asked                                   # the rows' order-2 forces took the kernel
    monkeypatch.setattr(path, "kkt_solver", lambda: None)
    ref, ref_value = nlp.evaluate(z, linearise=True), nlp.evaluate(z)
    assert np.array_equal(got_value.tightened, ref_value.tightened)
    for a, b in ((got.tightened, ref.tightened), (got.tightened_z, ref.tightened_z)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, float(np.abs(b).max())))


def test_structural_indices_are_the_groups_unions_and_memoised_bit_for_bit(quadruped):
    """``LagrangianField._structural_indices`` (computed once per field) are the unions of the
    generated structure of M, J (pairs, directions) and Q, J̇q̇ (pairs), and the order-2
    accelerations through the kernel are bit for bit the same with the memo cold and warm."""
    kkt = kernels.kkt_solver()
    Y = _points(quadruped, 3, seed=11)
    for mode in quadruped.modes:
        field = mode.field
        if not field._structured():
            continue
        field._indices = None
        cold = field.accelerations(Y, 2, kkt)
        warm = field.accelerations(Y, 2, kkt)
        for a, b in zip((cold.value, cold.jac, cold.hess), (warm.value, warm.jac, warm.hess)):
            assert np.array_equal(a, b)
        M_groups = (field._M, field._J) if field.contacts else (field._M,)
        r_groups = (field._Q, field._Jdqd) if field.contacts else (field._Q,)
        expected = (np.union1d(M_groups[0].hess_pairs, M_groups[-1].hess_pairs),
                    np.union1d(r_groups[0].hess_pairs, r_groups[-1].hess_pairs),
                    np.union1d(M_groups[0].jac_directions, M_groups[-1].jac_directions))
        for got, want in zip(field._structural_indices(), expected):
            assert got.dtype == np.int64 and np.array_equal(got, want)
