"""The built-in quadruped in MuJoCo against the project's dynamics (skipped without
the ``mujoco`` package, the ``validate`` extra)."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sqp_robust.analysis import mujoco_replay as mr  # noqa: E402
from sqp_robust.models import planar_quadruped as pq  # noqa: E402
from tests.model.test_impact_impulse import (IMPACT_ONLY, _plan_with_zero_guards,  # noqa: E402
                                       _quadruped_with)


def test_flight_accelerations_match_the_model():
    """MuJoCo's q̈ (its knee coordinate κ = β − α mapped back) against the model's at random
    states, inputs and parameters: equal up to the legs' 1e-9 kg."""
    rng = np.random.default_rng(4)
    n = 30
    x = np.array(pq.Q0 + pq.QDOT0) + np.concatenate(
        [rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-1.0, 1.0, (n, 7))], axis=1)
    u = rng.uniform(-2.0, 2.0, (n, 4))
    p = np.array(pq.NOMINAL_PARAMETERS) * (1 + rng.uniform(-0.3, 0.3, (n, 4)))
    assert mr.flight_acceleration_error(x, u, p) < 1e-7


def test_state_round_trip_and_touchdown_time_and_impact_slip():
    """A plan with zero guards: MuJoCo's front touchdown within 1e-4 s of the project's
    accurate replay; the guess's impacts leave their impulse cone (the NLP's impact rows are
    negative, tests/model/test_impact_impulse.py), and MuJoCo with Coulomb impacts reports a slip."""
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.replays.plan import ReplayPlan

    x = np.array(pq.Q0 + pq.QDOT0) + 0.1
    mj, data = mr.load()
    mr.set_state(data, x)
    np.testing.assert_allclose(mr.state_of(data), x, atol=1e-14)
    problem = _quadruped_with(IMPACT_ONLY)
    plan = ReplayPlan.from_decision(problem, plan_layout(problem), _plan_with_zero_guards(problem))
    errors = mr.switch_times_error(plan)
    assert abs(errors[0]) < 1e-4
    rep = mr.replay_in_mujoco(plan, problem.p_nominal[None], check_every=50)
    assert rep.failure[0] is not None and rep.failure[0].endswith("slip"), rep.failure


def test_foot_kinematics_match_mujoco():
    """The rollout's foot height and velocity along the floor (planar kinematics) against
    MuJoCo's site position and ``mj_jacSite`` @ qvel at random states."""
    from sqp_robust.analysis import mujoco_rollout as fr

    rng = np.random.default_rng(7)
    mj, data = mr.load()
    jac = np.zeros((3, mj.nv))
    for _ in range(20):
        x = np.array(pq.Q0 + pq.QDOT0) + rng.uniform(-0.5, 0.5, 14)
        mr.set_state(data, x)
        mujoco.mj_forward(mj, data)
        qvel_after = rng.uniform(-2.0, 2.0, mj.nv)
        height, speed = fr.foot_kinematics(data.qpos.copy(), qvel_after)
        for leg, name in enumerate(fr.FEET):
            site = mj.site(f"{name}_foot").id
            mujoco.mj_jacSite(mj, data, jac, None, site)
            assert abs(height[leg] - data.site_xpos[site][2]) < 1e-14
            assert abs(speed[leg] - jac[0] @ qvel_after) < 1e-13


def _zero_guard_plan():
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.replays.plan import ReplayPlan

    problem = _quadruped_with(IMPACT_ONLY)
    return problem, ReplayPlan.from_decision(problem, plan_layout(problem),
                                             _plan_with_zero_guards(problem))


@pytest.mark.parametrize("contact,stop,schedule", [("coulomb", True, "mode"),
                                                   ("sticking", True, "mode"),
                                                   ("coulomb", False, "mode"),
                                                   ("coulomb", True, "time")])
