"""Model-predictive control on the true hybrid system (sqp_robust.control): the
segment replay the plant is made of, the shrinking horizon, and the closed loop against the
open-loop replay, on the SLIP."""

import numpy as np
import pytest

from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.control import (
    HeldPlan,
    PlanSolvers,
    advance,
    mpc,
    remaining_problem,
    replanning,
    resolve,
    shifted_guess,
)
from sqp_robust.problem.layout import decision_bounds
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan

ACCURATE = IntegratorOptions()


@pytest.fixture(scope="module")
def slip(solved):
    problem = load_problem("slip_hopper")
    return problem, solved("slip_hopper", "robust")


def weights(problem):
    return [m.input_weights for m in problem.modes]


def chained(model, plan, P, period):
    """The plan replayed period by period, each segment from the last one's end state/mode."""
    B = len(P)
    X, mode, fail = np.tile(plan.x0, (B, 1)), np.zeros(B, dtype=int), [None] * B
    switches = np.full((B, plan.n_modes - 1), np.nan)
    t, end = plan.mode_starts[0], plan.mode_starts[-1]
    while t < end - 1e-12:
        for b in range(B):
            if fail[b] is not None:
                continue
            run = replay(model, plan.segment(mode[b], t, t + period), P[b:b + 1],
                         record=False, x0_samples=X[b:b + 1], options=ACCURATE)
            for j, s in enumerate(run.switch_times[0]):
                if np.isfinite(s):
                    switches[b, mode[b] + j] = s
            X[b], fail[b] = run.final_x[0], run.failure[0]
            mode[b] += run.final_mode[0]
        t = min(t + period, end)
    return X, mode, switches, fail


def test_segments_chain_to_the_whole_replay(slip):
    """The whole accurate replay, cut into segments from measured states, is the replay: the
    same failures, switch times and end states (to the error control)."""
    problem, result = slip
    plan = ReplayPlan.from_result(result, problem)
    P = sample_parameters(problem.p_nominal, 2 * problem.delta_max, 8, seed=3)
    whole = replay(problem.compiled_model(), plan, P, record=False, options=ACCURATE)
    X, mode, switches, fail = chained(problem.compiled_model(), plan, P, 0.07)
    assert list(fail) == list(whole.failure)
    assert any(f is not None for f in fail) and any(f is None for f in fail)
    ok = whole.failure == None  # noqa: E711
    np.testing.assert_allclose(switches[ok], whole.switch_times[ok], atol=1e-7)
    np.testing.assert_allclose(X[ok], whole.final_x[ok], atol=1e-6)
    assert np.all(mode[ok] == plan.n_modes - 1)


def test_segment_window_is_checked(slip):
    problem, result = slip
    plan = ReplayPlan.from_result(result, problem)
    with pytest.raises(ValueError, match="window"):
        plan.segment(0, 0.5, 0.2)
    with pytest.raises(ValueError, match="first_mode"):
        plan.segment(2, 0.0, 0.1)
    with pytest.raises(ValueError, match="segment replay"):
        replay(problem.compiled_model(), plan.segment(0, 0.0, 0.1), problem.p_nominal[None],
               record=True, options=ACCURATE)
    # a window short of the horizon end: no missed-contact failure in flight
    run = replay(problem.compiled_model(), plan.segment(0, 0.0, 0.1), problem.p_nominal[None],
                 record=False, options=ACCURATE)
    assert run.failure[0] is None and run.final_mode[0] == 0


def test_whole_horizon_period_is_the_open_loop_replay(slip):
    """A closed loop with T ≥ the horizon never re-solves: sample for sample the open-loop
    replay (failures, their times and labels, switch times)."""
    problem, result = slip
    P = sample_parameters(problem.p_nominal, 3 * problem.delta_max, 12, seed=5)
    closed = mpc(problem, p_samples=P, period=10.0, initial=result)
    open_loop = replay(problem.compiled_model(), ReplayPlan.from_result(result, problem), P,
                       record=False, options=ACCURATE)
    assert [r.failure[0] if r.failed else None for r in closed.runs] == list(open_loop.failure)
    assert 0 < closed.failures < len(P)
    for b, run in enumerate(closed.runs):
        assert not run.periods
        np.testing.assert_array_equal(run.switch_times, open_loop.switch_times[b])
        if run.failed:
            assert run.failure[1] == open_loop.failure_time[b]
            assert run.failure[3] == open_loop.failure_constraint[b]
        else:
            np.testing.assert_array_equal(run.x[-1], open_loop.final_x[b])


