"""The URDF reader and its planar dynamics (sqp_robust.model.urdf, .urdf_planar).

Independent references: finite differences of the positions (Jacobians, J̇q̇), of the mass
matrix (Coriolis terms) and of a potential summed link by link (gravity); a mass matrix summed
link by link from the Jacobians of the centres of mass (the rigid-body merging and the
parallel-axis theorem); the hand-written planar quadruped (models/planar_quadruped.py).
Pinocchio agreement is in tests/model/test_urdf_pinocchio.py.
"""

import numpy as np
import pytest
import sympy as sp

from sqp_robust.model import (LinkCom, LinkInertia, LinkMass, Parameter, Payload, UrdfError,
                              planar_robot, read_urdf)
from tests.fdcheck import central_differences
from tests.urdf_cases import (QUADRUPED_URDF, SOLO_FIXED, SOLO_MERGE, SOLO_URDF,
                              SYNTHETIC_URDF, import_example)

GOOD_LINK = '<link name="{}"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" ' \
            'iyy="1" iyz="0" izz="1"/></inertial></link>'


def _robot(body: str) -> str:
    return f'<robot name="r">{GOOD_LINK.format("a")}{GOOD_LINK.format("b")}{body}</robot>'


def _joint(attrs='type="revolute"', inner='<limit lower="-1" upper="1"/>',
           parent="a", child="b", name="j") -> str:
    return (f'<joint name="{name}" {attrs}><parent link="{parent}"/><child link="{child}"/>'
            f'{inner}</joint>')


BAD_URDFS = [
    ("<robot", "not well-formed XML"),
    ('<model name="r"/>', "the document element must be <robot>"),
    ("<robot/>", "<robot> has no attribute 'name'"),
    ('<robot name="r"/>', "no <link>"),
    (f'<robot name="r">{GOOD_LINK.format("a")}{GOOD_LINK.format("a")}</robot>',
     "link 'a': defined twice"),
    (_robot(_joint('type="floating"')), "type 'floating' is not supported"),
    (_robot(_joint(inner='<limit lower="-1" upper="1"/><mimic joint="k"/>')),
     "<mimic> joints are not supported"),
    (_robot(_joint(inner="")), "a revolute joint needs a <limit>"),
    (_robot(_joint(inner='<limit lower="1" upper="-1"/>')), "lower 1.0 exceeds upper -1.0"),
    (_robot(_joint(inner='<origin xyz="0 0.014"/><limit lower="-1" upper="1"/>')),
     "joint 'j' <origin xyz>: expected 3 finite numbers, got '0 0.014'"),
    (_robot(_joint(inner='<axis xyz="0 0 0"/><limit lower="-1" upper="1"/>')),
     "the axis is the zero vector"),
    (_robot(_joint(child="c")), "link 'c' is not defined"),
    (_robot(_joint() + _joint(name="k", parent="b", child="a")), "a kinematic loop?"),
    (_robot(GOOD_LINK.format("c") + _joint() + _joint(name="k", child="c")
            + _joint(name="l", parent="c")), "link 'b': has two parent joints (j, l): closed"),
    (_robot(""), "expected one root link"),
    ('<robot name="r"><link name="a"><inertial><mass value="-1"/><inertia ixx="1" ixy="0" '
     'ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>', "a mass must be ≥ 0"),
    ('<robot name="r"><link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="2" '
     'ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>', "not positive semi-def"),
    ('<robot name="r"><link name="a"><inertial><mass value="1"/></inertial></link></robot>',
     "no <inertia>"),
    ('<robot name="r"><link name="a"><inertial><mass value="x"/><inertia ixx="1" ixy="0" '
     'ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>',
     "link 'a' <inertial> <mass> <mass value>: expected 1 finite number, got 'x'"),
]


@pytest.mark.parametrize("text, message", BAD_URDFS)
def test_reader_errors_name_the_element(text, message):
    with pytest.raises(UrdfError) as info:
        read_urdf(text)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_reader_file_errors(tmp_path):
    with pytest.raises(UrdfError, match="file not found"):
        read_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_bytes(b"\xff\xfe<robot")
    with pytest.raises(UrdfError, match="cannot read it"):
        read_urdf(bad)


