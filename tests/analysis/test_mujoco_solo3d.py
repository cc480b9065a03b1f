"""Solo-12 in 3-D in MuJoCo against the project's 3-D dynamics (issue 35, item 6; skipped
without the ``mujoco`` package, the ``validate`` extra): the coordinate maps, the flight
accelerations, the feet's kinematics, the 4-foot stance and plastic impacts."""

from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sqp_robust.analysis import mujoco_solo3d as ms  # noqa: E402
from sqp_robust.analysis import mujoco_solo3d_checks as mc  # noqa: E402
from sqp_robust.compiled.rigid3d.contact import RigidBodyDynamics  # noqa: E402
from sqp_robust.compiled.rigid3d.impact import plastic_impact  # noqa: E402
from sqp_robust.model import read_urdf  # noqa: E402
from tests.rigid3d_cases import SOLO_POINTS, SOLO_UNCERTAIN, solo  # noqa: E402
from tests.urdf_cases import SOLO_URDF  # noqa: E402

FEET = (0, 1, 2, 3)


def _robot(**contact):
    tree, _ = solo()
    return ms.load_robot(read_urdf(SOLO_URDF), tree.coordinates, SOLO_POINTS, SOLO_UNCERTAIN,
                         contact=ms.Contact3d(**contact))


def _random_flight(rng, tree):
    q = rng.uniform(-np.pi, np.pi, 18)
    q[:3], q[4] = rng.uniform(-1, 1, 3), rng.uniform(-1.4, 1.4)
    p = np.array(tree.nominal_parameters) * (1 + rng.uniform(-0.3, 0.3, 4))
    p[3] = rng.uniform(-0.1, 0.1)
    return q, rng.uniform(-3, 3, 18), rng.uniform(-2, 2, 12), p


def _standing(rng, tree, fns):
    """A state with the four feet on the floor, not moving, whose KKT forces MuJoCo can give
    (normal > 0.5 N, inside μ = 10)."""
    rb = RigidBodyDynamics(fns)
    stand = np.zeros(18)
    stand[2] = 0.25
    stand[7::3] = (0.8, 0.8, -0.8, -0.8)
    stand[8::3] = (-1.6, -1.6, 1.6, 1.6)
    while True:
        q = stand + rng.uniform(-0.2, 0.2, 18)
        q[:2], q[3] = rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)
        p = np.array(tree.nominal_parameters) * (1 + rng.uniform(-0.3, 0.3, 4))
        p[3] = rng.uniform(-0.1, 0.1)
        q = mc.feet_on_floor(fns, q, FEET, p[3])
        v = mc.still_feet(fns, q, rng.uniform(-0.3, 0.3, 18), FEET)
        u = rng.uniform(-0.3, 0.3, 12)
        lam = rb.constrained(q, v, u, p, FEET).forces.reshape(4, 3)
        if lam[:, 2].min() > 0.5 and (np.hypot(lam[:, 0], lam[:, 1]) / lam[:, 2]).max() < 2:
            return np.concatenate([q, v]), u, p


def test_coordinate_maps_against_mujocos_own_differences():
    """(q, q̇) → (qpos, qvel) → back is the identity; MuJoCo's ``mj_differentiatePos`` of the
    mapped positions along q̇ gives the mapped qvel, and the difference quotient of the mapped
    qvel along (q̇, q̈) the mapped qacc (central differences, step 1e-6)."""
    rng = np.random.default_rng(3)
    mj = _robot().mj
    eps = 1e-6
    for _ in range(20):
        q, v, a = rng.uniform(-1.2, 1.2, 18), rng.uniform(-2, 2, 18), rng.uniform(-5, 5, 18)
        qpos, qvel = ms.to_mujoco(q, v)
        back_q, back_v = ms.from_mujoco(qpos, qvel)
        np.testing.assert_allclose(back_q, q, atol=1e-13)
        np.testing.assert_allclose(back_v, v, atol=1e-12)
        plus, _ = ms.to_mujoco(q + eps * v, v)
        minus, _ = ms.to_mujoco(q - eps * v, v)
        diff = np.zeros(mj.nv)
        mujoco.mj_differentiatePos(mj, diff, 2 * eps, minus, plus)
        np.testing.assert_allclose(diff, qvel, atol=1e-8)
        _, v_plus = ms.to_mujoco(q + eps * v, v + eps * a)
        _, v_minus = ms.to_mujoco(q - eps * v, v - eps * a)
        acc = ms.acceleration_to_mujoco(q, v, a)
        np.testing.assert_allclose((v_plus - v_minus) / (2 * eps), acc, atol=1e-7)
        np.testing.assert_allclose(ms.acceleration_from_mujoco(q, v, acc), a, atol=1e-11)


