"""The generated straight-line contact dynamics (codegen/kkt.py) against a dense solve.

``<mode>_dynamics_point`` solves [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇) by a sparse LDLᵀ of M
and the Schur complement, without pivoting, and flags whether every pivot was positive; where
one was not, the kernels fall back to the pivoted elimination.  Both are checked against
``numpy.linalg.solve`` of the assembled system, and the emitter on sparsity patterns that the
built-in models do not have.
"""

import numpy as np
import pytest
import sympy as sp

import sqp_robust as sr
from sqp_robust.model import kernels as kernels
from sqp_robust.codegen.kkt import elimination_order, print_dynamics_point


def _kkt_solve(M, Q, J, b):
    """(q̈, λ) of the assembled KKT system, dense and pivoted (numpy.linalg.solve)."""
    n, m = M.shape[0], 0 if J is None else J.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = M
    rhs = np.concatenate([Q, np.zeros(m)])
    if m:
        K[:n, n:], K[n:, :n], rhs[n:] = -J.T, J, -b
    return np.linalg.solve(K, rhs)


def _compile(text, name):
    namespace = {}
    exec("import numpy\n" + text, namespace)     # generated from symbols made in this test
    return namespace[name]


def _quadruped_points(rng, count, mass=None):
    problem = sr.load_problem("planar_quadruped")
    model = problem.compiled_model()
    x = problem.x0 + 0.2 * rng.standard_normal((count, model.n_x))
    u = rng.standard_normal((count, model.n_u))
    p = np.tile(problem.p_nominal, (count, 1)) * rng.uniform(0.7, 1.3, (count, model.n_p))
    if mass is not None:
        p[:, model.module.META["parameters"].index("m")] = mass
    return model, model.stack(x, u, p, np.zeros(count))


@pytest.mark.parametrize("mode_name", ["flight", "front_stance", "double_stance"])
def test_generated_dynamics_solve_the_kkt_system(mode_name):
    """At physical parameters every pivot is positive and (q̈, λ) is the dense solve's."""
    from sqp_robust.models.generated import planar_quadruped as gen

    rng = np.random.default_rng(11)
    model, Y = _quadruped_points(rng, 20)
    n_q = model.n_q
    dynamics = getattr(gen, f"{mode_name}_dynamics_point")
    for y in Y:
        M = getattr(gen, f"{mode_name}_M")(y).reshape(n_q, n_q)
        Q = getattr(gen, f"{mode_name}_Q")(y)
        J = b = None
        if hasattr(gen, f"{mode_name}_J"):
            J = getattr(gen, f"{mode_name}_J")(y).reshape(-1, n_q)
            b = getattr(gen, f"{mode_name}_Jdqd")(y)
        reference = _kkt_solve(M, Q, J, b)
        out = np.empty(reference.size + 1)
        dynamics(y, out)
        assert out[-1] == 1.0
        np.testing.assert_allclose(out[:-1], reference, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(reference).max()))
        if J is not None:           # λ alone: the same numbers, at the same places
            forces = np.full(out.size, np.nan)
            getattr(gen, f"{mode_name}_forces_point")(y, forces)
            assert np.isnan(forces[:n_q]).all()
            np.testing.assert_array_equal(forces[n_q:], out[n_q:])


def test_non_physical_mass_is_flagged_and_the_kernels_fall_back():
    """m < 0 makes M indefinite: the generated solve says so, and the compiled field is then
    the pivoted elimination's, equal to the NumPy reference."""
    from sqp_robust.models.generated import planar_quadruped as gen

    rng = np.random.default_rng(5)
    model, Y = _quadruped_points(rng, 6, mass=-2.0)
    out = np.empty(model.n_q + 4 + 1)
    for y in Y:
        gen.double_stance_dynamics_point(y, out)
        assert out[-1] == 0.0
        gen.double_stance_forces_point(y, out)
        assert out[-1] == 0.0
    mode = model.mode("double_stance")
    compiled = kernels.mode_kernels(model, mode)
    assert compiled is not None
    xdot, forces = compiled.field(Y)
    ref_xdot, ref_forces = mode.dynamics(Y)
    np.testing.assert_allclose(xdot, ref_xdot.value, rtol=0,
                               atol=1e-12 * np.abs(ref_xdot.value).max())
    np.testing.assert_allclose(forces, ref_forces.value, rtol=0,
                               atol=1e-12 * np.abs(ref_forces.value).max())
    ref_c = mode.constraints(Y).value        # the constraints' forces: the pivoted path too
    np.testing.assert_allclose(compiled.constraints(Y), ref_c, rtol=0,
                               atol=1e-12 * np.abs(ref_c).max())


