"""The generated structure of every built-in model's expression groups (``codegen.printer``:
``<group>_jac_directions``, ``<group>_hess_pairs``, ``<group>_hess_compact``) against the
dense generated Jacobians and Hessians, and the compiled KKT derivatives on that structure
against the same kernel on the dense arrays (bit for bit) on every quadruped mode."""

import importlib

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust import kernels
from sqp_robust.compiled.evaluation import Evaluation
from sqp_robust.models import BUILTIN_MODELS


def _groups(module):
    return sorted(name[:-len("_hess_compact")] for name in dir(module)
                  if name.endswith("_hess_compact"))


@pytest.mark.parametrize("name", sorted(BUILTIN_MODELS))
def test_compact_hessians_are_the_dense_ones(name):
    """On random points: the compact second derivatives are the dense ones on the pairs (bit
    for bit, both orders of a pair), the dense ones are exactly zero on every other pair, and
    the Jacobian is exactly zero outside the structural directions."""
    module = importlib.import_module(f"sqp_robust.models.generated.{name}")
    groups = _groups(module)
    assert groups
    rng = np.random.default_rng(7)
    # wider than any group's arguments (y, λ): each function reads only its own
    Y = rng.uniform(0.3, 1.7, (4, len(module.ARGUMENTS) + 16))
    for g in groups:
        hess = getattr(module, f"{g}_hess")(Y)
        jac = getattr(module, f"{g}_jac")(Y)
        n, m = hess.shape[-3], hess.shape[-1]
        pairs = np.asarray(getattr(module, f"{g}_hess_pairs"), dtype=int)
        compact = getattr(module, f"{g}_hess_compact")(Y)
        assert compact.shape == (4, n, pairs.size), g
        flat = hess.reshape(4, n, m * m)
        assert np.array_equal(flat[..., pairs], compact), g
        others = np.setdiff1d(np.arange(m * m), pairs)
        assert not np.any(flat[..., others]), g
        a, b = np.divmod(pairs, m)
        assert set(b * m + a) == set(pairs), g                  # symmetric
        directions = np.asarray(getattr(module, f"{g}_jac_directions"), dtype=int)
        assert not np.any(np.delete(jac, directions, axis=-1)), g
        assert np.all(np.isin(np.unique(a), directions)), g     # ∂² ≠ 0 needs ∂ ≠ 0


@pytest.mark.skipif(not kernels.available(), reason="numba not installed")
def test_structured_kkt_is_the_dense_kernel_bit_for_bit():
    """w, w_y, w_yy of the compiled KKT derivatives from the generated structure (the order-2
    path of ``LagrangianField.accelerations``) equal the same kernel fed the dense order-2
    arrays, to the last bit, on every mode of the quadruped; the structured path is taken."""
    model = sr.load_problem("planar_quadruped").compiled_model()
    problem = sr.load_problem("planar_quadruped")
    rng = np.random.default_rng(3)
    y0 = model.stack(problem.x0, np.zeros(model.n_u), problem.p_nominal, 0.0)
    Y = y0 + 0.1 * rng.standard_normal((6, model.n_y)) * np.maximum(np.abs(y0), 0.1)
    kkt = kernels.kkt_solver()
    for mode in model.modes:
        field = mode.field
        assert field._structured()
        got = field.accelerations(Y, 2, kkt)
        M, r = field.mass_matrix(Y, 2), field._Q(Y, 2)
        J = None
        if field.contacts:           # r = (Q, −J̇q̇) as accelerations() stacks it
            J, b = field.contact_jacobian(Y, 2), field._Jdqd(Y, 2)
            r = Evaluation(np.concatenate([r.value, -b.value], axis=-1),
                           np.concatenate([r.jac, -b.jac], axis=-2),
                           np.concatenate([r.hess, -b.hess], axis=-3))
        dense = kkt(M, J, r, 2)
        for a, c in zip((got.value, got.jac, got.hess), (dense.value, dense.jac, dense.hess)):
            assert np.array_equal(a, c), mode.name
