"""CompiledModel.stack: y = (x, u, p, t) broadcast over leading axes, the same numbers as the
concatenation of the broadcast parts (the filled-in-place implementation against it)."""

import numpy as np
import pytest

import sqp_robust as sr


def reference(x, u, p, t):
    x, u, p, t = (np.asarray(a, dtype=float) for a in (x, u, p, t))
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], p.shape[:-1], t.shape)
    return np.concatenate([np.broadcast_to(x, lead + x.shape[-1:]),
                           np.broadcast_to(u, lead + u.shape[-1:]),
                           np.broadcast_to(p, lead + p.shape[-1:]),
                           np.broadcast_to(t, lead)[..., None]], axis=-1)


@pytest.mark.parametrize("x_lead, u_lead, p_lead, t_lead", [
    ((), (), (), ()), ((5,), (), (), ()), ((5,), (5,), (), (5,)), ((5,), (5,), (5,), (5,)),
    ((3, 4), (4,), (), (3, 1)), ((1, 4), (), (2, 1), (4,))])
def test_stack_equals_the_concatenation_of_the_broadcast_parts(x_lead, u_lead, p_lead, t_lead):
    model = sr.load_problem("planar_quadruped").compiled_model()
    rng = np.random.default_rng(0)
    x = rng.standard_normal(x_lead + (model.n_x,))
    u = rng.standard_normal(u_lead + (model.n_u,))
    p = rng.standard_normal(p_lead + (model.n_p,))
    t = rng.standard_normal(t_lead)
    y = model.stack(x, u, p, t)
    expected = reference(x, u, p, t)
    assert y.shape == expected.shape and y.shape[-1] == model.n_y
    assert np.array_equal(y, expected)
    assert y.flags.writeable      # a new array, not a view of the inputs