def test_reader_refuses_a_fifo_without_blocking(tmp_path):
    """Issue 34.8: a URDF that is a FIFO is refused at once (reading it would block)."""
    import os

    fifo = tmp_path / "robot.urdf"
    os.mkfifo(fifo)
    with pytest.raises(UrdfError, match="is a FIFO \\(named pipe\\), not a regular file"):
        read_urdf(fifo)


@pytest.mark.parametrize("xyz", ["0 1e200 0", "0 1e-200 0", "0 -1e308 0", "0 3 0"])
def test_an_axis_of_any_finite_length_is_normalised(xyz):
    """Issue 34.16: 0 1e200 0 is the y axis (its square overflowed to a 'zero' axis)."""
    robot = read_urdf(_robot(_joint(inner=f'<axis xyz="{xyz}"/><limit lower="-1" '
                                          'upper="1"/>')))
    assert robot.joint("j").axis == (0.0, -1.0 if xyz.split()[1].startswith("-") else 1.0, 0.0)


def test_a_zero_axis_says_what_was_given():
    with pytest.raises(UrdfError, match="the axis is the zero vector \\(got '0 0 0.0'\\)"):
        read_urdf(_robot(_joint(inner='<axis xyz="0 0 0.0"/><limit lower="-1" upper="1"/>')))


PLANAR_MISUSE = [
    (dict(uncertain=[LinkMass("body", "m", delta=float("nan"))]),
     "uncertain[0] (LinkMass 'body'): delta: must be a finite number ≥ 0, got nan"),
    (dict(uncertain=[LinkMass("body", "m", delta=-0.1)]),
     "uncertain[0] (LinkMass 'body'): delta: must be a finite number ≥ 0, got -0.1"),
    (dict(uncertain=[Parameter("g0", nominal=float("inf"))]),
     "uncertain[0] (Parameter): nominal: must be a finite number, got inf"),
    (dict(merge={"rear_ankle": "front_hip"}), "merge: joint 'rear_ankle' is a fixed joint"),
    (dict(names={"front_hip": "1 2"}),
     "names['front_hip']: a coordinate name must be a Python identifier, got '1 2'"),
    (dict(uncertain=[LinkMass("body", "m1", delta=0.1), LinkMass("body", "m2", delta=0.1)]),
     "uncertain[1] (LinkMass 'body'): link 'body' already has a LinkMass (uncertain[0])"),
    (dict(uncertain=[LinkCom("body", "x", "c1"), LinkCom("body", "x", "c2")]),
     "already has a LinkCom for axis 'x'"),
]


@pytest.mark.parametrize("kwargs, message", PLANAR_MISUSE)
def test_planar_robot_misuse_is_one_clear_error(kwargs, message):
    """Issue 34.16: accepted before (NaN or negative Δp_max, a merged fixed joint, a
    coordinate '1 2') or a TypeError (two LinkMass on one link)."""
    with pytest.raises(UrdfError) as info:
        planar_robot(read_urdf(QUADRUPED_URDF), **kwargs)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_reader_reads_solo():
    robot = read_urdf(SOLO_URDF)
    assert robot.name == "solo" and robot.root == "base_link"
    assert len(robot.joints) == 16 and sum(j.movable for j in robot.joints) == 12
    assert sum(link.inertial.mass for link in robot.links) == pytest.approx(2.4995, abs=1e-3)
    hfe = robot.joint("FL_HFE")
    assert hfe.axis == (0.0, 1.0, 0.0) and hfe.xyz == (0.0, 0.014, 0.0)
    assert [j.name for j in robot.tree_order()][:4] == ["FL_HAA", "FL_HFE", "FL_KFE", "FL_ANKLE"]


def test_planar_errors_name_the_joint():
    solo = read_urdf(SOLO_URDF)
    with pytest.raises(UrdfError, match="joint 'FL_HAA': its axis is not the lateral axis"):
        planar_robot(solo)
    fixed = {j: 0.0 for j in SOLO_FIXED}
    with pytest.raises(UrdfError, match="no joint named 'nope'"):
        planar_robot(solo, fixed_joints={**fixed, "nope": 0.0})
    with pytest.raises(UrdfError, match="not a kept movable joint"):
        planar_robot(solo, fixed_joints=fixed, merge={"FR_HFE": "FL_HAA"})
    with pytest.raises(UrdfError, match="base must be"):
        planar_robot(solo, base="3d", fixed_joints=fixed)
    with pytest.raises(UrdfError, match="declared twice"):
        planar_robot(solo, fixed_joints=fixed, uncertain=[Parameter("h"), Parameter("h")])


