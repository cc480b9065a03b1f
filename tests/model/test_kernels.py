"""The compiled kernels (numba) against the NumPy reference path, to 1e-12; the compiled
accurate replay against the NumPy replay loop, sample for sample.

Both paths are simulated on the same plan in the same process (``SQP_ROBUST_KERNELS``
switches per call); every recorded array — x, Θ, ∂x/∂z, ∂Θ/∂z, Θ_u, ∂Θ_u/∂z, times — must
agree.  The reference path itself is checked against finite differences elsewhere
(test_sensitivity, test_closed_loop, test_property).
"""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.model import kernels
from sqp_robust.replays.compiled_loop import replay_kernel
from sqp_robust.simulation.feedback import feedback_gains
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.problem.layout import initial_guess, plan_layout as layout_of

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba not installed")

FIELDS = ("t", "t_z", "x", "theta", "x_z", "theta_z", "theta_u", "theta_u_z")


def _both(monkeypatch, run):
    monkeypatch.setenv(kernels.ENV_VAR, "auto")
    assert kernels.available()
    compiled = run()
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")
    assert not kernels.available()
    reference = run()
    return compiled, reference


def _assert_same(a, b, tol=1e-12):
    for ma, mb in zip(a.modes, b.modes):
        for name in FIELDS:
            x, y = getattr(ma, name), getattr(mb, name)
            assert (x is None) == (y is None), (ma.name, name)
            if x is not None:
                scale = max(1.0, float(np.abs(y).max()))
                np.testing.assert_allclose(x, y, rtol=0, atol=tol * scale, err_msg=f"{ma.name}.{name}")
    for sa, sb in zip(a.switches, b.switches):
        assert abs(sa.guard - sb.guard) <= tol
        np.testing.assert_allclose(sa.theta_plus, sb.theta_plus, rtol=0, atol=tol * 10)
    np.testing.assert_allclose(a.final_x_z, b.final_x_z, rtol=0, atol=tol * 10)


def _plan(name, perturb=0.0):
    problem = sr.load_problem(name)
    model = problem.compiled_model()
    layout = layout_of(problem)
    z = initial_guess(problem)
    rng = np.random.default_rng(1)
    z = z + perturb * rng.standard_normal(z.size) * np.maximum(np.abs(z), 0.1)
    z[layout.n_inputs:] = initial_guess(problem)[layout.n_inputs:]
    return problem, model, layout, z


@pytest.mark.parametrize("name", ["slip_hopper", "bouncing_ball", "planar_quadruped"])
@pytest.mark.parametrize("with_x0", [False, True])
def test_compiled_simulation_matches_numpy_reference(monkeypatch, name, with_x0):
    problem, model, layout, z = _plan(name, perturb=0.05 if name == "slip_hopper" else 0.0)
    spec = (SensitivitySpec.with_initial_state if with_x0 else SensitivitySpec.parameters)(
        model.n_x, model.n_p)
    a, b = _both(monkeypatch, lambda: simulate_plan(model, layout, problem.x0,
                                                    problem.p_nominal, z, sensitivity=spec,
                                                    tangents=True))
    monkeypatch.setenv(kernels.ENV_VAR, "auto")
    assert kernels.mode_kernels(model, model.modes[0]) is not None
    _assert_same(a, b)


@pytest.mark.parametrize("sensitivity,tangents,second", [
    (False, True, True), (True, False, True), (False, False, True), (True, True, False)])
def test_compiled_lower_orders_match(monkeypatch, sensitivity, tangents, second):
    problem, model, layout, z = _plan("slip_hopper", perturb=0.05)
    spec = SensitivitySpec.parameters(model.n_x, model.n_p) if sensitivity else None
    a, b = _both(monkeypatch, lambda: simulate_plan(model, layout, problem.x0,
                                                    problem.p_nominal, z, sensitivity=spec,
                                                    tangents=tangents,
                                                    sensitivity_tangents=second))
    for ma, mb in zip(a.modes, b.modes):
        for name in FIELDS:
            x, y = getattr(ma, name), getattr(mb, name)
            assert (x is None) == (y is None), name
            if x is not None:
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()))
    assert (a.modes[0].theta_z is None) == (not (sensitivity and tangents and second))


def test_compiled_closed_loop_matches_numpy_reference(monkeypatch):
    problem, model, layout, z = _plan("slip_closed_loop")
    spec = SensitivitySpec.parameters(model.n_x, model.n_p)
    nominal = simulate_plan(model, layout, problem.x0, problem.p_nominal, z)
    gains = feedback_gains(model, nominal, problem.feedback, problem.terminal_weights)
    a, b = _both(monkeypatch, lambda: simulate_plan(model, layout, problem.x0,
                                                    problem.p_nominal, z, sensitivity=spec,
                                                    tangents=True, gains=gains))
    assert a.modes[0].theta_u is not None and a.modes[0].theta_u_z is not None
    _assert_same(a, b)