def test_feet_and_flight_accelerations_match_the_project_at_50_random_states():
    """The foot sites (position, ``mj_jacSite`` · qvel) against the project's point functions,
    and MuJoCo's q̈ (contact off) against the project's at 50 random states, inputs and
    parameters: 1e-9 relative (the payload's 1e-12 kg m² inertia the only difference)."""
    tree, fns = solo()
    robot, rb = _robot(), RigidBodyDynamics(fns)
    rng = np.random.default_rng(0)
    jac = np.zeros((3, robot.mj.nv))
    states, inputs, params = [], [], []
    for _ in range(50):
        q, v, u, p = _random_flight(rng, tree)
        states.append(np.concatenate([q, v]))
        inputs.append(u)
        params.append(p)
        robot.set_parameters(p)
        robot.set_state(q, v)
        mujoco.mj_forward(robot.mj, robot.data)
        for i, site in enumerate(robot.sites):
            assert np.abs(robot.data.site_xpos[site] - fns.point_positions(q)[i]).max() < 1e-13
            mujoco.mj_jacSite(robot.mj, robot.data, jac, None, site)
            speed = fns.point_jacobians(q)[i] @ v
            assert np.abs(jac @ robot.data.qvel - speed).max() < 1e-12
    assert mc.flight_acceleration_error(robot, rb, states, inputs, params) < 1e-9