@pytest.mark.parametrize("mode_name", ["flight", "front_stance", "double_stance"])
def test_kernels_without_the_generated_solve_give_the_same_field(mode_name):
    """A module generated before ``<mode>_dynamics_point`` existed (address 0) runs the
    pivoted elimination; both paths agree."""
    rng = np.random.default_rng(8)
    model, Y = _quadruped_points(rng, 30)
    compiled = kernels.mode_kernels(model, model.mode(mode_name))
    xdot, forces = compiled.field(Y)
    c = compiled.constraints(Y)
    fns = compiled.fns
    assert fns[4] != 0 and (fns[6] != 0) == (compiled.n_l > 0)
    try:
        compiled.fns = fns[:4] + (0,) + fns[5:6] + (0,)
        pivoted_xdot, pivoted_forces = compiled.field(Y)
        pivoted_c = compiled.constraints(Y)
    finally:
        compiled.fns = fns
    np.testing.assert_allclose(xdot, pivoted_xdot, rtol=0, atol=1e-12 * np.abs(xdot).max())
    np.testing.assert_allclose(c, pivoted_c, rtol=0, atol=1e-12 * np.abs(c).max())
    if forces.size:
        np.testing.assert_allclose(forces, pivoted_forces, rtol=0,
                                   atol=1e-12 * np.abs(forces).max())


def _pattern(kind, n):
    """Lower-triangle off-diagonal non-zeros {(i, j), i > j} of a symmetric pattern."""
    if kind == "dense":
        return {(i, j) for i in range(n) for j in range(i)}
    if kind == "diagonal":
        return set()
    if kind == "arrow_first":        # index 0 coupled to all: minimum degree puts it last
        return {(i, 0) for i in range(1, n)}
    if kind == "tridiagonal":
        return {(i, i - 1) for i in range(1, n)}
    if kind == "two_blocks":         # two dense blocks coupled through one entry
        half = n // 2
        return ({(i, j) for i in range(half) for j in range(i)}
                | {(i, j) for i in range(half, n) for j in range(half, i)} | {(n - 1, 0)})
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["dense", "diagonal", "arrow_first", "tridiagonal",
                                  "two_blocks"])
@pytest.mark.parametrize("contacts", [0, 1, 3])
def test_emitter_on_sparsity_patterns(kind, contacts):
    """The printed elimination (ordering, fill-in, Schur complement) on symbolic matrices of
    a given sparsity, evaluated at random values, is the dense solve."""
    n = 6
    rng = np.random.default_rng(hash((kind, contacts)) % 2**32)
    lower = _pattern(kind, n)
    M = sp.zeros(n, n)
    symbols = []
    for i in range(n):
        for j in range(i + 1):
            if i == j or (i, j) in lower:
                s = sp.Symbol(f"m{i}_{j}")
                symbols.append(s)
                M[i, j] = M[j, i] = s
    Q = sp.Matrix([sp.Symbol(f"q{i}") for i in range(n)])
    symbols += list(Q)
    J = b = None
    if contacts:
        J = sp.zeros(contacts, n)
        for r in range(contacts):
            for j in range(n):
                if j == r or rng.random() < 0.5:     # sparse rows, full row rank
                    J[r, j] = sp.Symbol(f"j{r}_{j}")
                    symbols.append(J[r, j])
        b = sp.Matrix([sp.Symbol(f"b{r}") for r in range(contacts)])
        symbols += list(b)
    text = print_dynamics_point("dynamics_point", "test", symbols, M, Q, J, b)
    dynamics = _compile(text, "dynamics_point")
    forces = _compile(print_dynamics_point("forces_point", "test", symbols, M, Q, J, b,
                                           forces_only=True), "forces_point")
    for trial in range(5):
        values = dict(zip(symbols, rng.uniform(-1.0, 1.0, len(symbols))))
        M_num = np.array(M.subs(values), dtype=float)
        # positive definite on the pattern: diagonally dominant
        for i in range(n):
            values[M[i, i]] = np.abs(M_num[i]).sum() + 0.5
        M_num = np.array(M.subs(values), dtype=float)
        J_num = None if J is None else np.array(J.subs(values), dtype=float)
        b_num = None if b is None else np.array(b.subs(values), dtype=float).ravel()
        reference = _kkt_solve(M_num, np.array(Q.subs(values), dtype=float).ravel(), J_num,
                               b_num)
        y = np.array([values[s] for s in symbols])
        out = np.empty(n + contacts + 1)
        dynamics(y, out)
        assert out[-1] == 1.0
        np.testing.assert_allclose(out[:-1], reference, rtol=0,
                                   atol=1e-11 * max(1.0, np.abs(reference).max()))
        alone = np.empty(n + contacts + 1)
        forces(y, alone)
        np.testing.assert_array_equal(alone[n:], out[n:])
        values[M[n - 1, n - 1]] = -1.0                # indefinite: flagged
        dynamics(np.array([values[s] for s in symbols]), out)
        assert out[-1] == 0.0


