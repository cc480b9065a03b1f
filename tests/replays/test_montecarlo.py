"""Monte Carlo replay (sqp_robust.analysis.montecarlo) against closed forms and the planned simulation."""

import json

import numpy as np
import pytest

from sqp_robust.compiled.model import load_model
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.analysis.coverage import coverage, plan_constraints
from sqp_robust.results.solve_result import as_solve_result
from sqp_robust.analysis.chunks import failure_counts
from sqp_robust.analysis.montecarlo import monte_carlo
from sqp_robust.replays.engine import replay
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan

G = 9.81
L0 = 0.25
DT_FLIGHT = np.sqrt(2 * (0.5 - L0) / G) / 15      # nominal touchdown exactly at the end of flight


# ---------------------------------------------------------------------------------------
# (a) sampling

P_N = np.array([1.0, 100.0, -3.0])
DELTA = np.array([0.1, 10.0, 0.5])


def _normalised_radius(p, p_n=P_N, delta=DELTA):
    return np.sqrt(np.sum(((p - p_n) / delta) ** 2, axis=1))


def test_ellipsoid_samples_fill_the_ellipsoid():
    p = sample_parameters(P_N, DELTA, 2000, "ellipsoid", seed=1)
    r = _normalised_radius(p)
    assert p.shape == (2000, 3)
    assert r.max() <= 1.0 + 1e-12 and r.max() > 0.95
    # uniform in a 3-ball: P(r ≤ ½) = 1/8
    assert abs(np.mean(r <= 0.5) - 0.125) < 0.03


def test_box_and_grid_samples():
    p = sample_parameters(P_N, DELTA, 500, "box", seed=2)
    assert np.all(np.abs(p - P_N) <= DELTA + 1e-12)
    assert np.abs(p - P_N).max(axis=0) @ (1 / DELTA) > 2.8      # reaches the corners' faces
    grid = sample_parameters(P_N, DELTA, 125, "grid")
    assert grid.shape == (125, 3) and len(np.unique(grid, axis=0)) == 125
    assert np.allclose(np.unique(grid[:, 2]), P_N[2] + DELTA[2] * np.linspace(-1, 1, 5))
    with pytest.raises(ValueError, match="n\\^3"):
        sample_parameters(P_N, DELTA, 100, "grid")
    with pytest.raises(ValueError, match="unknown sampling"):
        sample_parameters(P_N, DELTA, 10, "sobol")


def test_sampling_is_seeded_and_handles_certain_parameters():
    for sampling in ("ellipsoid", "box"):
        a = sample_parameters(P_N, DELTA, 50, sampling, seed=7)
        assert np.array_equal(a, sample_parameters(P_N, DELTA, 50, sampling, seed=7))
        assert not np.array_equal(a, sample_parameters(P_N, DELTA, 50, sampling, seed=8))
    delta = np.array([0.1, 0.0, 0.5])
    p = sample_parameters(P_N, delta, 1000, "ellipsoid", seed=3)
    assert np.all(p[:, 1] == P_N[1])
    r = np.sqrt(((p[:, 0] - 1.0) / 0.1) ** 2 + ((p[:, 2] + 3.0) / 0.5) ** 2)
    assert r.max() <= 1 + 1e-12 and r.max() > 0.95
    assert sample_parameters(P_N, delta, 16, "grid").shape == (16, 3)   # 4² over the uncertain


# ---------------------------------------------------------------------------------------
# (b) bouncing ball: replayed event times and states against the closed form

def _ball_plan(N=10):
    tau_n = np.sqrt(0.1)
    force = np.full((N, 1), 10.0)
    return ReplayPlan(("falling", "rising"), (N, N), (tau_n / N, (0.6 - tau_n) / N),
                      (force, force), [0.5, 0.0], substeps=4)


def test_ball_switch_times_and_final_state_match_the_closed_form():
    model = load_model("bouncing_ball")
    plan = _ball_plan()
    p = sample_parameters([1.0, 1.0, 0.0], [0.2, 0.05, 0.03], 40, "box", seed=4)
    rep = replay(model, plan, p, options=IntegratorOptions.rk4_grid())
    a = 10.0 * p[:, 0]
    tau = np.sqrt(2 * (0.5 - p[:, 2]) / a)
    assert np.abs(rep.switch_times[:, 0] - tau).max() < 1e-9
    t = 0.6
    x = p[:, 2] + p[:, 1] * a * tau * (t - tau) - a * (t - tau) ** 2 / 2
    xd = p[:, 1] * a * tau - a * (t - tau)
    assert abs(plan.mode_starts[-1] - t) < 1e-15
    assert np.abs(rep.final_x - np.stack([x, xd], axis=1)).max() < 1e-9
    assert not rep.failed.any() and np.all(rep.final_mode == 1)
    # the in_mode mask follows the actual mode, not the planned one
    early = tau < np.sqrt(0.1) - 1e-6
    assert early.any() and not rep.modes[0].in_mode[early, -1, -1].any()
    assert rep.modes[0].in_mode[~early, -1, -1].all()
    assert rep.modes[1].in_mode[:, rep.modes[1].t > tau.max()].all()


