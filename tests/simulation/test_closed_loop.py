"""Closed-loop tubes (feedback, input tubes, x₀ uncertainty) against finite differences
of the perturbed closed-loop simulation."""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.model.compiled import load_model
from sqp_robust.simulation.feedback import feedback_gains, lqr_gains
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.problem.description import FeedbackSpec
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.tubes.path import evaluate_input_tubes, evaluate_path_constraints

N, S = 6, 4


def slip_plan():
    model = load_model("slip_hopper")
    layout = PlanLayout(("flight", "stance"), (N, N), 1, S)
    dt_flight = np.sqrt(2 * (0.5 - 0.25 + 3.0 / 100.0) / 9.81) / N   # touchdown with u = −3
    z = layout.pack([np.full((N, 1), -3.0), np.linspace(5, 15, N)[:, None]], [dt_flight, 0.06])
    spec = FeedbackSpec("gain", gains=(("flight", np.array([[-40.0, -4.0]])),
                                       ("stance", np.array([[60.0, 6.0]]))))
    traj = simulate_plan(model, layout, [0.5, 0.0], model.nominal_parameters, z)
    return model, layout, z, feedback_gains(model, traj, spec, np.zeros(2))


@pytest.mark.parametrize("with_x0", [False, True])
def test_closed_loop_sensitivity_matches_perturbed_closed_loop_replay(with_x0):
    model, layout, z, gains = slip_plan()
    x0, p = np.array([0.5, 0.0]), model.nominal_parameters
    spec = (SensitivitySpec.with_initial_state if with_x0 else SensitivitySpec.parameters)(2, 2)
    traj = simulate_plan(model, layout, x0, p, z, sensitivity=spec, gains=gains)
    assert abs(traj.switches[0].guard) < 1e-12
    reference = [mt.x for mt in traj.modes]
    h = 1e-6
    cols = []
    for j in range(spec.n_theta):
        e = np.zeros(spec.n_theta)
        e[j] = h
        ps = np.stack([p + spec.p_select @ e, p - spec.p_select @ e])
        inputs, dts = layout.unpack(z)
        plan = ReplayPlan(layout.modes, layout.intervals, tuple(dts), tuple(inputs), x0, S,
                          gains=tuple(gains), reference=tuple(reference))
        x0s = np.stack([x0 + spec.theta0 @ e, x0 - spec.theta0 @ e])
        rep = replay(model, plan, ps, x0_samples=x0s, options=IntegratorOptions.plan_grid())
        cols.append([(rec.x[0] - rec.x[1]) / (2 * h) for rec in rep.modes])
    for i, mt in enumerate(traj.modes):
        fd = np.stack([c[i] for c in cols], axis=-1)            # (N, S+1, n_x, n_θ)
        far = np.abs(mt.t - traj.modes[0].t[-1, -1]) > 2 * mt.dt   # away from the switch
        np.testing.assert_allclose(mt.theta[far], fd[far], rtol=1e-4, atol=1e-4)
    # feedback changes the sensitivity: the open-loop one differs
    open_loop = simulate_plan(model, layout, x0, p, z, sensitivity=spec)
    assert np.abs(open_loop.modes[1].theta - traj.modes[1].theta).max() > 1e-2


def test_closed_loop_tangents_and_input_tubes_match_finite_differences():
    model, layout, z, gains = slip_plan()
    x0, p = np.array([0.5, 0.0]), model.nominal_parameters
    spec = SensitivitySpec.parameters(2, 2)
    unc = UncertaintySet(np.array([0.1, 10.0]))
    sel = [("stance", "z"), ("stance", "F_z"), ("flight", "foot_height")]

    def stacked(zz, derivs="none"):
        tr = simulate_plan(model, layout, x0, p, zz, sensitivity=spec, gains=gains,
                           tangents=derivs != "none")
        cons = evaluate_path_constraints(model, tr, sel, unc, derivs) + \
            evaluate_input_tubes(model, tr, unc, derivs)
        return cons

    analytic = np.concatenate([np.concatenate([c.value_z, c.radius_z])
                               for c in stacked(z, "full")])
    fd = []
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = 1e-6
        hi = np.concatenate([np.concatenate([c.value, c.radius]) for c in stacked(z + e)])
        lo = np.concatenate([np.concatenate([c.value, c.radius]) for c in stacked(z - e)])
        fd.append((hi - lo) / 2e-6)
    np.testing.assert_allclose(analytic, np.stack(fd, axis=1), rtol=1e-5, atol=1e-5)
    inputs = evaluate_input_tubes(model, simulate_plan(model, layout, x0, p, z, spec, gains=gains),
                                  unc)
    radius = {c.mode: c.radius for c in inputs}
    assert all(c.kind == "input" for c in inputs)
    assert radius["stance"].max() > 0          # the feedback passes the deviation to the input
    assert np.all(radius["flight"] == 0)       # flight does not depend on p: Π = 0 there