def _fill_in(order, edges):
    """Edges the elimination in ``order`` adds to the graph."""
    adjacent = {i: set() for i in order}
    for i, j in edges:
        adjacent[i].add(j)
        adjacent[j].add(i)
    added = 0
    for k in order:
        neighbours = adjacent.pop(k)
        for a in neighbours:
            adjacent[a].discard(k)
            added += len(neighbours - {a} - adjacent[a])
            adjacent[a] |= neighbours - {a}
    return added // 2


def test_minimum_degree_order_avoids_fill_in():
    arrow = {(i, 0) for i in range(1, 6)}
    assert _fill_in(list(range(6)), arrow) == 10          # the hub first fills everything
    assert _fill_in(elimination_order(6, arrow), arrow) == 0
    path = {(1, 0), (2, 1), (3, 2)}
    assert elimination_order(4, path) == [0, 1, 2, 3]
    assert sorted(elimination_order(3, set())) == [0, 1, 2]


def test_a_rank_deficient_contact_jacobian_is_flagged():
    """Two equal contact rows make S = J M⁻¹ Jᵀ singular: its last pivot cancels to rounding
    noise, which the check against its starting diagonal catches (the pivoted path then
    answers, as the reference's dense elimination would)."""
    m0, m1, q0, q1, j0, j1 = sp.symbols("m0 m1 q0 q1 j0 j1")
    J = sp.Matrix([[j0, j1], [j0, j1]])
    text = print_dynamics_point("f", "test", [m0, m1, q0, q1, j0, j1], sp.diag(m0, m1),
                                sp.Matrix([q0, q1]), J, sp.Matrix([0, 0]))
    solve = _compile(text, "f")
    rng = np.random.default_rng(0)
    out = np.empty(5)
    flags = []
    with np.errstate(all="ignore"):
        for _ in range(200):      # positivity alone lets ~15 % of these through (the noise)
            solve(np.concatenate([rng.uniform(0.5, 2.0, 2), rng.uniform(-1.0, 1.0, 4)]), out)
            flags.append(out[-1])
    assert not any(flags)


def test_an_unsymmetric_mass_matrix_gets_no_generated_solve():
    a, c = sp.symbols("a c")
    M = sp.Matrix([[a, 1], [2, c]])
    assert print_dynamics_point("f", "test", [a, c], M, sp.Matrix([a, c]), None, None) is None


def test_a_structurally_singular_system_gets_no_generated_solve():
    """A contact direction that no coordinate moves (a zero row of J) makes S singular for
    every y: no straight-line solve is printed, the pivoted one always runs."""
    z, m = sp.symbols("z m")
    J = sp.Matrix([[0], [1]])
    assert print_dynamics_point("f", "test", [z, m], sp.Matrix([[m]]), sp.Matrix([-m]), J,
                                sp.Matrix([0, 0])) is None
    assert print_dynamics_point("f", "test", [z, m], sp.Matrix([[m]]), sp.Matrix([-m]),
                                J[1:, :], sp.Matrix([0])) is not None