def test_compiled_solve_gives_the_reference_cost(monkeypatch):
    problem = sr.load_problem("slip_hopper").first_order()     # no sampled second-order term
    monkeypatch.setenv(kernels.ENV_VAR, "auto")
    assert replay_kernel() is not None, "the compiled replay loop is not available"
    compiled = sr.solve(problem, "robust")
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")
    reference = sr.solve(problem, "robust")
    assert compiled.iterations == reference.iterations
    assert abs(compiled.cost - reference.cost) <= 1e-8


@pytest.mark.parametrize("name", ["slip_hopper", "bouncing_ball", "planar_quadruped"])
def test_compiled_replay_field_and_constraints_match_numpy(name):
    """The replay's batched ẋ, contact forces and constraints (order 0) at random points."""
    model = sr.load_problem(name).compiled_model()
    rng = np.random.default_rng(3)
    for mode in model.modes:
        compiled = kernels.mode_kernels(model, mode)
        assert compiled is not None and compiled.constraints_point is not None
        y = rng.uniform(-1.0, 1.0, (7, 5, model.n_y)) + 0.5 * rng.standard_normal(model.n_y)
        xdot, forces = compiled.field(y)
        ref_xdot, ref_forces = mode.dynamics(y)
        scale = max(1.0, float(np.abs(ref_xdot.value).max()))
        np.testing.assert_allclose(xdot, ref_xdot.value, rtol=0, atol=1e-12 * scale)
        if ref_forces is not None:
            np.testing.assert_allclose(forces, ref_forces.value, rtol=0,
                                       atol=1e-12 * max(1.0, float(np.abs(ref_forces.value).max())))
        ref_c = mode.constraints(y).value
        np.testing.assert_allclose(compiled.constraints(y), ref_c, rtol=0,
                                   atol=1e-12 * max(1.0, float(np.abs(ref_c).max())))


