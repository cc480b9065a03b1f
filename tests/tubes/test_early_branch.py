"""The early side of an event-timing window taken from the early system's own touchdown
(``tube.early_branch: "reset_forward"``, :func:`sqp_robust.tubes.continuous.reset_forward_branch`,
issue 35).

Derivatives against central differences (x, Θ, the stance rows and their radii, and the NLP's
tightened rows); values against scipy DOP853 (rtol = atol = 1e-12): the ante mode backwards
from the switch state with x and the variational equation Θ̇ = f_x Θ + f_p S (eq. 4), then
the reset; and the whole hybrid system at the earliest parameter of the set (the flight
integrated from x₀ with the plan's inputs, the touchdown located as an event, then reset):
the reset-forward point with its tube's first-order term reproduces that system's touchdown
state to second order in the set's size.  The default stays ``post_backward`` bit for bit.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from cli_runner import run
from fdcheck import central_differences as fd
from random_systems import close
from sqp_robust.problem.description import ProblemError, TubeOptions
from sqp_robust.problem.layout import initial_guess, plan_layout as layout_of
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.simulation.reset import sensitivity_reset
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.tubes.continuous import (branch_substeps, evaluate_check_points,
                                         switch_time_tube, window_points)
from test_window_substeps import _dop853_branch, _slip_wide_window

FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def _slip(scale: float, on_guard: bool):
    """The SLIP hopper with a preloaded leg, generic inputs and the uncertainty scaled
    (:func:`test_window_substeps._slip_wide_window`); ``on_guard``: the flight duration solved
    so that the plan's switch state is on the guard (a touchdown the true system makes too)."""
    problem, model, layout, z, sens, unc = _slip_wide_window(scale)
    if on_guard:
        i = layout.dt_index(0)

        def guard_at_switch(dt):
            zz = z.copy()
            zz[i] = dt
            traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, zz)
            mt = traj.modes[0]
            tr = model.transition(mt.name, traj.modes[1].name)
            return float(tr.guard(model.stack(mt.x[-1, -1], mt.inputs[-1], traj.p,
                                              mt.t[-1, -1]), 0).value)

        z[i] = brentq(guard_at_switch, 0.005, 0.05, xtol=1e-15)
    return problem, model, layout, z, sens, unc


def test_reset_forward_points_have_exact_derivatives():
    """∂x/∂z, ∂Θ/∂z of the reset-forward points (through the backward ante branch, its
    window width ρ_τ(z) and the reset's first and second derivatives) and ∂c/∂z, ∂ρ_c/∂z of
    the stance rows there, against central differences; M = 16 ante sub-steps (×5 set)."""
    problem, model, layout, z, sens, unc = _slip(5.0, on_guard=False)
    names = list(model.mode("stance").constraint_names)
    seen = set()

    def parts(traj, derivatives="none"):
        _, rho, _, _ = switch_time_tube(model, traj, 0, unc)
        seen.add(branch_substeps(rho, traj.modes[0].dt / layout.substeps))
        _, post, _ = window_points(model, traj, 0, unc, FRACTIONS, "reset_forward")
        return post, evaluate_check_points(model, traj, post, names, unc, derivatives)

    def values(zz):
        traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, zz,
                             sensitivity=sens)
        post, cons = parts(traj)
        return np.concatenate([post.x.ravel(), post.theta.ravel(), post.t]
                              + [np.concatenate([c.value, c.radius]) for c in cons])

    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens,
                         tangents=True)
    post, cons = parts(traj, "full")
    assert post.mode == "stance" and post.kind == "post" and post.mode_index == 1
    n_z = z.size
    analytic = np.concatenate([post.x_z.reshape(-1, n_z), post.theta_z.reshape(-1, n_z),
                               post.t_z] + [np.concatenate([c.value_z, c.radius_z])
                                            for c in cons])
    numeric = fd(values, z, 1e-6)
    assert seen == {16}                          # M > 1, constant under FD
    close(analytic, numeric, 1e-5, 1e-6, "d(x, Theta, t, c, rho)/dz at reset-forward points")


