"""The 3-D rigid-body code: its derivatives against central differences, its kinematics
against its own definitions, the tape, the code cache and the error paths (no Pinocchio)."""

import warnings

import numpy as np
import pytest
import sympy as sp

from sqp_robust.model import LinkInertia, ModelError, read_urdf
from sqp_robust.compiled.codecache import CodeCache
from sqp_robust.compiled.rigid3d import generate
from sqp_robust.compiled.rigid3d.contact import EulerSingularityError, RigidBodyDynamics
from sqp_robust.compiled.rigid3d.impact import (impact_second_derivatives, plastic_impact,
                                             pyramid_matrix, pyramid_rows)
from sqp_robust.compiled.rigid3d.tape import Tape, emit, jacobian
from sqp_robust.compiled.rigid3d.tree import UrdfError, rigid_tree
from tests.fdcheck import central_differences
from tests.rigid3d_cases import SYNTHETIC_3D_URDF, SYNTHETIC_POINTS, solo, synthetic
from tests.urdf_cases import SOLO_URDF

STEP = 1e-6


def _state(rng, n, n_u, n_p, floating=True):
    q, v = rng.uniform(-1.0, 1.0, n), rng.uniform(-2, 2, n)
    u, p = rng.uniform(-1, 1, n_u), np.array([1.1, 0.25, 0.012, 0.0])[:n_p]
    if floating:
        q[4] = rng.uniform(-1.0, 1.0)
    return q, v, u, p


def _close(analytic, numeric, rtol=2e-6):
    scale = max(1.0, float(np.abs(numeric).max()))
    assert np.abs(analytic - numeric).max() <= rtol * scale, \
        (np.abs(analytic - numeric).max(), scale)