def test_resolve_from_the_planned_state_converges_at_once(slip):
    """From the planned state in flight, the shifted plan is the remaining problem's solution:
    a warm-started full re-solve and an RTI step take one iteration (the step that shows
    convergence) and leave the plan as it is."""
    problem, result = slip
    held = HeldPlan.of(problem, 0, 0.0, result.z)
    model = problem.compiled_model()
    for t in (0.05, 0.15):
        step = advance(model, held, problem.p_nominal, problem.x0, 0, 0.0, t, ACCURATE,
                       weights(problem))
        assert step.mode == 0 and step.failure is None
        rem, z0 = replanning(problem, held, 0, t, t, step.x, held.replay_plan.dts[0])
        for rti in (False, True):
            out = resolve(PlanSolvers("robust", rti, result.backoff), rem, 0, z0)
            assert out.taken and out.status == "solved"
            assert out.iterations <= 1
            np.testing.assert_allclose(out.result.z, z0, atol=1e-6)


def test_reused_solver_is_a_fresh_one(slip):
    """``reuse``: the solver kept for a mode sequence, updated to a new state, δt bounds and
    time-consistent input weights (``SQPSolver.update``), re-solves bit for bit as a solver
    set up for that remaining problem does — in flight (both modes, the event-window,
    guard-crossing and transversality rows) and in stance."""
    problem, result = slip
    held = HeldPlan.of(problem, 0, 0.0, result.z)
    model = problem.compiled_model()
    kept = PlanSolvers("robust", False, result.backoff, reuse=True)
    outs = {0: [], 1: []}
    for t, p in ((0.04, problem.p_nominal), (0.1, 1.1 * problem.p_nominal),
                 (0.3, problem.p_nominal), (0.45, 1.1 * problem.p_nominal)):
        step = advance(model, held, p, problem.x0, 0, 0.0, t, ACCURATE, weights(problem))
        entered = step.switches[-1][1] if step.switches else 0.0
        rem, z0 = replanning(problem, held, step.mode, t, t - entered, step.x,
                             held.replay_plan.dts[step.mode])
        again = resolve(kept, rem, step.mode, z0)
        fresh = resolve(PlanSolvers("robust", False, result.backoff), rem, step.mode, z0)
        assert again.status == fresh.status == "solved"
        assert again.iterations == fresh.iterations
        np.testing.assert_array_equal(again.result.z, fresh.result.z)
        assert again.result.cost == fresh.result.cost
        outs[step.mode].append(again.result.z)
    assert sorted(kept._kept) == [0, 1]
    assert all(len(z) == 2 and not np.allclose(*z) for z in outs.values())


def test_reused_solvers_closed_loop_is_the_per_period_set_up_one(slip):
    """The closed loop (RTI every 20 ms, SLIP samples of the ×2 set) with one solver per
    remaining mode sequence is, sample for sample, the one that sets up a solver every
    period: every executed state, period record (but the times), failure and cost equal."""
    problem, result = slip
    P = sample_parameters(problem.p_nominal, 2 * problem.delta_max, 2, seed=2026)
    runs = [mpc(problem, p_samples=P, period=0.02, rti=True, initial=result, reuse=reuse)
            for reuse in (True, False)]

    def fields(run):
        data = run.to_json()
        for r in data["periods"]:
            del r["solve_s"], r["solve_cpu_s"]
        return data

    kept, fresh = ([fields(r) for r in res.runs] for res in runs)
    assert kept == fresh
    assert all(len(r["periods"]) > 10 for r in kept)
    assert {r["mode"] for r in kept[0]["periods"]} == {0, 1}


def test_remaining_problem_bounds_and_guess(slip):
    problem, result = slip
    same = remaining_problem(problem, 0, 0.0, problem.x0)
    assert [m.dt_bounds for m in same.modes] == [m.dt_bounds for m in problem.modes]
    rem = remaining_problem(problem, 1, 0.15, [0.2, -1.0], weight_scale=0.5)
    lo, hi = problem.modes[1].dt_bounds
    assert rem.mode_names == ("stance",) and len(rem.constraints) == 2
    assert rem.modes[0].dt_bounds == pytest.approx((max(lo - 0.01, 1e-4), hi - 0.01))
    np.testing.assert_allclose(rem.modes[0].input_weights, 0.5 * problem.modes[1].input_weights)
    held = HeldPlan.of(problem, 0, 0.0, result.z)
    z0 = shifted_guess(held, rem, 1, 0.4)
    lower, upper = decision_bounds(rem)
    assert z0.shape == lower.shape and np.all(z0 >= lower) and np.all(z0 <= upper)
    # the stance intervals cover what the held plan has left of stance
    assert z0[-1] * 15 == pytest.approx(held.end - 0.4)
    with pytest.raises(ValueError, match="x0"):
        remaining_problem(problem, 0, 0.0, [0.1])