def test_reset_forward_points_match_dop853_then_the_reset():
    """×5 set (ρ_τ = 26 ms, 16 sub-steps): each point is T(x⁻) with x⁻ the ante (flight)
    mode from the switch state backwards by φρ_τ, and Θ⁺ = T_x Θ⁻ + T_θ — x⁻, Θ⁻ by DOP853
    here, T's Jacobian by the model's generated code."""
    problem, model, layout, z, sens, unc = _slip(5.0, on_guard=False)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    _, post, rho = window_points(model, traj, 0, unc, FRACTIONS, "reset_forward")
    sw, S, mt = traj.switches[0], traj.sensitivity.p_select, traj.modes[0]
    tau, u_minus = mt.t[-1, -1], mt.inputs[-1]
    tr = model.transition(mt.name, traj.modes[1].name)
    xs, ps = model.x_slice, model.p_slice
    for b, phi in enumerate(FRACTIONS):
        assert post.t[b] == pytest.approx(tau - phi * rho, abs=1e-14)
        x, theta = _dop853_branch(model, mt.name, sw.x_minus, sw.theta_minus, u_minus,
                                  traj.p, S, tau, post.t[b])
        T = tr.reset(model.stack(x, u_minus, traj.p, post.t[b]), 1)
        np.testing.assert_allclose(post.x[b], T.value, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(post.theta[b], T.jac[:, xs] @ theta + T.jac[:, ps] @ S,
                                   rtol=1e-8, atol=1e-8)
        np.testing.assert_array_equal(post.u[b], traj.modes[1].inputs[0])


def _hybrid_touchdown(model, mt, tr, x0, p):
    """The flight from x₀ under p with the plan's inputs (piecewise constant), by DOP853 with
    the guard's zero located as an event; (t*, x⁺ = T(x⁻(t*)))."""
    mode, N = model.mode(mt.name), mt.inputs.shape[0]
    x, t = np.asarray(x0, dtype=float), 0.0
    for k in range(N + 1):
        u = mt.inputs[min(k, N - 1)]
        t1 = mt.t[k + 1, 0] if k + 1 < N else t + 1.0

        def guard(tt, w, u=u):
            return float(tr.guard(model.stack(w, u, p, tt), 0).value)

        guard.terminal, guard.direction = True, -1
        sol = solve_ivp(lambda tt, w, u=u: mode.dynamics(model.stack(w, u, p, tt), 0)[0].value,
                        (t, t1), x, method="DOP853", rtol=1e-12, atol=1e-12, events=guard)
        if sol.t_events[0].size:
            ts, xm = sol.t_events[0][0], sol.y_events[0][0]
            return ts, tr.reset(model.stack(xm, u, p, ts), 0).value
        x, t = sol.y[:, -1], t1
    raise AssertionError("no touchdown")


def _earliest_errors(scale: float):
    """At the earliest parameter θ* = −D² ∂τ/∂θ / ‖D ∂τ/∂θ‖ (Δτ = −ρ_τ to first order): the
    true touchdown time and state against the φ = 1 reset-forward point's first-order
    prediction x + Θ Δθ*, and against eq. 13's Θ⁺ at the same point (with its switch-time
    term)."""
    problem, model, layout, z, sens, unc = _slip(scale, on_guard=True)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    S, mt = traj.sensitivity.p_select, traj.modes[0]
    dtau, rho, _, _ = switch_time_tube(model, traj, 0, unc)
    d_theta = -unc.delta ** 2 * dtau / np.linalg.norm(unc.delta * dtau)
    tr = model.transition(mt.name, traj.modes[1].name)
    t_star, x_star = _hybrid_touchdown(model, mt, tr, problem.x0,
                                       problem.p_nominal + S @ d_theta)
    _, post, _ = window_points(model, traj, 0, unc, (1.0,), "reset_forward")
    _, back, _ = window_points(model, traj, 0, unc, (1.0,), "post_backward")
    ante_state = _backward_ante(model, traj, unc)  # eq. 13 there, by the plan's switch code
    eq13 = sensitivity_reset(model, tr, ante_state.x[0], mt.inputs[-1], traj.modes[1].inputs[0],
                             traj.p, float(ante_state.t[0]), ante_state.theta[0], S)
    tau = mt.t[-1, -1]
    return (abs(t_star - (tau - rho)) / rho,
            float(np.max(np.abs(post.x[0] + post.theta[0] @ d_theta - x_star))),
            float(np.max(np.abs(eq13[0] + eq13[1] @ d_theta - x_star))),
            float(np.max(np.abs(back.x[0] + back.theta[0] @ d_theta - x_star))))


def _backward_ante(model, traj, unc):
    from sqp_robust.tubes.continuous import _extended_branch

    _, rho, _, _ = switch_time_tube(model, traj, 0, unc)
    return _extended_branch(model, traj, 0, False, np.array([-1.0]), rho, None)


def test_reset_forward_is_the_earliest_systems_touchdown_to_second_order():
    """Measured (SLIP, ×2 and ×1 sets, ρ_τ = 4.1 and 2.1 ms): t* − (τ − ρ_τ) = 16 % and 9 %
    of ρ_τ; the reset-forward prediction errs 6.5e-3 and 1.8e-3 (ratio 3.7: second order);
    with eq. 13's Θ⁺ (its switch-time term shifts the state by (fᵖ − T_x fᵃ)ρ_τ) 6.5e-2 and
    3.2e-2 (ratio 2: first order); the post branch run backwards 4.8e-3 and 1.3e-3 (on the
    SLIP's mild stance its first-order picture holds)."""
    big, small = _earliest_errors(2.0), _earliest_errors(1.0)
    print(big, small)
    assert big[0] < 0.3 and small[0] < 0.6 * big[0]     # Δτ first order
    assert big[1] / small[1] > 3.0                     # second order in the set's size
    assert 1.5 < big[2] / small[2] < 2.5               # eq. 13's Θ⁺ there: first order
    assert big[1] < 0.2 * big[2] and small[1] < 0.1 * small[2]
    assert big[3] / small[3] > 3.0


def test_the_default_is_post_backward_bit_for_bit():
    problem, model, layout, z, sens, unc = _slip(5.0, on_guard=False)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens,
                         tangents=True)
    default = window_points(model, traj, 0, unc, FRACTIONS)
    named = window_points(model, traj, 0, unc, FRACTIONS, "post_backward")
    other = window_points(model, traj, 0, unc, FRACTIONS, "reset_forward")
    for f in ("x", "theta", "t", "x_z", "theta_z", "t_z"):
        for a, b in ((default[0], named[0]), (default[1], named[1]), (default[0], other[0])):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.allclose(default[1].x, other[1].x)
    assert TubeOptions().early_branch == "post_backward"
    assert TubeOptions(early_branch="reset_forward").name == "contact-robust"
    assert replace(TubeOptions.first_order(), early_branch="reset_forward").is_first_order
    with pytest.raises(ValueError, match="early_branch"):
        window_points(model, traj, 0, unc, FRACTIONS, "forward")