def test_lqr_gains_stabilise_the_stance_deviation():
    model, layout, z, _ = slip_plan()
    traj = simulate_plan(model, layout, [0.5, 0.0], model.nominal_parameters, z)
    spec = FeedbackSpec("lqr", np.array([100.0, 1.0]), np.array([0.01]))
    gains = lqr_gains(model, traj, spec, np.zeros(2))
    assert np.all(np.isfinite(gains[1])) and gains[1].shape == (N, S, 1, 2)
    assert np.allclose(gains[0], 0.0)                  # flight: the input does not act on ẋ
    assert np.median(gains[1][..., 0, 0]) > 0          # pushes up when below the reference
    spec_p = SensitivitySpec.parameters(2, 2)
    closed = simulate_plan(model, layout, [0.5, 0.0], model.nominal_parameters, z, spec_p,
                           gains=gains)
    open_ = simulate_plan(model, layout, [0.5, 0.0], model.nominal_parameters, z, spec_p)
    assert np.abs(closed.final_theta[0]).max() < np.abs(open_.final_theta[0]).max()


def test_closed_loop_robust_slip_is_cheaper_with_narrower_tubes_and_no_more_failures():
    open_loop, closed_loop = sr.load_problem("slip_hopper").first_order(), sr.load_problem("slip_closed_loop")
    results = {}
    for name, problem in (("open", open_loop), ("closed", closed_loop)):
        res = sr.solve(problem, "robust")
        assert res.status == "solved", res.message
        data = res.to_json()
        for c in data["constraints"]:
            assert min(c["margin"]) >= -1e-6, c["name"]
        mc = sr.monte_carlo(problem, data, samples=1000, seed=0, progress=False)
        radius = {c["name"]: np.mean(c["radius"]) for c in data["constraints"]}
        results[name] = (res.cost, radius, mc["failed"], mc["coverage"])
    (c_open, r_open, f_open, _), (c_closed, r_closed, f_closed, cov) = (results["open"],
                                                                        results["closed"])
    assert f_closed <= f_open
    assert c_closed < c_open
    assert r_closed["z"] < r_open["z"] and r_closed["F_z"] < r_open["F_z"]
    assert cov > 0.95


def test_replays_from_both_ellipsoids_stay_in_the_tubes_away_from_contact():
    base = sr.load_problem("slip_closed_loop").to_json()
    problem = sr.problem.problem_from_dict(
        {**base, "initial_state_uncertainty": {"delta_max": [0.01, 0.1]}})
    res = sr.solve(problem, "robust")
    assert res.status == "solved", res.message
    mc = sr.monte_carlo(problem, res.to_json(), samples=300, seed=0, progress=False)
    assert mc["failed"] == 0
    assert mc["coverage"] > 0.95
    assert all("x0" in trial for trial in mc["trials"])


@pytest.mark.parametrize("formulation", ["robust", "zero_order"])
def test_closed_loop_nlp_rows_match_finite_differences(formulation):
    """Closed-loop NLP rows (path constraints and input tubes) with fixed gains: their
    z-Jacobian is exact — with ∂ρ/∂z (robust) or with the radii frozen (zero_order)."""
    from sqp_robust.solver.nlp import PlanningNLP
    from sqp_robust.problem.layout import initial_guess

    problem = sr.load_problem("slip_closed_loop")
    nlp = PlanningNLP(problem, formulation)
    assert any(b.kind == "input" for b in nlp.structure.blocks)
    z = initial_guess(problem) + np.random.default_rng(3).normal(0, 0.01, nlp.layout.n_z)
    z[-2:] = [0.014, 0.045]
    gains = nlp.feedback_gains(z)
    ev = nlp.evaluate(z, gains, linearise=True)
    frozen = ev.radii if formulation == "zero_order" else None
    fd = np.stack([(nlp.evaluate(z + h, gains, frozen).tightened
                    - nlp.evaluate(z - h, gains, frozen).tightened) / 2e-6
                   for h in np.eye(z.size) * 1e-6], axis=1)
    np.testing.assert_allclose(ev.tightened_z, fd, rtol=1e-5, atol=1e-5)


def test_zero_order_closed_loop_solves():
    """zero_order with a time-varying LQR law (the input tubes off: see the README on their
    slow zero-order fixed point) converges to a plan between nominal and robust."""
    problem = sr.problem.problem_from_dict({**sr.load_problem("slip_closed_loop").to_json(),
                                            "input_tubes": False})
    zero_order = sr.solve(problem, "zero_order")
    robust = sr.solve(problem, "robust")
    assert zero_order.status == "solved" and robust.status == "solved", zero_order.message
    assert zero_order.iterations <= 15
    assert abs(zero_order.cost - robust.cost) < 0.05 * robust.cost
    for c in zero_order.constraints:      # the true radii at the zero-order fixed point
        assert np.all(c.value - c.radius >= -1e-3), c.name
