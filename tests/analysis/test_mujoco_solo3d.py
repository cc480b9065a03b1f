"""Solo-12 in 3-D in MuJoCo against the project's 3-D dynamics (issue 35, item 6; skipped
without the ``mujoco`` package, the ``validate`` extra): the coordinate maps, the flight
accelerations, the feet's kinematics, the 4-foot stance and plastic impacts."""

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