def test_the_option_round_trips_and_is_validated():
    data = load_problem("slip_hopper").to_json()
    data["tube"] = {"norm": "ellipsoid", "early_branch": "reset_forward"}
    problem = problem_from_dict(data)
    assert problem.tube_options.early_branch == "reset_forward"
    assert problem.tube_json["early_branch"] == "reset_forward"
    assert problem_from_dict(problem.to_json()).tube_options == problem.tube_options
    for bad, got in (("reset-forward", "'reset-forward'"), (1, "the number 1")):
        data["tube"] = {"norm": "ellipsoid", "early_branch": bad}
        with pytest.raises(ProblemError) as err:
            problem_from_dict(data)
        assert str(err.value) == ("tube.early_branch: expected one of 'post_backward', "
                                  f"'reset_forward', got {got}")


def test_a_bad_early_branch_exits_2_with_one_line_and_keeps_the_output(tmp_path):
    data = load_problem("slip_hopper").to_json()
    data["tube"] = {"norm": "ellipsoid", "early_branch": "backward"}
    path, out = tmp_path / "bad.json", tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    out.write_text("old")
    code, stdout, stderr = run(["solve", path, "--out", out])
    assert code == 2 and out.read_text() == "old"
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "tube.early_branch" in lines[0], stderr
    assert "Traceback" not in stderr