@pytest.mark.parametrize("contacts", [(), (0, 1, 2, 3), (0, 3), (1, 2, 4)])
def test_constrained_dynamics_derivatives_match_finite_differences(contacts):
    """d(q̈, λ)/d(q, q̇, u, p) of the KKT solve against central differences of the solve."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    n, n_u, n_p = tree.n, 12, len(tree.parameters)
    rng = np.random.default_rng(len(contacts))
    for _ in range(2):
        q, v, u, p = _state(rng, n, n_u, n_p)
        y = np.concatenate([q, v, u, p])

        def solve(yy, part):
            r = rb.constrained(yy[:n], yy[n:2 * n], yy[2 * n:2 * n + n_u], yy[2 * n + n_u:],
                               contacts)
            return r.acceleration if part == "a" else r.forces

        exact = rb.constrained(q, v, u, p, contacts, derivatives=True)
        assert exact.d_acceleration.shape == (n, 2 * n + n_u + n_p)
        _close(exact.d_acceleration, central_differences(lambda z: solve(z, "a"), y, STEP))
        if contacts:
            _close(exact.d_forces, central_differences(lambda z: solve(z, "f"), y, STEP))


def test_generated_partials_match_finite_differences():
    """Each generated Jacobian against differences of the generated value it differentiates."""
    tree, fns = solo()
    n, n_p = tree.n, len(tree.parameters)
    rng = np.random.default_rng(5)
    q, v, _, p = _state(rng, n, 12, n_p)
    a, lam = rng.uniform(-5, 5, n), rng.uniform(-10, 10, 3 * fns.N_POINTS)
    y = np.concatenate([q, v, p])
    _close(fns.inverse_dynamics_jac(q, v, a, p), central_differences(
        lambda z: fns.inverse_dynamics(z[:n], z[n:2 * n], a, z[2 * n:]), y, STEP))
    _close(fns.point_accelerations_jac(q, v, a), central_differences(
        lambda z: fns.point_accelerations(z[:n], z[n:], a).reshape(-1), y[:2 * n], STEP))
    _close(fns.point_forces_jac(q, lam), central_differences(
        lambda z: np.einsum("cki,ck->i", fns.point_jacobians(z), lam.reshape(-1, 3)), q, STEP))


def test_kinematics_and_mass_matrix_are_the_derivatives_they_claim():
    """M = ∂ID/∂a (ID is linear in a), J = ∂p/∂q = ∂(J a + J̇v)/∂a, J̇v = Σ_j v_j ∂(J v)/∂q_j;
    M symmetric positive definite."""
    tree, fns = solo()
    n, n_p = tree.n, len(tree.parameters)
    rng = np.random.default_rng(7)
    q, v, _, p = _state(rng, n, 12, n_p)
    M = fns.mass_matrix(q, p)
    assert np.allclose(M, M.T, atol=1e-14, rtol=0) and np.linalg.eigvalsh(M).min() > 0
    _close(M, central_differences(lambda a: fns.inverse_dynamics(q, v, a, p), np.zeros(n), 1.0),
           1e-12)
    J = fns.point_jacobians(q)
    _close(J, central_differences(fns.point_positions, q, STEP))
    _close(J, central_differences(lambda a: fns.point_accelerations(q, v, a), np.zeros(n), 1.0),
           1e-12)
    jdot_v = central_differences(lambda z: fns.point_jacobians(z) @ v, q, STEP) @ v
    _close(fns.point_accelerations(q, v, np.zeros(n)), jdot_v)


def test_gravity_is_the_gradient_of_the_potential():
    """h(q, 0) = ∂V/∂q with V = g Σ m z_com summed link by link from the URDF (independent of
    the recursive algorithm), for the synthetic robot in 3-D."""
    tree, fns = synthetic("floating")
    robot = read_urdf(SYNTHETIC_3D_URDF)
    p = np.array([0.6, 0.1])
    links = {link.name: link.inertial for link in robot.links}
    masses = {name: (p[0] if name == "arm" else i.mass) for name, i in links.items()}
    coms = {name: np.array(i.com) for name, i in links.items()}
    coms["arm"] = np.array([coms["arm"][0], coms["arm"][1], p[1]])
    probe = generate.load(rigid_tree(robot, base="floating"),
                          [(name, tuple(coms[name])) for name in links])
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, tree.n)

    def potential(z):
        heights = probe.point_positions(z)[..., 2]
        return 9.81 * sum(masses[name] * heights[..., k] for k, name in enumerate(links))

    _close(fns.inverse_dynamics(q, np.zeros(tree.n), np.zeros(tree.n), p),
           central_differences(potential, q, STEP))


def test_the_tape_stores_each_expression_once_and_differentiates_exactly():
    x, y = sp.symbols("x y")
    t = Tape()
    s = t.let(sp.sin(x) * y)
    assert t.let(sp.sin(x) * y) == s and t.let(-2 * sp.sin(x) * y) == -2 * s
    assert t.let(x) == x and t.let(sp.Integer(3)) == 3
    out = t.let(s * s + sp.cos(y))
    (row,) = jacobian(t, [out], [x, y])
    source = emit(t, "f", "doc", [("z", [x, y])], [((0,), row[0]), ((1,), row[1])], (2,))
    namespace = {}
    exec("import numpy\n" + source, namespace)
    z = np.array([[0.3, -0.7], [1.1, 0.4]])
    expected = [sp.lambdify((x, y), sp.diff((sp.sin(x) * y) ** 2 + sp.cos(y), w))(*z.T)
                for w in (x, y)]
    assert np.allclose(namespace["f"](z), np.stack(expected, axis=-1), rtol=1e-14, atol=0)


def test_the_code_cache_returns_the_same_functions():
    tree = rigid_tree(read_urdf(SYNTHETIC_3D_URDF), base="fixed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        first = generate.load(tree, SYNTHETIC_POINTS, CodeCache("rigid3d"))
        second = generate.load(tree, SYNTHETIC_POINTS, CodeCache("rigid3d"))
    assert not first.FROM_CACHE and second.FROM_CACHE and first.KEY == second.KEY
    q = np.linspace(-1, 1, tree.n)
    assert np.array_equal(first.point_jacobians(q), second.point_jacobians(q))
    moved = rigid_tree(read_urdf(SYNTHETIC_3D_URDF.replace('xyz="0.1 0 0"', 'xyz="0.2 0 0"')),
                       base="fixed")
    assert generate.source_key(moved, SYNTHETIC_POINTS) != first.KEY


def test_the_euler_singularity_is_refused():
    _, fns = solo()
    rb = RigidBodyDynamics(fns)
    q = np.zeros(18)
    q[4] = np.pi / 2
    with pytest.raises(EulerSingularityError, match="pitch 1.5708 rad is at the ZYX-Euler"):
        rb.constrained(q, np.zeros(18), np.zeros(12), np.array([1.16, 0.3, 0.0079, 0.0]))


def test_bad_specifications_are_one_clear_error():
    robot = read_urdf(SOLO_URDF)
    with pytest.raises(UrdfError, match="LinkInertia.*planar; not supported in 3-D"):
        rigid_tree(robot, uncertain=[LinkInertia("base_link", "I")])
    with pytest.raises(UrdfError, match="base must be 'floating' or 'fixed'"):
        rigid_tree(robot, base="planar")
    with pytest.raises(UrdfError, match="not a Python identifier"):
        rigid_tree(robot, names={"FL_HAA": "front left"})
    with pytest.raises(UrdfError, match="coordinates repeat"):
        rigid_tree(robot, names={"FL_HAA": "x"})


@pytest.mark.parametrize("contacts", [(0,), (0, 1, 2, 3), (1, 2, 4)])
def test_plastic_impact_derivatives_match_finite_differences(contacts):
    """d(q̇⁺, Λ)/d(q, q̇⁻, p) of the impact's KKT solve against central differences; the
    feet in contact stop, and the impact conserves nothing it should not: M(q̇⁺ − q̇⁻) = JᵀΛ."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    n = tree.n
    q, v, _, p = _state(np.random.default_rng(11), n, 12, len(tree.parameters))
    y = np.concatenate([q, v, p])
    exact = plastic_impact(rb, q, v, p, contacts, derivatives=True)
    rows = [3 * c + k for c in contacts for k in range(3)]
    J = fns.point_jacobians(q).reshape(-1, n)[rows]
    assert np.abs(J @ exact.velocity).max() < 1e-10
    assert np.allclose(fns.mass_matrix(q, p) @ (exact.velocity - v), J.T @ exact.impulses,
                       atol=1e-10, rtol=0)

    def solve(z, part):
        r = plastic_impact(rb, z[:n], z[n:2 * n], z[2 * n:], contacts)
        return r.velocity if part == "v" else r.impulses

    _close(exact.d_velocity, central_differences(lambda z: solve(z, "v"), y, STEP))
    _close(exact.d_impulses, central_differences(lambda z: solve(z, "i"), y, STEP))


