"""Continuous-time tubes: check points inside sub-steps and event-timing windows.

Every new derivative against central finite differences — on the random hybrid systems of
the property tests (their guard x − c·p2 − d + e·u + f·t is time- and input-dependent, their
reset parameter-dependent, open and closed loop) and on the SLIP hopper — and the values
against independent computations: partial RK4 steps against the plan re-simulated with more
sub-steps, ∂τ/∂θ against the simulator's eq. 15, the extended branches against
:mod:`sqp_robust.analysis.prediction`'s, ρ_τ against the event-driven replay's switch times.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from sqp_robust.tubes.continuous import (between_points, evaluate_check_points,
                                         guard_constraints, switch_time_tube,
                                         window_constraints, window_points)
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.problem.description import ProblemError
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.problem.layout import initial_guess, plan_layout as layout_of
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.problem.uncertainty import UncertaintySet
from fdcheck import central_differences as fd
from random_systems import PROFILE, close, gains_of, sensitivity_of, systems, usable_plan

BETWEEN = (0.25, 0.5, 0.75)
WINDOW = (0.5, 1.0)


def _rows(cons, with_z):
    if with_z:
        return np.concatenate([np.concatenate([c.value_z, c.radius_z]) for c in cons])
    return np.concatenate([np.concatenate([c.value, c.radius]) for c in cons])


def _extra_rows(model, layout, traj, selected, uncertainty, derivatives="none"):
    """The check points' rows from the primitives the row kinds ``between_points`` and
    ``event_windows`` are built on (those kinds need a Problem; these systems have none):
    the selected constraints inside every sub-step at BETWEEN, and per switch on the
    extended branches at WINDOW of ρ_τ, ante then post."""
    out = []
    for mt in traj.modes:
        names = [c for m, c in selected if m == mt.name]
        if names:
            cp = between_points(model, traj, mt, BETWEEN)
            out += evaluate_check_points(model, traj, cp, names, uncertainty, derivatives)
    y_ref = model.stack(traj.modes[0].x[0, 0], traj.modes[0].inputs[0], traj.p, 0.0)
    for j, (ante_names, post_names) in enumerate(
            window_constraints(model, layout.modes, selected, y_ref)):
        if ante_names or post_names:
            ante, post, _ = window_points(model, traj, j, uncertainty, WINDOW)
            out += evaluate_check_points(model, traj, ante, ante_names, uncertainty, derivatives)
            out += evaluate_check_points(model, traj, post, post_names, uncertainty, derivatives)
    return out


def _check_all_derivatives(model, layout, x0, p, z, sens, uncertainty, selected, gains=None):
    def values(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        return _rows(_extra_rows(model, layout, tr, selected, uncertainty), False)

    traj = simulate_plan(model, layout, x0, p, z, sensitivity=sens, tangents=True, gains=gains)
    cons = _extra_rows(model, layout, traj, selected, uncertainty, "full")
    assert {c.kind for c in cons} >= {"between", "post"}
    # ρ = ‖Π_c D‖ has a kink where it vanishes: next to it (0 < ρ < 1e-4, e.g. c ∝ u with
    # u = 1e-108) the analytic one-sided slope is right but central differences see |·|, as
    # in test_property.near_kink; exactly zero is fine (symmetric)
    keep = np.concatenate([np.concatenate([np.ones(c.value.size, bool),
                                           ~((c.radius > 0) & (c.radius < 1e-4))])
                           for c in cons])
    close(_rows(cons, True)[keep], fd(values, z, 1e-6)[keep], 1e-5, 1e-6,
          "d(c, rho)/dz at check points")

    def tau_tube(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        dtau, rho, _, _ = switch_time_tube(model, tr, 0, uncertainty)
        return np.concatenate([dtau, [rho]])

    dtau, rho, dtau_z, rho_z = switch_time_tube(model, traj, 0, uncertainty)
    np.testing.assert_allclose(dtau, traj.switches[0].dtau_dtheta, rtol=1e-12, atol=1e-14)
    close(np.vstack([dtau_z, rho_z[None]]), fd(tau_tube, z, 1e-6), 1e-5, 1e-6,
          "d(dtau/dtheta, rho_tau)/dz")
    return traj, cons


@settings(settings.get_profile(PROFILE))
@given(spec=systems())
def test_check_point_derivatives_match_fd_on_random_hybrid_systems(spec):
    """∂c/∂z, ∂ρ/∂z inside sub-steps and on both extended branches, ∂(∂τ/∂θ)/∂z, ∂ρ_τ/∂z."""
    model, layout, z, p = usable_plan(spec)
    sens = sensitivity_of(spec)
    delta = np.array([0.1, 0.05, 0.02, 0.05])[:sens.n_theta]
    uncertainty = UncertaintySet(delta, "ellipsoid")
    selected = [(m, c) for m in ("a", "b") for c in model.mode(m).constraint_names]
    _check_all_derivatives(model, layout, np.array(dict(spec)["x0"]), p, z, sens, uncertainty,
                           selected, gains_of(spec, layout))


def _slip():
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    layout = layout_of(problem)
    z = initial_guess(problem)
    z = z + 0.01 * np.sin(np.arange(z.size))              # a generic, non-symmetric plan
    sens, uncertainty = uncertainty_of(problem, model)
    return problem, model, layout, z, sens, uncertainty


def test_check_point_derivatives_match_fd_on_the_slip_hopper():
    problem, model, layout, z, sens, uncertainty = _slip()
    selected = [(c.mode, c.name) for c in problem.constraints if c.tightened]
    traj, cons = _check_all_derivatives(model, layout, problem.x0, problem.p_nominal, z, sens,
                                        uncertainty, selected)
    assert {c.kind for c in cons} == {"between", "post"}     # flight has no constraints


def test_between_points_are_the_sub_step_integrated_finely():
    """A partial RK4 step of φh from a sub-step start equals that part of the sub-step
    integrated with 64 RK4 steps (x and Θ) — to RK4 accuracy, independent of the check-point
    code — and sits at t_s + φh."""
    problem, model, layout, z, sens, _ = _slip()
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    mt = traj.modes[1]
    cp = between_points(model, traj, mt, (0.3, 0.8))
    h = mt.dt / layout.substeps
    for b in (0, 1, 7, cp.t.size - 1):
        k, s = divmod(b // 2, layout.substeps)
        phi = (0.3, 0.8)[b % 2]
        assert cp.t[b] == pytest.approx(mt.t[k, s] + phi * h, abs=1e-15)
        one = PlanLayout(("stance",), (1,), layout.n_u, 64)
        ref = simulate_plan(model, one, mt.x[k, s], problem.p_nominal,
                            one.pack([mt.inputs[k][None]], [phi * h]),
                            SensitivitySpec(mt.theta[k, s], np.eye(model.n_p)), t0=mt.t[k, s])
        np.testing.assert_allclose(cp.x[b], ref.final_x, rtol=1e-6, atol=1e-8)  # (ωh)⁵/5! ≈ 3e-7
        np.testing.assert_allclose(cp.theta[b], ref.final_theta, rtol=1e-5, atol=1e-7)


def test_extended_branches_match_the_prediction_module_and_the_window_holds_the_replays():
    """The ante (post) branch continues the switch (reset) state forwards (backwards) with
    the ante (post) mode's dynamics: compared with a plan simulated through that mode alone.
    And ρ_τ bounds the replayed switch times to first order.
    """
    problem, model, layout, _, sens, uncertainty = _slip()
    # a preloaded leg (u = −5 N: the guard z − ℓ₀ − u/k depends on k) touching down exactly at
    # the end of the planned flight (free fall from 0.5 m to 0.2 m; RK4 is exact on it)
    inputs = [np.full((15, 1), -5.0), np.full((15, 1), 10.0)]
    z = layout.pack(inputs, [np.sqrt(2 * 0.3 / 9.81) / 15, 0.05])
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    assert abs(traj.switches[0].guard) < 1e-12
    ante, post, rho = window_points(model, traj, 0, uncertainty, (1.0,))
    tau = traj.modes[0].t[-1, -1]
    assert ante.t[0] == pytest.approx(tau + rho) and post.t[0] == pytest.approx(tau - rho)
    for cp, mode, x_start, theta_start, u, h in (
            (ante, "flight", traj.switches[0].x_minus, traj.switches[0].theta_minus,
             inputs[0][-1], rho),
            (post, "stance", traj.switches[0].x_plus, traj.switches[0].theta_plus,
             inputs[1][0], -rho)):
        one = PlanLayout((mode,), (1,), layout.n_u, 400)
        ref = simulate_plan(model, one, x_start, problem.p_nominal, one.pack([u[None]], [h]),
                            SensitivitySpec(theta_start, np.eye(model.n_p)), t0=tau)
        np.testing.assert_allclose(cp.x[0], ref.final_x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cp.theta[0], ref.final_theta, rtol=1e-7, atol=1e-10)
    P = sample_parameters(problem.p_nominal, problem.delta_max, 200, "ellipsoid", 3)
    rep = replay(model, ReplayPlan.from_decision(problem, layout, z), P, record=False, options=IntegratorOptions.rk4_grid())
    shift = rep.switch_times[:, 0] - tau
    predicted = (P - problem.p_nominal) @ traj.switches[0].dtau_dtheta        # eq. 15
    assert np.all(np.isfinite(shift))
    # first order: the error of eq. 15 is second order in Δp (measured 0.10 ρ_τ here, as
    # τ ∝ √(z₀ − ℓ₀ − u/k)), so the window is exceeded by at most that much
    assert np.abs(shift - predicted).max() <= 0.15 * rho
    assert np.abs(shift).max() <= 1.15 * rho and np.abs(shift).max() >= 0.8 * rho      # and is not loose


def test_the_guard_foot_height_is_not_imposed_on_the_extended_ante_branch():
    """On the quadruped the flight constraint front_height is the guard of flight →
    front_stance (zero at the switch by construction); rear_height is not."""
    problem = load_problem("planar_quadruped")
    model = problem.compiled_model()
    y = model.stack(problem.x0, np.zeros(model.n_u), problem.p_nominal, 0.0)
    names = list(model.mode("flight").constraint_names)
    assert guard_constraints(model, "flight", "front_stance", names, y) == ["front_height"]
    assert guard_constraints(model, "front_stance", "double_stance",
                             list(model.mode("front_stance").constraint_names), y) == \
        ["rear_height"]


@pytest.mark.parametrize("formulation", ["robust", "zero_order"])
def test_nlp_rows_with_continuous_tubes_match_finite_differences(formulation):
    """The NLP's tightened rows with check points between sub-step points and in the event
    windows (radius scaled): exact Jacobians (zero_order: ρ and ρ_τ frozen, as its QP)."""
    base = load_problem("slip_hopper")
    data = base.to_json()
    data["tube"] = {"norm": "ellipsoid", "between_points": 2, "event_timing": True,
                    "window_points": 3, "radius_scale": 1.2}
    problem = problem_from_dict(data)
    nlp = PlanningNLP(problem, formulation)
    kinds = {b.kind for b in nlp.structure.blocks}
    assert kinds == {"constraint", "between", "post", "transversality", "crossing"}
    z = initial_guess(problem) + np.random.default_rng(1).normal(0, 0.01, nlp.layout.n_z)
    z[:15] = -3.0 + 0.1 * np.arange(15) / 15            # a preload: ρ_τ > 0
    z[-2:] = [0.014, 0.045]
    ev = nlp.evaluate(z, linearise=True)
    assert ev.tightened.size == sum(b.size for b in nlp.structure.blocks)
    frozen = ev.radii if formulation == "zero_order" else None

    def rows(zz):
        return nlp.evaluate(zz, frozen_radii=frozen).tightened

    numeric = fd(rows, z, 1e-6)
    if formulation == "zero_order":      # the window's width ρ_τ is frozen as well there
        window = np.concatenate([np.full(b.size, b.kind in ("post", "crossing"))
                                 for b in nlp.structure.blocks])
        numeric, analytic = numeric[~window], ev.tightened_z[~window]
    else:
        analytic = ev.tightened_z
    close(analytic, numeric, 1e-5, 1e-6, f"NLP rows ({formulation})")


@pytest.mark.parametrize("tube, message", [
    ({"norm": "sphere"}, "tube.norm: expected one of 'ellipsoid', 'box', got 'sphere'"),
    ({"between_point": 2}, "tube.between_point: unknown key (did you mean 'between_points'?)"),
    ({"event_timing": 1}, "tube.event_timing: expected true or false, got the number 1"),
    ({"radius_scale": 0.5}, "tube.radius_scale: must be at least 1, got 0.5"),
    ({"window_points": 0}, "tube.window_points: must be at least 1, got 0"),
    (3, "tube: expected one of 'ellipsoid', 'box' or an object, got the number 3"),
])
def test_tube_options_are_validated_with_one_line_field_errors(tube, message):
    data = load_problem("slip_hopper").to_json()
    data["tube"] = tube
    with pytest.raises(ProblemError) as err:
        problem_from_dict(data)
    assert str(err.value) == message


def test_tube_options_round_trip_and_the_string_form_stays_first_order():
    data = load_problem("slip_hopper").to_json()
    data["tube"] = "box"
    plain = problem_from_dict(data)
    assert plain.tube == "box" and plain.tube_options.is_first_order and plain.tube_json == "box"
    data["tube"] = {"norm": "box", "between_points": 3, "event_timing": True}
    rich = problem_from_dict(data)
    assert rich.tube == "box" and rich.tube_options.between_fractions == (0.25, 0.5, 0.75)
    assert rich.tube_options.window_fractions == (0.25, 0.5, 0.75, 1.0)
    again = problem_from_dict(rich.to_json())
    assert again.tube_options == rich.tube_options and again.tube == "box"


def test_batched_partial_steps_equal_the_simulators_rk4_step_point_by_point():
    """The batched kernel against :func:`sqp_robust.simulation.planned.rk4_step` at every point (x, Θ
    and both tangents), on the quadruped's double stance (a KKT-solved Lagrangian mode)."""
    from sqp_robust.tubes.continuous import PointStates, partial_steps
    from sqp_robust.simulation.trajectory import DecisionTangents
    from sqp_robust.simulation.flow import rk4_step

    problem = load_problem("planar_quadruped")
    model = problem.compiled_model()
    layout = layout_of(problem)
    sens, _ = uncertainty_of(problem, model)
    z = initial_guess(problem)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens,
                         tangents=True)
    mt = traj.modes[1]
    k, s = np.array([0, 3, 9]), np.array([0, 2, 3])
    tan = DecisionTangents(layout)
    u_z = np.stack([tan.input(1, kk, model.n_u) for kk in k])
    start = PointStates(mt.x[k, s], mt.theta[k, s], mt.inputs[k], mt.t[k, s], mt.x_z[k, s],
                      mt.theta_z[k, s], u_z, mt.t_z[k, s])
    h = np.array([0.3, -0.5, 0.9]) * mt.dt / layout.substeps
    h_z = np.outer([0.3, -0.5, 0.9], tan.unit(layout.dt_index(1), 1.0 / layout.substeps))
    batched = partial_steps(model, mt.name, start, problem.p_nominal, sens.p_select, h, h_z)
    for b in range(3):
        ref = rk4_step(model.mode(mt.name), model, start.x[b], start.theta[b], start.x_z[b],
                       start.theta_z[b], start.u[b], u_z[b], problem.p_nominal, start.t[b],
                       start.t_z[b], h[b], h_z[b], sens.p_select)
        for got, want in zip(batched, ref):
            np.testing.assert_allclose(got[b], want, rtol=1e-12, atol=1e-13)
