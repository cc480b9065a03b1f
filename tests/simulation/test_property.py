"""Property-based tests: random small hybrid systems, whole sensitivity chain against FD.

Hypothesis draws a two-mode system a → b with 2 states (x, v), 1 input u and 2 parameters
(p1, p2): random polynomial/trigonometric dynamics with bounded coefficients, a guard
x − c·p2 − d + e·u crossed from above, a parameter-dependent reset and parameter-dependent
constraints in both modes.  Each system goes the way a user's model goes: ``make_model`` →
``codegen.generate_source`` → an in-memory module → ``CompiledModel``
(:func:`sqp_robust.model.usermodel.compile_model`).  The planned duration of mode a is found by root
finding the guard along the nominal planned simulation, so the planned switch sits on the
guard.  Checked against central finite differences:

1. the planned simulation's tangents ∂x/∂z, ∂Θ/∂z (second-order sensitivities, through the
   eq. 13 reset) and the guard's ∂g/∂z, in the decision variables z = (inputs, δt);
2. Θ (before and after the switch, eq. 13) and ∂τ/∂p (eq. 15) against the *event-driven*
   replay (:func:`sqp_robust.analysis.montecarlo.replay`) perturbed in p, at fixed times away from the
   switch;
3. ∂c/∂z and ∂ρ/∂z of the tube-tightened path constraints (ellipsoid and box tubes).

Bounded for ``make test``: 15 examples per property, no deadline, derandomised (the same
examples every run) and no example database.  ``SQP_ROBUST_HYPOTHESIS=thorough`` runs 200
random examples per property instead (``pytest tests/simulation/test_property.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from scipy.optimize import brentq

from random_systems import (PROFILE, UncertaintySet, close, evaluate_input_tubes, gains_of,
                            sensitivity_of, systems, usable_plan, _require)
from fdcheck import central_differences as fd
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.tubes.path import evaluate_path_constraints

def path_constraints(model, traj, selected, delta, norm, derivatives):
    if UncertaintySet is not None:
        return evaluate_path_constraints(model, traj, selected,
                                         UncertaintySet(np.asarray(delta, float), norm),
                                         derivatives=derivatives)
    return evaluate_path_constraints(model, traj, selected, delta, norm,  # pragma: no cover
                                     derivatives=derivatives)


def near_kink(model, traj, selected, delta, norm, eps=1e-4):
    """Per selected constraint: points where the tube radius is within ``eps`` of a kink
    (there ρ's curvature ~ 1/ρ makes central differences inaccurate)."""
    out = []
    for mode_name, name in selected:
        mt = next(m for m in traj.modes if m.name == mode_name)
        mode = model.mode(mode_name)
        j = mode.constraint_names.index(name)
        N, P = mt.t.shape
        y = model.stack(mt.x.reshape(N * P, 2), np.repeat(mt.inputs, P, axis=0), traj.p,
                        mt.t.reshape(-1))
        jac = mode.constraints(y, 1).jac[:, j]
        pi_c = (np.einsum("na,nap->np", jac[:, model.x_slice],
                          mt.theta.reshape(N * P, 2, -1))
                + jac[:, model.p_slice] @ traj.sensitivity.p_select)
        if mt.theta_u is not None:
            pi_c = pi_c + np.einsum("na,nap->np", jac[:, model.u_slice],
                                    mt.theta_u.reshape(N * P, 1, -1))
        scaled = np.abs(pi_c * delta)
        if norm == "box":
            out.append(np.any((scaled > 0) & (scaled < eps), axis=1))
        else:
            rho = np.linalg.norm(scaled, axis=1)
            out.append((rho > 0) & (rho < eps))
    return out


# ---------------------------------------------------------------------------------------
# the properties

@settings(settings.get_profile(PROFILE))
@given(systems())
def test_tangents_and_second_order_sensitivities_match_fd(spec):
    """(1) ∂x/∂z, ∂Θ/∂z (incl. through eq. 13) and ∂g/∂z of the planned simulation."""
    model, layout, z, p = usable_plan(spec)
    x0 = np.array(dict(spec)["x0"])
    sens = sensitivity_of(spec)
    gains = gains_of(spec, layout)
    traj = simulate_plan(model, layout, x0, p, z, sensitivity=sens, tangents=True, gains=gains)

    def states(zz):
        tr = simulate_plan(model, layout, x0, p, zz)
        return np.concatenate([m.x.reshape(-1) for m in tr.modes] + [tr.final_x])

    def thetas(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        return np.concatenate([m.theta.reshape(-1) for m in tr.modes]
                              + [m.theta_u.reshape(-1) for m in tr.modes if gains])

    def guard(zz):
        return np.array([simulate_plan(model, layout, x0, p, zz).switches[0].guard])

    an_x = np.concatenate([m.x_z.reshape(-1, layout.n_z) for m in traj.modes]
                          + [traj.final_x_z])
    close(an_x, fd(states, z, 1e-6), 1e-6, 1e-7, "dx/dz")
    an_th = np.concatenate([m.theta_z.reshape(-1, layout.n_z) for m in traj.modes]
                           + [m.theta_u_z.reshape(-1, layout.n_z) for m in traj.modes if gains])
    close(an_th, fd(thetas, z, 1e-6), 1e-5, 1e-6, "dTheta/dz")
    close(traj.switches[0].guard_z, fd(guard, z, 1e-6)[0], 1e-6, 1e-7, "dg/dz")


@settings(settings.get_profile(PROFILE))
@given(systems())
def test_theta_matches_fd_of_the_event_driven_replay(spec):
    """(2) Θ before and after the switch (eq. 13) and ∂τ/∂p (eq. 15) against the replay."""
    check_theta_against_replay(spec)


# The closed-loop replay once sampled the new mode's law at the switch instant instead of the
# sub-step start the plan assumes (fixed in montecarlo._switch; regressions at the end).
CLOSED_LOOP_REPLAY_FIXED = True


def check_theta_against_replay(spec, assume=assume, closed_loop_known_bad=None):
    if closed_loop_known_bad is None:
        closed_loop_known_bad = not CLOSED_LOOP_REPLAY_FIXED
    if closed_loop_known_bad:
        assume(dict(spec)["feedback"] is None)
    model, layout, z, p = usable_plan(spec, assume)
    s = dict(spec)
    x0 = np.array(s["x0"])
    sens = sensitivity_of(spec)
    gains = gains_of(spec, layout)
    traj = simulate_plan(model, layout, x0, p, z, sensitivity=sens, gains=gains)
    inputs, dts = layout.unpack(z)
    h = 1e-5
    closed = {} if gains is None else dict(gains=tuple(gains),
                                           reference=tuple(m.x for m in traj.modes))

    def run(x_start, p_samples):
        rplan = ReplayPlan(layout.modes, layout.intervals, tuple(dts), tuple(inputs), x_start,
                           layout.substeps, **closed)
        return replay(model, rplan, p_samples, record=True, options=IntegratorOptions.plan_grid())

    # θ = (p[, x₀]): p perturbed as samples of one replay, x₀ by one replay per sign
    samples = np.array([p + sign * h * e for e in np.eye(2) for sign in (1.0, -1.0)])
    reps = [run(x0, np.vstack([p, samples]))]
    if sens.n_theta > 2:
        reps += [run(x0 + sign * h * e, p[None]) for e in np.eye(2) for sign in (1.0, -1.0)]
    rep = reps[0]
    assert rep.failure[0] is None, rep.failure[0]
    tau = layout.mode_boundaries(dts)[1]
    assert abs(rep.switch_times[0, 0] - tau) < 1e-9, (rep.switch_times[0, 0], tau)
    for i, mt in enumerate(traj.modes):
        recs = [r.modes[i] for r in reps]
        x = np.concatenate([r.x for r in recs])            # (1 + 2 n_θ, N, S+1, 2)
        in_mode = np.concatenate([r.in_mode for r in recs]).all(axis=0)
        # fixed times away from the switch (the perturbed switches move it by ~h·∂τ/∂θ),
        # where every replayed sample is in this mode
        ok = (np.abs(recs[0].t - tau) > 1e-3) & in_mode
        assert ok.any() or mt.name == "a"
        numeric = np.stack([(x[1 + 2 * j] - x[2 + 2 * j]) / (2 * h)
                            for j in range(sens.n_theta)], axis=-1)
        np.testing.assert_allclose(x[0][ok], mt.x[ok], rtol=1e-9, atol=1e-9)
        close(mt.theta[ok], numeric[ok], 1e-4, 1e-5, f"Theta in mode {mt.name}")
    switch = np.concatenate([r.switch_times[:, 0] for r in reps])
    dtau = (switch[1::2] - switch[2::2]) / (2 * h)
    close(traj.switches[0].dtau_dtheta, dtau, 1e-4, 1e-6, "dtau/dtheta (eq. 15)")


@pytest.mark.parametrize("norm", ["ellipsoid", "box"])
@settings(settings.get_profile(PROFILE))
@given(spec=systems())
def test_tube_value_and_radius_jacobians_match_fd(norm, spec):
    """(3) ∂c/∂z and ∂ρ/∂z of every constraint at every sub-step point of both modes."""
    model, layout, z, p = usable_plan(spec)
    x0 = np.array(dict(spec)["x0"])
    sens = sensitivity_of(spec)
    delta = np.array([0.1, 0.05, 0.02, 0.05])[:sens.n_theta]
    selected = [(m, c) for m in ("a", "b") for c in model.mode(m).constraint_names]

    gains = gains_of(spec, layout)

    def values(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        cons = path_constraints(model, tr, selected, delta, norm, "none")
        return np.concatenate([np.concatenate([c.value, c.radius]) for c in cons])

    traj = simulate_plan(model, layout, x0, p, z, sensitivity=sens, tangents=True, gains=gains)
    cons = path_constraints(model, traj, selected, delta, norm, "full")
    analytic = np.concatenate([np.concatenate([c.value_z, c.radius_z]) for c in cons])
    numeric = fd(values, z, 1e-6)
    # ρ is not differentiable where the tube vanishes (ellipsoid: Π_c D = 0; box: any
    # Π_c,i = 0).  Exactly zero is fine (central differences are symmetric there); points
    # close to such a kink are left out (found by this test: ρ ≈ 1e-20 right after a switch
    # onto a guard x = 0 with c ∝ x, where the analytic one-sided slope is correct but the
    # central difference sees |·|).
    keep = np.concatenate([np.concatenate([np.ones(c.value.size, bool), ~near])
                           for c, near in zip(cons, near_kink(model, traj, selected, delta,
                                                                norm))])
    analytic, numeric = analytic[keep], numeric[keep]
    close(analytic, numeric, 1e-5, 1e-6, f"d(c, rho)/dz ({norm})")
    if gains is None or evaluate_input_tubes is None:
        return
    # closed loop: the input tubes ρ_u = ‖Θ_u D‖ of the applied input u_ff + K(x_ref − x)
    uncertainty = UncertaintySet(np.asarray(delta, float), norm)

    def input_tubes(zz):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=sens, gains=gains)
        return np.concatenate([c.radius for c in evaluate_input_tubes(model, tr, uncertainty)])

    tubes = evaluate_input_tubes(model, traj, uncertainty, "full")
    analytic = np.concatenate([c.radius_z for c in tubes])
    numeric = fd(input_tubes, z, 1e-6)
    scaled = np.concatenate([np.abs(mt.theta_u[:, :-1].reshape(-1, sens.n_theta)) * delta
                             for mt in traj.modes])
    near = np.any((scaled > 0) & (scaled < 1e-4), axis=1) if norm == "box" else \
        (np.linalg.norm(scaled, axis=1) > 0) & (np.linalg.norm(scaled, axis=1) < 1e-4)
    close(analytic[~near], numeric[~near], 1e-5, 1e-6, f"d(rho_u)/dz ({norm})")


# ---------------------------------------------------------------------------------------
# regressions: bugs these properties found

# Found by test_theta_matches_fd_of_the_event_driven_replay (closed loop), shrunk: mode b's
# dynamics depend on the input (v̇ = 0.5 p1 u), the guard on p2, gains K random (seed 0).
CLOSED_LOOP_LATE_SWITCH = (
    ("accel_a", ((0, 0.0),)), ("accel_b", ((0, 0.5), (1, 0.0), (2, 0.0))), ("bias_b", 0.0),
    ("cons_a", ((0.0, ((0, 0.0),)), (0.0, ((0, 0.0),)))),
    ("cons_b", ((0.0, ((0, 0.0),)), (0.0, ((0, 0.0),)))), ("drift", 0.0), ("dt_b", 0.03125),
    ("feedback", 0), ("gravity", 3.0), ("guard", (0.125, 0.0, 0.0, 0.0)),
    ("initial_state", False), ("intervals", (2, 2)), ("p", (1.0, 1.0)),
    ("reset", (1.0, 0.0, 0.0, 0.0, 0.0)), ("substeps", 1), ("u_a", (0.0, 0.0, 0.0, 0.0)),
    ("u_b", (0.0, 0.0, 0.0, 0.0)), ("x0", (0.5, -1.0)))

# Regression (fixed): core: the closed-loop replay samples the new mode's tracking law at the
# switch instant τ' with the reference of the sub-step start t_s (montecarlo._switch), while the
# planned Θ (eq. 13 + Θ_u = −KΘ⁺) samples it at t_s; a sample switching late (τ' > t_s) gets an
# input off by K f (τ' − t_s), first order in Δp, held for the sub-step


def test_regression_closed_loop_theta_matches_replay_after_a_late_switch():
    check_theta_against_replay(CLOSED_LOOP_LATE_SWITCH, assume=_require,
                               closed_loop_known_bad=False)


def _slip_closed_loop_error(closed: bool) -> float:
    """max |Θ − FD(replay)| / max |FD| in stance for a SLIP plan touching down on the guard."""
    from sqp_robust.model.compiled import load_model

    model = load_model("slip_hopper")
    p, x0, N, S = np.array([1.0, 100.0]), np.array([0.5, 0.0]), 15, 4
    layout = PlanLayout(("flight", "stance"), (N, N), 1, S)

    def plan_z(dt):
        return layout.pack([np.full((N, 1), -5.0), np.full((N, 1), 10.0)], [dt, 0.04])

    dt_f = brentq(lambda d: simulate_plan(model, layout, x0, p, plan_z(d)).switches[0].guard,
                  0.005, 0.03, xtol=1e-16)
    z = plan_z(dt_f)
    inputs, dts = layout.unpack(z)
    gains = [np.broadcast_to(np.array([[-80.0, -8.0]]), (N, S, 1, 2)).copy()
             for _ in range(2)] if closed else None
    traj = simulate_plan(model, layout, x0, p, z, SensitivitySpec.parameters(2, 2), gains=gains)
    extra = {} if gains is None else dict(gains=tuple(gains),
                                          reference=tuple(m.x for m in traj.modes))
    rplan = ReplayPlan(layout.modes, layout.intervals, tuple(dts), tuple(inputs), x0, S,
                       **extra)
    h = np.array([1e-6, 1e-4])
    samples = np.array([p + sign * h[j] * np.eye(2)[j] for j in range(2) for sign in (1, -1)])
    stance = replay(model, rplan, samples, options=IntegratorOptions.plan_grid()).modes[1]
    ok = (stance.t > N * dt_f + 0.05) & stance.in_mode.all(axis=0)
    numeric = np.stack([(stance.x[2 * j] - stance.x[2 * j + 1]) / (2 * h[j]) for j in range(2)],
                       axis=-1)
    return float(np.abs(traj.modes[1].theta[ok] - numeric[ok]).max() / np.abs(numeric[ok]).max())


def test_slip_open_loop_theta_matches_replay_to_integration_accuracy():
    assert _slip_closed_loop_error(closed=False) < 1e-7


def test_regression_slip_closed_loop_theta_matches_replay():
    # measured: 3.2e-05 with the switch-instant sampling, 2.3e-09 with the proposed fix
    assert _slip_closed_loop_error(closed=True) < 1e-7