def _numeric(expr, args):
    f = sp.lambdify(args, expr, "numpy")
    return lambda *v: np.asarray(f(*v), dtype=float)


def _synthetic(**kw):
    return planar_robot(read_urdf(SYNTHETIC_URDF), merge={"right_hip": "left_hip"},
                        uncertain=[LinkMass("arm", "m_arm", 0.1), LinkCom("arm", "z", "c_arm"),
                                   LinkInertia("base", "I_base"),
                                   Payload("slider", "m_load", (0.02, 0.0, 0.01), 0.0, 0.15)],
                        **kw)


ROBOTS = {
    "synthetic": _synthetic,
    "synthetic_absolute": lambda: _synthetic(coordinates="absolute"),
    "solo": lambda: planar_robot(read_urdf(SOLO_URDF),
                                 fixed_joints={j: 0.0 for j in SOLO_FIXED}, merge=SOLO_MERGE),
    "quadruped_fixed_base": lambda: planar_robot(read_urdf(QUADRUPED_URDF), base="fixed"),
}
POINTS = {"synthetic": ("tip", "left"), "synthetic_absolute": ("tip", "right"),
          "solo": ("FL_FOOT", "HR_FOOT"), "quadruped_fixed_base": ("front_foot",)}


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot_case(request):
    return request.param, ROBOTS[request.param]()


def _state(rb, seed):
    rng = np.random.default_rng(seed)
    n = len(rb.coordinates)
    return rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n), \
        np.array(rb.nominal_parameters) * (1 + 0.1 * rng.standard_normal(len(rb.parameters)))


def test_point_jacobian_and_bias_against_finite_differences(robot_case):
    name, rb = robot_case
    q, qd, p = rb.coordinates, rb.velocities, rb.parameters
    for link in POINTS[name]:
        offset = (0.01, 0.02, -0.03)
        pos = _numeric(rb.point(link, offset), [q, p])
        jac = _numeric(rb.point_jacobian(link, offset), [q, p])
        bias = _numeric(rb.point_bias(link, offset), [q, qd, p])
        for seed in range(3):
            x, v, pv = _state(rb, seed)
            fd = central_differences(lambda z: pos(z, pv).ravel(), x, 1e-6)
            assert np.abs(jac(x, pv) - fd).max() < 1e-8
            # J̇q̇ = d/dε J(q + ε q̇) q̇ at ε = 0
            fd_bias = (jac(x + 1e-6 * v, pv) - jac(x - 1e-6 * v, pv)) @ v / 2e-6
            assert np.abs(bias(x, v, pv).ravel() - fd_bias).max() < 1e-7


def test_coriolis_and_gravity_against_finite_differences(robot_case):
    name, rb = robot_case
    q, qd, p = rb.coordinates, rb.velocities, rb.parameters
    mass = _numeric(rb.mass_matrix, [q, p])
    coriolis = _numeric(rb.coriolis, [q, qd, p])
    gravity = _numeric(rb.gravity, [q, p])
    potential = _numeric(_link_potential(rb), [q, p])
    for seed in range(3):
        x, v, pv = _state(rb, seed)
        dm = central_differences(lambda z: mass(z, pv), x, 1e-6)       # (n, n, n): ∂M/∂q_k
        fd = np.einsum("ijk,j,k->i", dm, v, v) - 0.5 * np.einsum("jki,j,k->i", dm, v, v)
        assert np.abs(coriolis(x, v, pv).ravel() - fd).max() < 1e-7
        fd_g = central_differences(lambda z: np.atleast_1d(potential(z, pv)), x, 1e-6)[0]
        assert np.abs(gravity(x, pv).ravel() - fd_g).max() < 1e-7
        assert np.allclose(mass(x, pv), mass(x, pv).T, atol=0)
        assert np.linalg.eigvalsh(mass(x, pv)).min() > 0 or name == "quadruped_fixed_base"