# ---------------------------------------------------------------------------------------
# (c) SLIP hopper

def _slip_plan(stance_u=10.0, dt_flight=DT_FLIGHT, dt_stance=0.05):
    problem = load_problem("slip_hopper")
    layout = PlanLayout(problem.mode_names, (15, 15), 1, problem.substeps)
    u_stance = np.broadcast_to(np.asarray(stance_u, dtype=float).reshape(-1, 1), (15, 1))
    z = layout.pack([np.zeros((15, 1)), u_stance], [dt_flight, dt_stance])
    return problem, layout, z, ReplayPlan.from_decision(problem, layout, z)


def _rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_slip_nominal_replay_reproduces_the_planned_simulation():
    problem, layout, z, plan = _slip_plan()
    model = problem.compiled_model()
    planned = simulate_plan(model, layout, problem.x0, problem.p_nominal, z)
    rep = replay(model, plan, problem.p_nominal[None], options=IntegratorOptions.rk4_grid())
    stance = rep.modes[1]
    assert stance.in_mode[0].reshape(-1)[1:].all()
    assert np.abs(stance.x[0] - planned.modes[1].x).max() < 1e-8
    assert np.allclose(stance.t, planned.modes[1].t, atol=1e-12)
    assert abs(rep.switch_times[0, 0] - 15 * DT_FLIGHT) < 1e-9
    assert rep.failure[0] != "missed_touchdown"
    assert plan.checks == (("stance", "z", "body_ground_contact"),
                           ("stance", "F_z", "foot_liftoff"))


def _constraint_at_failure(model, rep, b, u, column):
    """Re-simulate sample b from the last stance point before its failure to the failure time
    with one RK4 step, and evaluate stance constraint ``column`` there."""
    stance, mode = rep.modes[1], model.mode("stance")
    t_fail, p = rep.failure_time[b], rep.p[b]
    k = np.nonzero(stance.t.reshape(-1) <= t_fail)[0][-1]
    x_k, t_k = stance.x[b].reshape(-1, 2)[k], stance.t.reshape(-1)[k]
    assert 0 < t_fail - t_k < rep.plan.dts[1] / rep.plan.substeps
    assert stance.constraints[b, ..., column].reshape(-1)[k] >= 0
    x_fail = _rk4(lambda x: mode.dynamics(model.stack(x, u, p, 0.0))[0].value, x_k, t_fail - t_k)
    return mode.constraints(model.stack(x_fail, u, p, t_fail)).value[column]


def test_slip_liftoff_is_located_where_the_ground_force_crosses_zero():
    problem, _, _, plan = _slip_plan()
    model = problem.compiled_model()
    p = sample_parameters(problem.p_nominal, problem.delta_max, 5, "ellipsoid", seed=5)
    rep = replay(model, plan, p, options=IntegratorOptions.rk4_grid())
    assert list(rep.failure) == ["foot_liftoff"] * 5     # 10 N cannot hold the rebound
    for b in range(5):
        assert abs(_constraint_at_failure(model, rep, b, np.array([10.0]), 1)) < 1e-7


def test_slip_pull_at_touchdown_fails_at_the_touchdown_instant():
    problem, _, _, plan = _slip_plan(stance_u=-100.0)
    rep = replay(problem.compiled_model(), plan, problem.p_nominal[None], options=IntegratorOptions.rk4_grid())
    assert rep.failure[0] == "foot_liftoff"
    assert abs(rep.failure_time[0] - rep.switch_times[0, 0]) < 1e-15
    assert abs(rep.failure_time[0] - 15 * DT_FLIGHT) < 1e-9


def test_slip_ground_contact_and_missed_touchdown():
    problem, _, _, plan = _slip_plan(stance_u=0.0)          # no push: the body hits the ground
    model = problem.compiled_model()
    rep = replay(model, plan, problem.p_nominal[None], options=IntegratorOptions.rk4_grid())
    assert rep.failure[0] == "body_ground_contact"
    assert abs(_constraint_at_failure(model, rep, 0, np.array([0.0]), 0)) < 1e-9
    _, _, _, short = _slip_plan(dt_flight=0.002, dt_stance=0.002)   # ends in flight
    rep = replay(model, short, problem.p_nominal[None], options=IntegratorOptions.rk4_grid())
    assert rep.failure[0] == "missed_touchdown" and rep.final_mode[0] == 0
    assert rep.failure_time[0] == short.mode_starts[-1] and np.isnan(rep.switch_times[0, 0])


# ---------------------------------------------------------------------------------------
# (d) vectorisation is consistent

