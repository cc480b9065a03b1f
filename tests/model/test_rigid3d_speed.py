"""The structured second derivatives of the ``rigid3d`` kind
(:mod:`sqp_robust.compiled.kinds.rigid3d_hessian`) against the evaluation they replace —
the generated ``kkt_second`` at every pair of directions (``Rigid3dField.reference_second``) —
on the 3-D Solo-12 model, in flight and with one, two and three feet held; the coordinates
read off the generated Jacobians; and the batch split into calls of ``POINTS_PER_CALL``."""

import numpy as np
import pytest

from sqp_robust.compiled.kinds import rigid3d_hessian
from sqp_robust.compiled.kinds.rigid3d_hessian import emitted_columns, used_coordinates
from tests.model.test_rigid3d_kind import _points, model  # noqa: F401 (the fixture)


def _rel(a, b):
    return float(np.abs(a - b).max()) / max(1.0, float(np.abs(b).max()))


@pytest.mark.parametrize("mode_name", ["flight", "FL", "FL_FR", "FL_FR_HL"])
def test_structured_second_derivatives_equal_all_pairs(model, mode_name):  # noqa: F811
    field = model.mode(mode_name).field
    y = _points(model, 5, seed=11 + len(mode_name))
    new, old = field.accelerations(y, 2), field.reference_second(y)
    assert np.abs(old.hess).max() > 1.0          # not a comparison of zeros
    assert _rel(new.value, old.value) == 0.0 and _rel(new.jac, old.jac) == 0.0
    assert _rel(new.hess, old.hess) <= 1e-12
    assert _rel(new.hess, np.swapaxes(new.hess, 2, 3)) <= 1e-14       # symmetric in (j, k)


def test_one_point_and_chunked_batches_agree(model, monkeypatch):  # noqa: F811
    """One point (the all-pairs path) and a batch split into calls of 2 points (the
    structured path) give the same s_yy as the batch in one call."""
    field = model.mode("FL_FR").field
    y = _points(model, 5, seed=3)
    whole = field.accelerations(y, 2).hess
    monkeypatch.setattr(rigid3d_hessian, "POINTS_PER_CALL", 2)
    assert _rel(field.accelerations(y, 2).hess, whole) <= 1e-13
    one = np.concatenate([field.accelerations(y[i:i + 1], 2).hess for i in range(len(y))])
    assert _rel(one, whole) <= 1e-12


def test_used_coordinates_are_the_generated_jacobians_columns(model):  # noqa: F811
    """The base position (x, y, z) does not enter M, h, J_c or J̇_c q̇ and the ground height h
    is no tree parameter: the pairs skipped; every other coordinate and parameter is used."""
    source = model.module.RIGID3D_SOURCE
    n = model.n_q
    q_used, p_used = used_coordinates(source, n)
    assert q_used == tuple(range(3, n)) and p_used == (0, 1, 2)
    assert emitted_columns(source, "point_forces_jac") == tuple(range(3, n))
    with pytest.raises(KeyError):
        emitted_columns(source, "no_such_function")


def test_structured_second_derivatives_match_finite_differences(model):  # noqa: F811
    """s_yy of a two-point batch (the structured path) against central differences of the
    exact first derivatives at the first point."""
    from tests.fdcheck import central_differences

    field = model.mode("FL_FR_HL").field
    y = _points(model, 2, seed=5)
    hess = field.accelerations(y, 2).hess[0]
    numeric = central_differences(lambda z: field.accelerations(z[None], 1).jac[0], y[0], 1e-6)
    assert _rel(hess, numeric) <= 1e-5