def test_compiled_replay_gives_the_reference_failures(monkeypatch):
    """The accurate replay of the first-order quadruped plan: same failures, sample for
    sample, with the compiled field and constraints as with the NumPy reference."""
    problem = sr.load_problem("planar_quadruped").first_order()
    plan = sr.solve(problem, "robust")

    def replay():
        return sr.monte_carlo(problem, plan, samples=150, seed=1, progress=False)

    compiled, reference = _both(monkeypatch, replay)
    assert compiled["failed"] == reference["failed"] > 0
    a, b = compiled["failure_samples"], reference["failure_samples"]
    for key in ("index", "label", "mode", "constraint"):
        assert a[key] == b[key], key
    np.testing.assert_allclose(a["time"], b["time"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["slip_hopper", "planar_quadruped"])
def test_compiled_runge_kutta_steps_match_the_numpy_steps(name):
    """The replay's fused steps against the NumPy ones on the NumPy field, per sample with its
    own h: DOPRI5 (new state, error estimate, all 7 stages) and RK4."""
    from sqp_robust.replays import dopri5 as dopri5
    from sqp_robust.replays.ops import RK4_TABLEAU
    from sqp_robust.simulation.flow import RK4_NODES, rk4

    problem = sr.load_problem(name)
    model = problem.compiled_model()
    rng = np.random.default_rng(5)
    n = 9
    for mode in model.modes:
        compiled = kernels.mode_kernels(model, mode)
        x = problem.x0 + 0.05 * rng.standard_normal((n, model.n_x))
        u = rng.uniform(-1.0, 1.0, (n, len(model.input_names)))
        p = problem.p_nominal * (1.0 + 0.1 * rng.uniform(-1.0, 1.0, (n, model.n_p)))
        t, h = rng.uniform(0.0, 0.3, n), rng.uniform(1e-4, 2e-2, n)

        def field(xs, ts):
            return mode.dynamics(model.stack(xs, u, p, ts))[0].value

        k0 = field(x, t)
        expected = dopri5.step(field, x, t, h, k0)
        x_new, K = compiled.rk_step(dopri5.TABLEAU, x, u, p, t, h, k0)
        for got, ref in zip(dopri5.finish(x, x_new, K, h), expected):
            np.testing.assert_allclose(got, ref, rtol=0,
                                       atol=1e-12 * max(1.0, float(np.abs(ref).max())))
        # the classical RK4 step of the plan-grid replay, against the combinator
        hh = h[:, None]
        rk4_ref = rk4(x, lambda X, j: hh * field(X, t + RK4_NODES[j] * h))
        got = compiled.rk_step(RK4_TABLEAU, x, u, p, t, h)[0]
        np.testing.assert_allclose(got, rk4_ref, rtol=0,
                                   atol=1e-12 * max(1.0, float(np.abs(rk4_ref).max())))


def _replays(monkeypatch, problem, plan_json, samples, record, seed=2, max_steps=100_000,
             margins=False):
    """The accurate replay of a plan by the compiled per-sample loop and by the NumPy loop."""
    from sqp_robust import replays as hybrid_sim
    model = problem.compiled_model()
    plan = hybrid_sim.ReplayPlan.from_result(plan_json, problem)
    rng = np.random.default_rng(seed)
    P = problem.p_nominal + rng.uniform(-1.5, 1.5, (samples, model.n_p)) * problem.delta_max
    options = hybrid_sim.IntegratorOptions(max_steps=max_steps)
    monkeypatch.setenv(kernels.ENV_VAR, "auto")
    assert replay_kernel() is not None, "the compiled replay loop is not available"
    compiled = hybrid_sim.replay(model, plan, P, record=record, options=options,
                                 margins=margins)
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")         # the NumPy loop, the reference
    reference = hybrid_sim.replay(model, plan, P, record=record, options=options,
                                  margins=margins)
    return compiled, reference


def _assert_same_replay(a, b):
    np.testing.assert_array_equal(a.failure, b.failure)
    np.testing.assert_array_equal(a.failure_mode, b.failure_mode)
    np.testing.assert_array_equal(a.failure_constraint, b.failure_constraint)
    np.testing.assert_array_equal(a.final_mode, b.final_mode)
    for x, y, tol in ((a.failure_time, b.failure_time, 1e-9),
                      (a.switch_times, b.switch_times, 1e-9),
                      (a.failure_value, b.failure_value, 1e-9), (a.final_x, b.final_x, 1e-8)):
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
        np.testing.assert_allclose(np.nan_to_num(x), np.nan_to_num(y), rtol=0, atol=tol)
    for ma, mb in zip(a.modes, b.modes):
        np.testing.assert_array_equal(ma.in_mode, mb.in_mode)
        np.testing.assert_allclose(ma.x, mb.x, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ma.constraints, mb.constraints, rtol=0, atol=1e-7)
    assert (a.margins is None) == (b.margins is None)
    if a.margins is not None:
        np.testing.assert_array_equal(np.isinf(a.margins), np.isinf(b.margins))
        for x, y, tol in ((a.margins, b.margins, 1e-8), (a.margin_times, b.margin_times, 1e-7),
                          (a.contact_margin, b.contact_margin, 1e-9)):
            finite = np.isfinite(y)
            np.testing.assert_allclose(x[finite], y[finite], rtol=0, atol=tol)


@pytest.mark.parametrize("name, formulation, record",
                         [("slip_hopper", "nominal", True), ("slip_hopper", "robust", False),
                          ("slip_closed_loop", "robust", True),
                          ("planar_quadruped", "nominal", True)])
def test_compiled_accurate_replay_is_the_numpy_loop_sample_for_sample(monkeypatch, name,
                                                                      formulation, record):
    """The compiled per-sample event loop (``_numba_replay``) against the batched NumPy loop
    it compiles: same failures (label, planned mode, constraint), the same times, switch
    times, states and recorded grid points (failed samples followed when recording)."""
    problem = sr.load_problem(name)
    if name == "slip_closed_loop":
        problem = problem.first_order()
    plan = sr.solve(problem.first_order() if name == "planar_quadruped" else problem,
                    formulation)
    samples = 60 if name == "planar_quadruped" else 300
    compiled, reference = _replays(monkeypatch, problem, plan.to_json(), samples, record)
    if formulation == "nominal":
        assert reference.failed.sum() > samples // 4        # failures are compared, not none
    _assert_same_replay(compiled, reference)


@pytest.mark.parametrize("name, formulation", [("slip_hopper", "nominal"),
                                               ("planar_quadruped", "robust")])
def test_compiled_margins_are_the_numpy_loops(monkeypatch, name, formulation):
    """The running minimum of every checked constraint (``margins``) and the contact margin:
    compiled and NumPy loops agree sample for sample, failed samples followed to the end;
    a sample fails exactly when one of its margins is negative."""
    problem = sr.load_problem(name).first_order()
    plan = sr.solve(problem, formulation).to_json()
    compiled, reference = _replays(monkeypatch, problem, plan, 60 if name == "planar_quadruped"
                                   else 300, False, margins=True)
    assert 0 < reference.failed.sum() < reference.samples
    _assert_same_replay(compiled, reference)
    negative = (compiled.margins.min(axis=1) < 0) | (compiled.contact_margin < 0)
    np.testing.assert_array_equal(negative, compiled.failed)


def test_compiled_accurate_replay_runs_out_of_steps_like_the_numpy_loop(monkeypatch):
    """A step budget too small for the horizon: the samples fail ``numerical`` where the
    NumPy loop's do, at the same instants, in the same planned mode (before or after the
    switch)."""
    problem = sr.load_problem("slip_hopper").first_order()
    plan = sr.solve(problem, "nominal").to_json()
    for budget in (5, 20, 45):          # in flight, in stance, after some have failed
        compiled, reference = _replays(monkeypatch, problem, plan, 200, True, max_steps=budget)
        assert (reference.failure == "numerical").sum() > 0
        _assert_same_replay(compiled, reference)