def test_nominal_plant_follows_the_plan(slip):
    """At the nominal parameters the closed loop touches down when planned, takes every
    re-solve and does not fail; in the open-loop limit its end state is the plan's own
    prediction (RK4 on the plan grid, eq. 4) to the plan's discretisation error."""
    problem, result = slip
    run = mpc(problem, p_samples=[problem.p_nominal], period=0.05, initial=result).runs[0]
    assert not run.failed and run.periods and all(r.taken for r in run.periods)
    planned_touchdown = ReplayPlan.from_result(result, problem).mode_starts[1]
    np.testing.assert_allclose(run.switch_times, [planned_touchdown], atol=1e-6)
    assert run.mode[-1] == len(problem.modes) - 1
    whole = mpc(problem, p_samples=[problem.p_nominal], period=10.0, initial=result).runs[0]
    np.testing.assert_allclose(whole.x[-1], result.trajectory.final_x, atol=1e-4)


def test_failed_resolve_keeps_the_plan(slip):
    """A re-solve that is not taken (here: full re-solves capped at one iteration, which end
    ``max_iterations`` in stance) keeps the held plan: said in the log and in the record; the
    run goes on to the held plan's end under its inputs."""
    from sqp_robust.control import controller, run_sample

    problem, result = slip
    lines = []
    ctrl = controller(problem, result, rti=False, log=lines.append, max_iterations=1)
    p = 1.05 * problem.p_nominal
    run = run_sample(ctrl, p, 0.05)
    kept = [r for r in run.periods if not r.taken]
    assert kept and all(r.status == "max_iterations" and r.mode == 1 for r in kept)
    assert len(lines) == len(kept) and all("previous plan's inputs are kept" in s for s in lines)
    assert all(not r["taken"] for r in run.to_json()["periods"] if r["status"] != "solved")
    assert all(r.taken for r in run.periods if r.mode == 0)     # flight: solved at once
    # flight's re-solves leave the plan as it was: the held plan ends where the initial did
    assert not run.failed and run.t[-1] == pytest.approx(ctrl.initial.end, abs=1e-6)


def test_mpc_result_json(slip):
    problem, result = slip
    res = mpc(problem, samples=2, period=0.2, rti=True, initial=result, seed=1)
    data = res.to_json()
    assert data["schema_version"] and data["kind"] == "mpc" and data["rti"] is True
    assert len(data["samples"]) == 2
    periods = data["samples"][0]["periods"]
    assert periods and {"t", "mode", "solve_s", "iterations", "status", "taken"} <= set(periods[0])
    assert all(p["iterations"] <= 1 for p in periods)
    summary = data["summary"]
    lo, hi = summary["failure_probability"]["ci95"]
    assert 0.0 <= lo <= summary["failure_probability"]["estimate"] <= hi <= 1.0


def test_cli_mpc(tmp_path):
    """``sqp-robust mpc``: the result JSON written atomically, one line per sample and a
    summary on stderr; bad options exit 2 with one line and leave an existing output as it
    was."""
    from cli_runner import run

    out = tmp_path / "mpc.json"
    code, stdout, stderr = run(["mpc", "slip_hopper", "--samples", "2", "--period", "0.3",
                                "--rti", "--out", out])
    assert code == 0, stderr
    import json

    data = json.loads(out.read_text())
    assert data["kind"] == "mpc" and len(data["samples"]) == 2 and data["schema_version"]
    assert "sample 2/2" in stderr and "failed, 95 % CI" in stderr
    before = out.read_bytes()
    for bad, field in ((["--samples", "0"], "--samples"), (["--period", "nan"], "--period"),
                       (["--scale", "-1"], "--scale"), (["--seed", "-3"], "--seed")):
        code, _, stderr = run(["mpc", "slip_hopper", *bad, "--out", out])
        assert code == 2 and field in stderr and len(stderr.strip().splitlines()) == 1
        assert "Traceback" not in stderr
    assert out.read_bytes() == before


def _stance_replanning(problem, result, t=0.3, scale=1.05):
    """The remaining problem and warm start at t in the SLIP's run at parameters × scale
    (in stance by t = 0.3 s)."""
    held = HeldPlan.of(problem, 0, 0.0, result.z)
    model = problem.compiled_model()
    step = advance(model, held, scale * problem.p_nominal, problem.x0, 0, 0.0, t, ACCURATE,
                   weights(problem))
    assert step.failure is None
    entered = step.switches[-1][1] if step.switches else 0.0
    rem, z0 = replanning(problem, held, step.mode, t, t - entered, step.x,
                         held.replay_plan.dts[step.mode])
    return rem, step.mode, z0