def _link_items(rb):
    """(link, mass, com in link frame, lateral inertia about the com) of every mass, with the
    parameter symbols where the robot has them — summed here link by link, not by body."""
    specs = {"m_arm": ("arm", "mass"), "c_arm": ("arm", "com_z"), "I_base": ("base", "I")}
    symbols = {str(s): s for s in rb.parameters}
    items = []
    for link in rb.urdf.links:
        mass, com = sp.Float(link.inertial.mass), [sp.Float(c) for c in link.inertial.com]
        rotation = rb.link_rotation(link.name)
        inertia = sp.Float(float((rotation @ np.array(link.inertial.inertia) @ rotation.T)[1, 1]))
        for sym, (where, what) in specs.items():
            if where == link.name and sym in symbols:
                if what == "mass":
                    mass = symbols[sym]
                elif what == "com_z":
                    com[2] = symbols[sym]
                else:
                    inertia = symbols[sym]
        items.append((link.name, mass, com, inertia))
    if "m_load" in symbols:
        items.append(("slider", symbols["m_load"], [0.02, 0.0, 0.01], 0))
    return items


def _com_point(rb, link, com):
    local = sp.Matrix(rb.link_rotation(link).tolist()) * sp.Matrix(com)
    origin = rb.point(link)
    psi = rb.link_pitch(link)
    rot = sp.Matrix([[sp.cos(psi), -sp.sin(psi)], [sp.sin(psi), sp.cos(psi)]])
    return origin + rot * sp.Matrix([local[0], local[2]])


def _link_potential(rb):
    return sum((9.81 * m * _com_point(rb, link, com)[1] for link, m, com, _ in _link_items(rb)),
               sp.Integer(0))


def test_mass_matrix_equals_the_sum_over_links(robot_case):
    """M = Σ_links m J_cᵀJ_c + I ωᵀω from each link's own centre of mass: checks the merging
    of fixed links into bodies and the parallel-axis theorem."""
    _, rb = robot_case
    q, p = rb.coordinates, rb.parameters
    total = sp.zeros(len(q), len(q))
    for link, m, com, inertia in _link_items(rb):
        jac = _com_point(rb, link, com).jacobian(q)
        omega = sp.Matrix([rb.link_pitch(link)]).jacobian(q)
        total += m * jac.T * jac + inertia * omega.T * omega
    direct, ours = _numeric(total, [q, p]), _numeric(rb.mass_matrix, [q, p])
    for seed in range(3):
        x, _, pv = _state(rb, seed)
        assert np.abs(direct(x, pv) - ours(x, pv)).max() < 1e-13


def test_merged_and_relative_coordinates():
    rb = _synthetic()
    angles = dict(rb.joint_angles)
    left, right = angles["left_hip"], angles["right_hip"]
    assert sp.simplify(left + right) == 0            # opposite axes: opposite joint values
    assert rb.merged_joints == ("right_hip",)
    absolute = _synthetic(coordinates="absolute")
    assert str(absolute.coordinates[3]) == "shoulder"
    # absolute: the child's pitch relative to the base is the coordinate itself
    assert sp.simplify(absolute.link_pitch("arm") - absolute.coordinates[2]
                       - absolute.coordinates[3]) == 0
    limits = rb.limit_constraints()
    assert set(limits) == {"shoulder_lower", "shoulder_upper", "extend_lower", "extend_upper"}
    assert limits["shoulder_upper"] == sp.Float(1.5) - angles["shoulder"]


def test_joint_forces_are_the_virtual_power_of_the_joint_torques():
    rb = _synthetic(coordinates="absolute")
    tau = sp.Symbol("tau")
    forces = rb.joint_forces({"right_hip": tau})
    angles = dict(rb.joint_angles)
    qd = sp.Matrix(rb.velocities)
    power = (forces.T * qd)[0] - tau * (sp.Matrix([angles["right_hip"]]).jacobian(
        rb.coordinates) * qd)[0]
    assert sp.simplify(power) == 0
    with pytest.raises(UrdfError, match="not a kept movable joint"):
        rb.joint_forces({"tip_mount": tau})
    with pytest.raises(UrdfError, match="no coordinate"):
        rb.coordinate_forces({"nope": tau})


# -- the built-in quadruped from its URDF ------------------------------------------------------
@pytest.fixture(scope="module")
def quadruped_models():
    from sqp_robust.compiled.model import load_model
    from sqp_robust.compiled.usermodel import compile_model

    example = import_example("urdf_planar_quadruped")
    return load_model("planar_quadruped"), compile_model(example.build_model())