def test_batch_and_single_sample_replays_agree():
    problem, _, _, plan = _slip_plan(dt_stance=0.02)
    model = problem.compiled_model()
    p = sample_parameters(problem.p_nominal, 2 * problem.delta_max, 200, "box", seed=6)
    batch = replay(model, plan, p, options=IntegratorOptions.rk4_grid())
    assert set(batch.failure) == {None, "body_ground_contact", "foot_liftoff"}
    for b in (0, 17, 99, 123, 199):
        one = replay(model, plan, p[b:b + 1], options=IntegratorOptions.rk4_grid())
        assert one.failure[0] == batch.failure[b]
        np.testing.assert_allclose(one.failure_time, batch.failure_time[b:b + 1], atol=1e-12)
        np.testing.assert_allclose(one.switch_times, batch.switch_times[b:b + 1], atol=1e-12)
        np.testing.assert_allclose(one.final_x, batch.final_x[b:b + 1], atol=1e-12)
        np.testing.assert_allclose(one.modes[1].x[0], batch.modes[1].x[b], atol=1e-12)


# ---------------------------------------------------------------------------------------
# the Monte Carlo JSON

def _result_json(problem, layout, z):
    """A Result JSON (METHOD.md) of the plan z with first-order tube radii (eqs. 6–7)."""
    model = problem.compiled_model()
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z,
                         sensitivity=SensitivitySpec.parameters(model.n_x, model.n_p))
    modes, constraints = [], []
    for m in traj.modes:
        modes.append({"name": m.name, "dt": m.dt, "t": m.node_times.tolist(),
                      "x": m.nodes.tolist(), "u": m.inputs.tolist()})
        u = np.repeat(m.inputs[:, None], m.t.shape[1], axis=1)
        ev = model.mode(m.name).constraints(model.stack(m.x, u, problem.p_nominal, m.t), 1)
        pi_c = ev.jac[..., model.x_slice] @ m.theta + ev.jac[..., model.p_slice]
        radius = np.linalg.norm(pi_c * problem.delta_max, axis=-1)
        for j, name in enumerate(model.mode(m.name).constraint_names):
            value = ev.value[..., j].reshape(-1)
            constraints.append({"name": name, "mode": m.name, "t": m.t.reshape(-1).tolist(),
                                "value": value.tolist(),
                                "radius": radius[..., j].reshape(-1).tolist(),
                                "margin": (value - radius[..., j].reshape(-1)).tolist()})
    return {"status": "solved", "problem": problem.name, "robust": False, "modes": modes,
            "constraints": constraints}


def test_monte_carlo_json(capsys):
    problem, layout, z, plan = _slip_plan(stance_u=np.r_[np.full(5, 30.0), np.full(10, 10.0)])
    result = _result_json(problem, layout, z)
    mc = monte_carlo(problem, result, samples=30, seed=3, max_traces=4).to_json()
    json.dumps(mc, allow_nan=False)
    assert "30 ellipsoid samples" in capsys.readouterr().err
    # every label is always present, zero or not (issue 11)
    assert set(mc["failures"]) == {"body_ground_contact", "foot_liftoff", "missed_touchdown",
                                   "numerical"}
    assert sum(mc["failures"].values()) == mc["failed"] and mc["failure_rate"] == mc["failed"] / 30
    assert 0.5 < mc["coverage"] <= 1.0 and mc["time_s"] > 0
    assert len(mc["trials"]) == 4 and len(mc["trial_modes"]) == 2
    trial = mc["trials"][0]
    assert len(trial["modes"][1]["x"]) == len(mc["trial_modes"][1]["t"]) == 15 * 5
    assert set(trial["modes"][1]["constraints"]) == {"z", "F_z"}
    # the nominal replay is the plan itself: entirely inside its tube
    nominal = replay(problem.compiled_model(), ReplayPlan.from_result(result, problem),
                     problem.p_nominal[None], options=IntegratorOptions.rk4_grid())
    assert coverage(nominal, plan_constraints(as_solve_result(result, problem))) == 1.0
    assert failure_counts(nominal) == {"body_ground_contact": 0, "foot_liftoff": int(nominal.failed[0])}


def test_a_report_of_another_engine_reads_back_and_writes_what_it_read():
    """A MuJoCo Monte Carlo report (``"integrator": {"integrator": "mujoco", …}``) is a
    MonteCarloResult too: read back, its engine settings are written out unchanged."""
    import sqp_robust as sr
    from sqp_robust.analysis.montecarlo import MonteCarloResult

    problem = sr.load_problem("slip_hopper")
    data = sr.monte_carlo(problem, sr.solve(problem, "nominal"), samples=10, progress=False,
                          max_traces=0).to_json()
    data["integrator"] = {"integrator": "mujoco", "timestep": 5e-5, "contact": "coulomb"}
    again = MonteCarloResult.from_json(data).to_json()
    assert again["integrator"] == data["integrator"]
    assert again["failed"] == data["failed"] and again["samples"] == 10