def test_rti_takes_the_full_qp_step(slip):
    """The RTI (as acados') takes the QP's full step: where the 2026-12-24 RTI's line search
    accepted α = 1 without a correction, the two plans are the same; the full step is said in
    the record."""
    problem, result = slip
    rem, mode, z0 = _stance_replanning(problem, result)
    full = resolve(PlanSolvers("robust", True, result.backoff), rem, mode, z0)
    searched = resolve(PlanSolvers("robust", True, result.backoff, rti_line_search=True),
                       rem, mode, z0)
    record = searched.result.history[0]
    assert record.alpha == 1.0 and not record.second_order_correction
    assert full.taken and full.rti_step == "full" and not full.note
    assert searched.rti_step == ""
    assert np.max(np.abs(full.result.z - z0)) > 1e-6          # a real step
    np.testing.assert_allclose(full.result.z, searched.result.z, rtol=0, atol=1e-12)
    assert full.result.cost == pytest.approx(searched.result.cost, rel=1e-12)


def test_rti_safeguard_scales_each_row():
    """The safeguard measures each row's violation in the merit function's row scale: a
    force row (Jacobian norm 500 over the variables' ranges) violated by 0.075 N does not
    fall back; the same violation on a row of scale 1, a huge violation and a non-finite
    one do — unless (not for the non-finite) it is a small remainder of the QP's predicted
    change of the rows (the linear model holds: the next period's QP repairs it)."""
    from types import SimpleNamespace

    from sqp_robust.control import rti
    from sqp_robust.solver.records import Scaling

    scaling = Scaling(np.ones(3), 1.0, np.array([1.0, 1.0]), np.array([1.0, 1.0 / 500.0]))

    def values(guards, tightened):
        return SimpleNamespace(guards=np.array(guards), tightened=np.array(tightened))

    warm = rti.scaled_violation(values([0.0, 0.0], [0.1, 0.0]), scaling)
    assert warm == 0.0
    force = rti.scaled_violation(values([1e-5, 0.0], [0.2, -0.075]), scaling)
    assert force == pytest.approx(1.5e-4) and not rti.explodes(warm, force)
    plain = rti.scaled_violation(values([0.0, 0.0], [-0.075, 0.0]), scaling)
    assert plain == pytest.approx(0.075) and rti.explodes(warm, plain)
    huge = rti.scaled_violation(values([0.0, 0.0], [0.0, -5e6]), scaling)
    assert rti.explodes(warm, huge)
    guard = rti.scaled_violation(values([-2e-3, 0.0], [0.0, 0.0]), scaling)
    assert guard == pytest.approx(2e-3) and rti.explodes(warm, guard)
    for nan in ([float("nan"), 0.0], [0.0, 0.0]), ([0.0, 0.0], [0.0, float("nan")]):
        assert rti.explodes(warm, rti.scaled_violation(values(*nan), scaling))
    # the linear-model test: a step that moved the rows by 0.3 (scaled) keeps a remainder
    # below half of it; one whose violation is larger than half the predicted change, or
    # non-finite, explodes however far it moved
    step = SimpleNamespace(A_eq=np.array([[1.0, 0.0, 0.0]]), d=np.array([0.1, -0.3, 0.2]),
                           A_in=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    moved = rti.predicted_change(step)
    assert moved == pytest.approx(0.3)
    assert not rti.explodes(warm, plain, moved) and not rti.explodes(warm, 0.15, moved)
    assert rti.explodes(warm, 0.151, moved) and rti.explodes(warm, float("nan"), 1e9)
    empty = Scaling(np.ones(3), 1.0, np.zeros(0), np.zeros(0))
    assert rti.scaled_violation(values([], []), empty) == 0.0


def test_rti_safeguard_falls_back_to_the_line_search(slip, monkeypatch):
    """A full step whose violation 'explodes' (here every step: the test replaced) is not
    taken: the line search's step is, and the period's record and the log
    say so."""
    from sqp_robust.control import controller, rti, run_sample

    assert rti.explodes(1e-6, float("nan")) and rti.explodes(1e-6, 1.0)
    assert not rti.explodes(1e-6, 5e-4) and not rti.explodes(1e-2, 5e-2)
    problem, result = slip
    rem, mode, z0 = _stance_replanning(problem, result)
    searched = resolve(PlanSolvers("robust", True, result.backoff, rti_line_search=True),
                       rem, mode, z0)
    monkeypatch.setattr(rti, "explodes", lambda *args: True)
    out = resolve(PlanSolvers("robust", True, result.backoff), rem, mode, z0)
    assert out.taken and out.rti_step == "line_search" and "line search's step" in out.note
    np.testing.assert_allclose(out.result.z, searched.result.z, rtol=0, atol=1e-12)
    lines = []
    ctrl = controller(problem, result, rti=True, log=lines.append)
    run = run_sample(ctrl, 1.05 * problem.p_nominal, 0.1)
    assert run.periods and all(r.rti_step == "line_search" for r in run.periods)
    assert all(p["rti_step"] == "line_search" and p["note"] for p in run.to_json()["periods"])
    assert len([s for s in lines if "RTI at t=" in s]) == len(run.periods)