def test_rollout_replay_equals_the_step_loop(contact, stop, schedule):
    """The fast replay (``mujoco.rollout``, vectorised labels, segmented with the solver's
    warm start carried) against the step-by-step Python loop: the same label, failure time,
    touchdown times and impact impulses for every sample (benchmarks/comparisons/mujoco_replay.py
    --compare does the same on the solved plans, 50 samples each)."""
    from dataclasses import replace

    from sqp_robust.analysis import mujoco_rollout as fr
    from sqp_robust.analysis.mujoco_montecarlo import contact_settings
    from sqp_robust.analysis.sampling import sample_parameters

    problem, plan = _zero_guard_plan()
    P = sample_parameters(problem.p_nominal, problem.delta_max, 6, "ellipsoid", 3)
    settings = replace(contact_settings(contact, 5e-5), schedule=schedule)
    old = mr.replay_in_mujoco(plan, P, settings=settings, check_every=10, stop=stop)
    new = fr.replay_rollout(plan, P, settings=settings, check_every=10, stop=stop)
    assert any(f is not None for f in old.failure)
    assert list(new.failure) == list(old.failure)
    np.testing.assert_array_equal(new.failure_time, old.failure_time)
    np.testing.assert_array_equal(new.touchdowns, old.touchdowns)
    np.testing.assert_allclose(new.impulses, old.impulses, rtol=1e-12, atol=1e-15)


def test_segments_carry_the_warm_start(monkeypatch):
    """Rolled out in short segments (the solver's warm start carried from one to the next)
    and small batches the replay is the one of long segments and one batch."""
    from sqp_robust.analysis import mujoco_rollout as fr

    problem, plan = _zero_guard_plan()
    p = problem.p_nominal[None]
    p = np.vstack([p, p * 1.1, p * 0.9])
    long = fr.replay_rollout(plan, p, check_every=10, stop=False)
    monkeypatch.setattr(fr, "SEGMENT_STEPS", 70)
    monkeypatch.setattr(fr, "BATCH_SAMPLES", 2)             # and in batches of 2 samples
    short = fr.replay_rollout(plan, p, check_every=10, stop=False)
    assert list(short.failure) == list(long.failure)
    np.testing.assert_array_equal(short.touchdowns, long.touchdowns)
    np.testing.assert_array_equal(short.impulses, long.impulses)


@pytest.fixture(scope="module")
def quick_result(tmp_path_factory):
    """A one-iteration nominal solve of the built-in quadruped (a plan to replay, quickly)."""
    from sqp_robust.cli.main import main

    path = tmp_path_factory.mktemp("mj") / "quad.json"
    main(["solve", "planar_quadruped", "--formulation", "nominal", "--max-iterations", "1",
          "-q", "--out", str(path)])
    return path