def test_urdf_quadruped_has_the_builtin_interface(quadruped_models):
    builtin, urdf = quadruped_models
    a, b = builtin.module.META, urdf.module.META
    assert {k: v for k, v in a.items() if k != "description"} == \
           {k: v for k, v in b.items() if k != "description"}


def test_urdf_quadruped_dynamics_equal_the_handwritten(quadruped_models):
    builtin, urdf = quadruped_models
    names = [n for n in dir(builtin.module) if n.split("_")[0] in
             ("flight", "front", "double") and not n.endswith("_point")
             and callable(getattr(builtin.module, n))]      # not the structure's constants
    assert len(names) > 30
    rng = np.random.default_rng(1)
    width = len(builtin.module.ARGUMENTS) + 4                # + contact forces
    y = rng.normal(size=(20, width))
    y[:, 3:7] += np.array([-2.36, -0.79, -2.36, -0.79])
    for name in names:
        ref = getattr(builtin.module, name)(y)
        got = getattr(urdf.module, name)(y)
        assert got.shape == ref.shape, name           # a compact Hessian: the same pairs
        assert np.abs(got - ref).max(initial=0.0) <= \
            1e-12 * max(1.0, np.abs(ref).max(initial=0.0)), name


def test_urdf_quadruped_nlp_equals_the_builtin_at_the_guess(quadruped_models):
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.solver.nlp import PlanningNLP

    builtin_problem = load_problem("planar_quadruped")
    urdf_problem = load_problem("planar_quadruped", model=quadruped_models[1])
    z = initial_guess(builtin_problem)
    a = PlanningNLP(builtin_problem, "robust").evaluate(z, linearise=True)
    b = PlanningNLP(urdf_problem, "robust").evaluate(z, linearise=True)
    assert b.cost == pytest.approx(a.cost, rel=1e-12)
    for field in ("guards", "tightened", "residual_z", "guards_z", "tightened_z"):
        ref, got = getattr(a, field), getattr(b, field)
        assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), field


@pytest.mark.slow
def test_urdf_quadruped_plans_equal_the_builtin(quadruped_models):
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.solver.api import solve

    for formulation in ("nominal", "robust"):
        ref = solve(load_problem("planar_quadruped"), formulation)
        got = solve(load_problem("planar_quadruped", model=quadruped_models[1]), formulation)
        assert ref.success and got.success
        assert abs(got.cost - ref.cost) <= 1e-8 * abs(ref.cost)


# -- the real robot -------------------------------------------------------------------------
def test_solo_model_builds_and_its_code_cache_follows_the_urdf(tmp_path, monkeypatch):
    import shutil

    from sqp_robust.compiled import codecache

    example = import_example("urdf_robot")
    model = example.build_model()
    assert model.name == "solo12_planar" and len(model.coordinates) == 7
    assert [str(s) for s in model.parameters] == ["m_base", "m_payload", "h"]
    # the cache key covers the URDF named in DATA_FILES
    (tmp_path / "examples").mkdir()
    (tmp_path / "models" / "urdf").mkdir(parents=True)
    copy = tmp_path / "examples" / "urdf_robot.py"
    shutil.copy(example.__file__, copy)
    shutil.copy(SOLO_URDF, tmp_path / "models" / "urdf" / "solo12.urdf")
    before = codecache.model_file_key(copy)
    assert codecache.data_files(copy) == ("../models/urdf/solo12.urdf",)
    urdf = tmp_path / "models" / "urdf" / "solo12.urdf"
    urdf.write_text(urdf.read_text().replace('value="1.16115091"', 'value="1.2"'))
    assert codecache.model_file_key(copy) != before


def test_solo_stick_figure_draws_one_planar_leg_per_pair():
    example = import_example("urdf_robot")
    lines = example.stick_figure()(np.array([0.0, 0.3, 0.0, 0.8, -1.6, -0.8, 1.6]))
    assert [line["label"] for line in lines] == ["base", "front leg", "rear leg"]
    front = np.array(lines[1]["points"])
    assert np.allclose(front[0], [0.1946, 0.3]) and front[-1][1] == pytest.approx(
        0.3 - 0.16 * 2 * np.cos(0.8))