def test_nlp_rows_with_reset_forward_windows_match_finite_differences():
    """The robust NLP's tightened rows (the post window on reset-forward points) against
    central differences, SLIP with a preload (ρ_τ > 0)."""
    data = load_problem("slip_hopper").to_json()
    data["tube"] = {"norm": "ellipsoid", "between_points": 1, "event_timing": True,
                    "window_points": 3, "early_branch": "reset_forward"}
    problem = problem_from_dict(data)
    nlp = PlanningNLP(problem, "robust")
    assert "post" in {b.kind for b in nlp.structure.blocks}
    z = initial_guess(problem) + np.random.default_rng(1).normal(0, 0.01, nlp.layout.n_z)
    z[:15] = -3.0 + 0.1 * np.arange(15) / 15
    z[-2:] = [0.014, 0.045]
    ev = nlp.evaluate(z, linearise=True)
    numeric = fd(lambda zz: nlp.evaluate(zz).tightened, z, 1e-6)
    close(ev.tightened_z, numeric, 1e-5, 1e-6, "NLP rows (reset_forward)")
    base = PlanningNLP(problem_from_dict({**data, "tube": {**data["tube"],
                                                           "early_branch": "post_backward"}}),
                       "robust").evaluate(z)
    post = np.concatenate([np.full(b.size, b.kind == "post") for b in nlp.structure.blocks])
    assert not np.allclose(ev.tightened[post], base.tightened[post])
    np.testing.assert_array_equal(ev.tightened[~post], base.tightened[~post])


@pytest.mark.slow
def test_the_3d_touchdown_reset_forward_points():
    """Solo-12 at the first-order plan, its own set (ρ_τ = 16.4 and 12.0 ms): on the
    post-backward points the stance rows are far outside the cone (FL_facet1 −7 992 N: the
    FL mode's swing legs' damping run backwards), on the reset-forward points every
    contact-force row holds with its tube (worst +6.9 and +0.45 measured); the earliest
    system of the first switch (DOP853 from x₀, event located, touchdown 33.03 ms against
    τ − ρ_τ = 33.15 ms) has FL rows within 0.25 N of the point's
    (docs/notes/2026-12-25-early-branch.md §2)."""
    from pathlib import Path

    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.solver.globalisation import decision_from_init

    root = Path(__file__).resolve().parents[2]
    model = load_model_file(root / "examples" / "solo12_3d.py")
    problem = load_problem(root / "examples" / "solo12_3d_touchdown.json", model=model)
    layout = layout_of(problem)
    sens, unc = uncertainty_of(problem, model)
    plan = json.loads((root / "benchmarks" / "results"
                       / "solo12_3d_touchdown_first_order.json").read_text())
    z = decision_from_init(problem, plan)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    worst = {}
    for j in range(2):
        rows = [n for n in model.mode(traj.modes[j + 1].name).constraint_names
                if "facet" in n or n.endswith("_Fz")]
        for branch in ("post_backward", "reset_forward"):
            _, post, _ = window_points(model, traj, j, unc, FRACTIONS, branch)
            worst[(j, branch)] = min(float(np.min(c.value - c.radius)) for c in
                                     evaluate_check_points(model, traj, post, rows, unc))
    print(worst)
    assert worst[(0, "post_backward")] < -1e3 and worst[(1, "post_backward")] < -10.0
    assert worst[(0, "reset_forward")] > 0.0 and worst[(1, "reset_forward")] > 0.0
    mt, S = traj.modes[0], traj.sensitivity.p_select
    dtau, rho, _, _ = switch_time_tube(model, traj, 0, unc)
    d_theta = -unc.delta ** 2 * dtau / np.linalg.norm(unc.delta * dtau)
    p_star = problem.p_nominal + S @ d_theta
    tr = model.transition(mt.name, traj.modes[1].name)
    t_star, x_star = _hybrid_touchdown(model, mt, tr, problem.x0, p_star)
    assert abs(t_star - (mt.t[-1, -1] - rho)) < 0.02 * rho
    _, post, _ = window_points(model, traj, 0, unc, (1.0,), "reset_forward")
    fl = model.mode("FL")
    names = [n for n in fl.constraint_names if n.startswith("FL_")]
    index = [fl.constraint_names.index(n) for n in names]
    true = fl.constraints(model.stack(x_star, traj.modes[1].inputs[0], p_star, t_star)[None],
                          0).value[0][index]
    at_point = np.concatenate([c.value for c in
                               evaluate_check_points(model, traj, post, names, unc)])
    print(dict(zip(names, np.round(true, 3))), dict(zip(names, np.round(at_point, 3))))
    np.testing.assert_allclose(at_point, true, atol=0.25)