def test_montecarlo_engine_mujoco_writes_the_monte_carlo_json(quick_result, tmp_path, capsys):
    import json

    from sqp_robust.analysis.montecarlo import monte_carlo
    from sqp_robust.cli.main import main

    out = tmp_path / "mc.json"
    assert main(["montecarlo", str(quick_result), "--engine", "mujoco", "--samples", "4",
                 "--mujoco-contact", "sticking", "--mujoco-timestep", "1e-4", "-q",
                 "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["engine"] == "mujoco"
    assert report["mujoco"]["contact"] == "sticking" and report["mujoco"]["timestep"] == 1e-4
    assert report["mujoco"]["force_ratio"] == pq.FRICTION
    assert report["failed"] == sum(report["failures"].values())
    assert len(report["failure_samples"]["index"]) == report["failed"]
    accurate = monte_carlo("planar_quadruped", json.loads(quick_result.read_text()),
                           samples=4, progress=False, self_check=False).to_json()
    for key in ("samples", "sampling", "seed", "failures", "failed", "failure_rate",
                "coverage", "time_s"):                      # METHOD.md's keys
        assert key in report
    missing = set(accurate) - set(report)                   # the accurate engine's keys
    assert not missing, missing
    assert report["parameters"] == accurate["parameters"]
    assert "MuJoCo (sticking impacts)" in capsys.readouterr().err


@pytest.mark.parametrize("extra,message", [
    (["--mujoco-timestep", "1e-5"], "--mujoco-timestep applies to --engine mujoco only"),
    (["--engine", "mujoco", "--mujoco-timestep", "1e-3"], "--mujoco-timestep must lie in"),
    (["--engine", "mujoco", "--mujoco-timestep", "nan"], "--mujoco-timestep must lie in"),
    (["--engine", "mujoco", "--mujoco-check-every", "0"], "--mujoco-check-every must be"),
    (["--engine", "mujoco", "--rtol", "1e-6"], "apply to the accurate engine"),
    (["--engine", "mujoco", "--workers", "2"], "runs in this process"),
    (["--engine", "mujoco", "--mujoco-contact", "soft"], "--mujoco-contact: invalid choice"),
])
def test_montecarlo_engine_mujoco_bad_input(quick_result, tmp_path, capsys, extra, message):
    from sqp_robust.cli.main import main

    out = tmp_path / "mc.json"
    out.write_text("keep")
    try:
        code = main(["montecarlo", str(quick_result), "--out", str(out), *extra])
    except SystemExit as exc:                                  # argparse's choices
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert out.read_text() == "keep"


def test_montecarlo_engine_mujoco_needs_an_mjcf_and_mujoco(tmp_path, capsys, monkeypatch):
    """A model without an MJCF (the SLIP) and a missing ``mujoco``: one line each, exit 2."""
    import sys

    from sqp_robust.cli.main import main

    result = tmp_path / "slip.json"
    main(["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", str(result)])
    capsys.readouterr()
    assert main(["montecarlo", str(result), "--engine", "mujoco", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no MJCF" in err[0] and "slip_hopper" in err[0], err
    monkeypatch.setitem(sys.modules, "mujoco", None)           # import mujoco fails
    assert main(["montecarlo", str(result), "--engine", "mujoco", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs the mujoco package" in err[0], err



def test_a_failed_sample_still_records_both_touchdowns():
    """``stop=False`` follows a sample past its first failure: both feet's touchdowns are
    recorded even when the front foot fails at every check before the rear lands (here: any
    speed along the floor is a slip)."""
    from sqp_robust.analysis import mujoco_rollout as fr

    problem, plan = _zero_guard_plan()
    strict = mr.ContactSettings(timestep=5e-5, slip_speed=0.0)
    rep = fr.replay_rollout(plan, problem.p_nominal[None], settings=strict, check_every=10,
                            stop=False)
    assert rep.failure[0] == "impact_slip", rep.failure
    assert np.isfinite(rep.touchdowns[0]).all(), rep.touchdowns
    assert rep.touchdowns[0, 0] < rep.touchdowns[0, 1]


def _per_mode_plan(flight_scale: float):
    """The zero-guard plan with one constant input per mode (0 in flight, the front legs'
    torques in front stance, the rear legs' in double stance), its flight planned
    ``flight_scale`` times as long (the double stance shortened by as much: the same
    horizon), without checks (the accurate replay goes on to the horizon's end)."""
    from dataclasses import replace

    problem, plan = _zero_guard_plan()
    flight, front, _ = np.diff(plan.mode_starts)
    durations = (flight * flight_scale, front, 0.03 + flight * (1.0 - flight_scale))
    inputs = (np.zeros(4), np.array([0.4, -0.4, 0.0, 0.0]), np.array([0.0, 0.0, 0.4, -0.4]))
    return problem, replace(
        plan, dts=tuple(d / n for d, n in zip(durations, plan.intervals)),
        inputs=tuple(np.tile(u, (n, 1)) for u, n in zip(inputs, plan.intervals)),
        checks=(), impacts=())


@pytest.mark.parametrize("flight_scale", [0.7, 1.3])
def test_inputs_follow_the_mode_the_robot_is_in(flight_scale):
    """PROBLEMS.md's input model: the touchdown later (flight planned 0.7 times as long) or
    earlier (1.3 times) than planned, the mode schedule gives each mode's inputs from the step
    its foot touches in MuJoCo: the touchdowns are the project's accurate replay's (which
    follows that model) to MuJoCo's step (at most 2 h: the contact found at a step's start,
    recorded at its end) and do not depend on the planned flight; the time schedule's differ
    by more than 0.1 ms.  The fast replay and the step loop agree sample for sample."""
    from dataclasses import replace

    from sqp_robust.analysis import mujoco_rollout as fr
    from sqp_robust.compiled.model import load_model
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions

    problem, plan = _per_mode_plan(flight_scale)
    p = problem.p_nominal[None]
    accurate = replay(load_model("planar_quadruped"), plan, p, record=False,
                      options=IntegratorOptions())
    assert not accurate.failed[0] and np.isfinite(accurate.switch_times[0]).all()
    h = 1e-5
    mode = mr.ContactSettings(timestep=h)
    by_mode = fr.replay_rollout(plan, p, settings=mode, stop=False)
    by_time = fr.replay_rollout(plan, p, settings=replace(mode, schedule="time"), stop=False)
    error = by_mode.touchdowns[0] - accurate.switch_times[0]
    assert np.all(np.abs(error) <= 2 * h), error
    assert np.max(np.abs(by_time.touchdowns[0] - accurate.switch_times[0])) > 1e-4
    _, planned = _per_mode_plan(1.0)
    as_planned = fr.replay_rollout(planned, p, settings=mode, stop=False)
    np.testing.assert_allclose(by_mode.touchdowns, as_planned.touchdowns, rtol=0, atol=1e-12)
    from sqp_robust.analysis.sampling import sample_parameters

    P = sample_parameters(problem.p_nominal, problem.delta_max, 3, "ellipsoid", 5)
    coarse = mr.ContactSettings(timestep=5e-5)
    old = mr.replay_in_mujoco(plan, P, settings=coarse, stop=False)
    new = fr.replay_rollout(plan, P, settings=coarse, stop=False)
    assert list(new.failure) == list(old.failure)
    np.testing.assert_array_equal(new.failure_time, old.failure_time)
    np.testing.assert_array_equal(new.touchdowns, old.touchdowns)
    np.testing.assert_allclose(new.impulses, old.impulses, rtol=1e-12, atol=1e-15)


def test_mode_schedule_needs_the_quadrupeds_modes():
    from dataclasses import replace

    _, plan = _zero_guard_plan()
    with pytest.raises(ValueError, match="knows the modes"):
        mr.input_schedules(replace(plan, modes=("flight", "hop", "double_stance")), 1e-4)
    with pytest.raises(ValueError, match="'mode' or 'time'"):
        mr.input_schedules(plan, 1e-4, "clock")
    times, inputs, switch = mr.input_schedules(plan, 1e-4, "time")
    assert inputs.shape[0] == 1 and switch == ()
    assert mr.input_schedules(plan, 1e-4)[2] == (0, 1)


def test_liftoff_height_still_counts_a_foot_that_leaves():
    """``liftoff_height``: the front leg driven up in front stance (hip −3, knee +3 N m) leaves
    the floor — ``front_liftoff`` with and without the threshold, with it once the foot is
    0.1 mm up (later, within 1 ms); the step loop and the fast replay agree with the
    threshold, here and at parameter samples of the zero-guard plan."""
    from dataclasses import replace

    from sqp_robust.analysis import mujoco_rollout as fr
    from sqp_robust.analysis.sampling import sample_parameters

    problem, plan = _per_mode_plan(1.0)
    inputs = list(plan.inputs)
    inputs[1] = np.tile([-3.0, 3.0, 0.0, 0.0], (plan.intervals[1], 1))
    plan = replace(plan, inputs=tuple(inputs))
    p = problem.p_nominal[None]
    settings = mr.ContactSettings(timestep=5e-5)
    raised = replace(settings, liftoff_height=1e-4)
    any_gap = fr.replay_rollout(plan, p, settings=settings)
    gap = fr.replay_rollout(plan, p, settings=raised)
    assert any_gap.failure[0] == gap.failure[0] == "front_liftoff"
    assert any_gap.failure_time[0] < gap.failure_time[0] < any_gap.failure_time[0] + 1e-3
    loop = mr.replay_in_mujoco(plan, p, settings=raised)
    assert loop.failure[0] == "front_liftoff" and loop.failure_time[0] == gap.failure_time[0]
    zero_problem, zero_plan = _zero_guard_plan()
    P = sample_parameters(zero_problem.p_nominal, zero_problem.delta_max, 4, "ellipsoid", 3)
    old = mr.replay_in_mujoco(zero_plan, P, settings=raised, stop=False)
    new = fr.replay_rollout(zero_plan, P, settings=raised, stop=False)
    assert list(new.failure) == list(old.failure)
    np.testing.assert_array_equal(new.failure_time, old.failure_time)
    np.testing.assert_array_equal(new.touchdowns, old.touchdowns)


@pytest.mark.parametrize("schedule", ["mode", "time"])
def test_liftoff_duration_ignores_flickers_and_counts_a_foot_that_leaves(schedule):
    """``liftoff_duration`` (4 steps of 5e-5 s): the zero-guard plan at impedance 0.99, whose
    front foot loses contact for a step while it slides (``front_liftoff`` at the first such
    check without the duration), is labelled by what follows (not ``front_liftoff``, later);
    the front leg driven up in front stance still lifts off, at most 1 ms after the first
    check without contact; the step loop (which steps singly to count the run) and the fast
    replay agree sample for sample."""
    from dataclasses import replace

    from sqp_robust.analysis import mujoco_rollout as fr
    from sqp_robust.analysis.sampling import sample_parameters

    problem, plan = _zero_guard_plan()
    P = sample_parameters(problem.p_nominal, problem.delta_max, 8, "ellipsoid", 3)
    any_gap = mr.ContactSettings(timestep=5e-5, impedance=0.99, schedule=schedule)
    lasting = replace(any_gap, liftoff_duration=2e-4)
    before = fr.replay_rollout(plan, P, settings=any_gap)
    after = fr.replay_rollout(plan, P, settings=lasting)
    assert list(before.failure) == ["front_liftoff"] * 8
    assert list(after.failure).count("front_liftoff") <= 1
    assert np.all(after.failure_time > before.failure_time)
    P, after = P[:2], fr.replay_rollout(plan, P[:2], settings=lasting)
    loop = mr.replay_in_mujoco(plan, P, settings=lasting)
    assert list(loop.failure) == list(after.failure)
    np.testing.assert_array_equal(loop.failure_time, after.failure_time)
    np.testing.assert_array_equal(loop.touchdowns, after.touchdowns)
    _, driven = _per_mode_plan(1.0)
    inputs = list(driven.inputs)
    inputs[1] = np.tile([-3.0, 3.0, 0.0, 0.0], (driven.intervals[1], 1))
    driven = replace(driven, inputs=tuple(inputs))
    p = problem.p_nominal[None]
    first = fr.replay_rollout(driven, p, settings=any_gap)
    late = fr.replay_rollout(driven, p, settings=lasting)
    assert first.failure[0] == late.failure[0] == "front_liftoff"
    assert first.failure_time[0] <= late.failure_time[0] < first.failure_time[0] + 1e-3
    loop = mr.replay_in_mujoco(driven, p, settings=lasting)
    assert loop.failure[0] == "front_liftoff" and loop.failure_time[0] == late.failure_time[0]