def test_four_foot_stance_approaches_the_kkt_solution_as_the_contact_hardens():
    """q̈ and the contact forces with the four feet held: MuJoCo's soft contact gives the KKT
    solution up to (1 − d)/d (d the impedance) and the foot sphere's radius (the contact point
    is r below the project's foot point and the sphere rolls): at d = 0.9999, r = 1e-7 m within
    1e-2 (q̈) and 2e-3 (forces) relative; at d = 0.95, r = 1 mm about 50 times farther."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    rng = np.random.default_rng(1)
    cases = [_standing(rng, tree, fns) for _ in range(6)]
    errors = {}
    for d, r in ((0.95, 1e-3), (0.9999, 1e-7)):
        robot = _robot(impedance=d, foot_radius=r, friction=10.0)
        robot.mj.opt.tolerance, robot.mj.opt.iterations = 1e-14, 200
        errors[d] = mc.stance_errors(robot, rb, *zip(*cases), FEET, 3)
    hard, soft = errors[0.9999], errors[0.95]
    assert hard[0] < 1e-2 and hard[1] < 2e-3, errors
    assert soft[0] > 10 * hard[0] and soft[1] > 10 * hard[1], errors


@pytest.mark.parametrize("contacts", [(0,), (0, 2), FEET])
def test_compliant_impact_impulse_matches_the_plastic_impact(contacts):
    """A foot (two, four) arriving at 1 m/s with lateral and yaw motion: MuJoCo's impulse over
    2 ms (time constant 2e-4 s, sticking friction, gravity off) against the plastic impact's Λ
    (PROBLEMS.md's reset in 3-D) within 1 % of |Λ|, 0.5 % with 1e-6 m spheres."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    p = np.array(tree.nominal_parameters)
    q = np.zeros(18)
    q[2], q[4], q[5] = 0.25, 0.15 * (len(contacts) == 1), -0.2 * (len(contacts) < 4)
    q[7::3], q[8::3] = (0.8, 0.8, -0.8, -0.8), (-1.6, -1.6, 1.6, 1.6)
    q = mc.feet_on_floor(fns, q, contacts, p[3])
    others = [i for i in FEET if i not in contacts]
    assert (fns.point_positions(q)[others, 2] > 1e-3).all()
    v = np.zeros(18)
    v[:4] = (0.4, 0.3, -1.0, 0.5)
    plastic = plastic_impact(rb, q, v, p, contacts).impulses.reshape(-1, 3)
    assert (plastic[:, 2] > 0).all()
    for radius, tol in ((1e-3, 1e-2), (1e-6, 5e-3)):
        robot = _robot(timestep=1e-5, friction=10.0, foot_radius=radius)
        got = mc.impact_impulses(robot, q, v, p, contacts, 2e-3)
        assert np.abs(got - plastic).max() < tol * np.abs(plastic).max(), (got, plastic)


@pytest.fixture(scope="module")
def landing():
    """examples/solo12_3d.py compiled, and its robot in MuJoCo with the same joint law."""
    import sympy as sp

    from sqp_robust.compiled.rigid3d.tree import BASE_NAMES
    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.model import LinkMass, Parameter, Payload
    from tests.urdf_cases import ROOT

    model = load_model_file(ROOT / "examples" / "solo12_3d.py")
    uncertain = [LinkMass("base_link", "m_base"),
                 Payload("base_link", "m_payload", at=(0.05, sp.Symbol("y_payload"), 0.04),
                         nominal=0.3),
                 Parameter("y_payload", nominal=0.04), Parameter("h")]
    assert tuple(model.parameter_names) == tuple(str(s.symbol) for s in uncertain)
    robot = read_urdf(SOLO_URDF)
    joints = [j.name for j in robot.tree_order() if j.movable]
    stand = {f"{leg}_{j}": v for leg in ("FL", "FR", "HL", "HR")
             for j, v in (("HAA", 0.0), ("HFE", 0.8 if leg[0] == "F" else -0.8),
                          ("KFE", -1.6 if leg[0] == "F" else 1.6))}
    law = ms.JointLaw(3.0, 0.15, tuple(stand[j] for j in joints))
    points = tuple((f"{leg}_FOOT", (0.0, 0.0, 0.0)) for leg in ("FL", "FR", "HL", "HR"))
    return model, robot, BASE_NAMES + tuple(joints), points, law, uncertain


def test_the_landing_models_flight_with_its_joint_law_matches_mujoco(landing):
    """The compiled model's flight mode (τ = u − 3 (q − q_stand) − 0.15 q̇, the payload's
    lateral position a parameter) against MuJoCo's actuators at 30 random states."""
    model, robot, coordinates, points, law, uncertain = landing
    rng = np.random.default_rng(2)
    X = np.concatenate([rng.uniform(-1, 1, (30, 18)), rng.uniform(-3, 3, (30, 18))], axis=1)
    U = rng.uniform(-2, 2, (30, 12))
    P = np.asarray(model.nominal_parameters) + rng.uniform(-1, 1, (30, 4)) * (0.15, 0.2, 0.02, 0.02)
    rob = ms.load_robot(robot, coordinates, points, uncertain, law)
    assert mc.model_flight_error(model, rob, X, U, P) < 1e-9


def test_touchdown_times_of_a_plan_match_the_accurate_replay(landing):
    """A hand-made plan of the landing's modes (zero feed-forward: the PD hold), nominal
    parameters: MuJoCo's (1e-5 s) first contact of FL, FR, HL within 2e-5 s of the accurate
    replay's switch times."""
    from sqp_robust.analysis import mujoco_replay3d as mr3
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan

    model, robot, coordinates, points, law, uncertain = landing
    q0 = np.concatenate([[0, 0, 0.28, 0, 0.08, -0.05], law.rest])
    v0 = np.zeros(18)
    v0[:4] = (0.3, 0.2, -0.5, 0.5)
    n = (5, 2, 2, 5)
    plan = ReplayPlan(("flight", "FL", "FL_FR", "FL_FR_HL"), n, (0.02, 0.01, 0.01, 0.02),
                      tuple(np.zeros((k, 12)) for k in n), np.concatenate([q0, v0]))
    p = np.asarray(model.nominal_parameters)
    ours = replay(model, plan, p[None], record=False, options=IntegratorOptions()).switch_times[0]
    settings = mr3.Replay3dSettings(contact=ms.Contact3d(timestep=1e-5, friction=0.6))
    rob = mr3.load_replay_robot(robot, coordinates, points, uncertain, law, settings)
    theirs = mr3.replay_3d(rob, plan, (0, 1, 2, None), p[None], settings=settings).touchdowns[0]
    assert np.all(np.diff(ours) > 0.01)
    np.testing.assert_allclose(theirs[:3], ours, atol=2e-5)
    assert not theirs[3] <= ours[-1]          # HR (held up) not before the tripod
    # the states (Replay3d.x_at): at t = 0 the plan's x0 (the coordinate maps), at the last
    # recorded flight point before FL's touchdown the accurate replay's state
    flight = replay(model, plan, p[None], record=True, options=IntegratorOptions()).modes[0]
    k = np.flatnonzero((flight.in_mode[0] & (flight.t < ours[0] - 1e-9)).reshape(-1))[-1]
    t_before = float(flight.t.reshape(-1)[k])
    at = mr3.replay_3d(rob, plan, (0, 1, 2, None), p[None], settings=settings,
                       times=[0.0, t_before]).x_at[0]
    np.testing.assert_allclose(at[0], plan.x0, rtol=0, atol=1e-12)
    before = flight.x[0].reshape(-1, 36)[k]     # measured: 2.2e-6 (q), 2.0e-7 (q̇) at 45 ms
    np.testing.assert_allclose(at[1], before, rtol=0, atol=1e-5)   # MuJoCo's 1e-5 s steps


def _hold_plan(law, inputs=(0.0, 0.0, 0.0, 0.0), flight=(5, 0.02), last=0.02):
    """The hand plan of the landing's modes, mode m's inputs all ``inputs[m]``, the flight
    ``flight`` = (intervals, dt), the tripod's 5 intervals ``last`` long."""
    from sqp_robust.replays.plan import ReplayPlan

    q0 = np.concatenate([[0, 0, 0.28, 0, 0.08, -0.05], law.rest])
    v0 = np.zeros(18)
    v0[:4] = (0.3, 0.2, -0.5, 0.5)
    n = (flight[0], 2, 2, 5)
    return ReplayPlan(("flight", "FL", "FL_FR", "FL_FR_HL"), n, (flight[1], 0.01, 0.01, last),
                      tuple(np.full((k, 12), u) for k, u in zip(n, inputs)),
                      np.concatenate([q0, v0]))


def test_inputs_follow_the_mode_the_robot_is_in(landing):
    """PROBLEMS.md's input model: a mode entered before its planned start uses its inputs
    from then on.  FL lands at about 0.058 s, the plan's flight lasts 0.1 s: with the flight's
    input 0 and 0.5 N m after it, the mode schedule is the time schedule of the plan whose
    flight ends at MuJoCo's FL touchdown (the same horizon: its FR and HL touchdowns, its
    final state), and the
    time schedule of the 0.1 s plan (the flight's input to 0.1 s) is not."""
    from sqp_robust.analysis import mujoco_replay3d as mr3

    model, robot, coordinates, points, law, uncertain = landing
    p = np.asarray(model.nominal_parameters)
    settings = mr3.Replay3dSettings(contact=ms.Contact3d(timestep=5e-5, friction=0.6))
    rob = mr3.load_replay_robot(robot, coordinates, points, uncertain, law, settings)
    rank = (0, 1, 2, None)

    def run(plan, schedule):
        return mr3.replay_3d(rob, plan, rank, p[None], settings=replace(settings,
                                                                        schedule=schedule))

    pushed = (0.0, 0.5, 0.5, 0.5)
    by_mode, by_time = run(_hold_plan(law, pushed), "mode"), run(_hold_plan(law, pushed), "time")
    t_fl = by_mode.touchdowns[0, 0]
    assert t_fl < 0.1 - 0.03 and t_fl == by_time.touchdowns[0, 0]      # the same flight
    timed = run(_hold_plan(law, pushed, (1, t_fl), (0.1 + 0.1 - t_fl) / 5), "time")
    np.testing.assert_allclose(by_mode.touchdowns, timed.touchdowns, atol=1e-12)
    np.testing.assert_allclose(by_mode.final_x, timed.final_x, atol=1e-6)
    assert abs(by_time.touchdowns[0, 1] - by_mode.touchdowns[0, 1]) > 5e-4