@pytest.mark.parametrize("facets", [3, 4, 8])
def test_the_friction_pyramid_is_inscribed_in_the_cone(facets):
    """Forces the pyramid admits lie in the cone; the cone shrunk by cos(π/facets) lies in the
    pyramid; its edges touch the cone."""
    mu = 0.6
    rng = np.random.default_rng(facets)
    forces = rng.normal(size=(4000, 3)) * [1.0, 1.0, 0.5] + [0, 0, 0.5]
    rows = pyramid_rows(forces, mu, facets)
    tangential = np.hypot(forces[:, 0], forces[:, 1])
    inside = (rows >= 0).all(axis=1)
    assert inside.any() and (~inside).any()
    assert (tangential[inside] <= mu * forces[inside, 2] + 1e-12).all()
    shrunk = tangential <= mu * np.cos(np.pi / facets) * forces[:, 2]
    assert inside[shrunk].all()
    edge = 2 * np.pi * (np.arange(facets) + 0.5) / facets
    on_edges = np.column_stack([mu * np.cos(edge), mu * np.sin(edge), np.ones(facets)])
    assert np.abs(pyramid_rows(on_edges.reshape(-1), mu, facets).reshape(facets, -1)
                  ).min(axis=1).max() < 1e-12


def test_pyramid_rows_of_the_contact_forces_have_their_derivatives():
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    n, contacts = tree.n, (0, 1, 2, 3)
    q, v, u, p = _state(np.random.default_rng(2), n, 12, len(tree.parameters))
    y = np.concatenate([q, v, u, p])
    exact = rb.constrained(q, v, u, p, contacts, derivatives=True)
    rows, d_rows = pyramid_rows(exact.forces, 0.6, 4, exact.d_forces)
    assert rows.shape == (20,) and d_rows.shape == (20, y.size)

    def value(z):
        r = rb.constrained(z[:n], z[n:2 * n], z[2 * n:2 * n + 12], z[2 * n + 12:], contacts)
        return pyramid_rows(r.forces, 0.6, 4)

    _close(d_rows, central_differences(value, y, STEP))
    with pytest.raises(ModelError, match="at least 3 facets"):
        pyramid_matrix(0.6, 2)
    with pytest.raises(ModelError, match="mu: a friction coefficient"):
        pyramid_matrix(float("nan"))


@pytest.mark.parametrize("contacts", [(), (0, 1, 2, 3), (1, 2, 4)])
def test_second_derivatives_match_differences_of_the_first(contacts):
    """∂²(q̈, λ)/∂y² against central differences of the exact first derivatives."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    n, n_u = tree.n, 12
    q, v, u, p = _state(np.random.default_rng(21 + len(contacts)), n, n_u, len(tree.parameters))
    y = np.concatenate([q, v, u, p])
    d2a, d2f = rb.second_derivatives(q, v, u, p, contacts)
    assert d2a.shape == (n, y.size, y.size)

    def first(z, part):
        r = rb.constrained(z[:n], z[n:2 * n], z[2 * n:2 * n + n_u], z[2 * n + n_u:], contacts,
                           derivatives=True)
        return r.d_acceleration if part == "a" else r.d_forces

    _close(d2a, central_differences(lambda z: first(z, "a"), y, STEP), 1e-5)
    if contacts:
        _close(d2f, central_differences(lambda z: first(z, "f"), y, STEP), 1e-5)


@pytest.mark.parametrize("contacts", [(0,), (0, 1, 2, 3)])
def test_impact_second_derivatives_match_differences_of_the_first(contacts):
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    n = tree.n
    q, v, _, p = _state(np.random.default_rng(31 + len(contacts)), n, 12, len(tree.parameters))
    y = np.concatenate([q, v, p])
    d2v, d2i = impact_second_derivatives(rb, q, v, p, contacts)
    assert d2v.shape == (n, y.size, y.size)

    def first(z, part):
        r = plastic_impact(rb, z[:n], z[n:2 * n], z[2 * n:], contacts, derivatives=True)
        return r.d_velocity if part == "v" else r.d_impulses

    _close(d2v, central_differences(lambda z: first(z, "v"), y, STEP), 1e-5)
    _close(d2i, central_differences(lambda z: first(z, "i"), y, STEP), 1e-5)
