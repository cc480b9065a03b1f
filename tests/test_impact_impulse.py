"""The impact impulse Λ of a plastic impact and the constraints on it (issue 37).

Λ comes from the impact KKT system [[M, −Jᵀ], [J, 0]] (q̇⁺, Λ) = (M q̇⁻, 0) of the target
mode's contacts; its first and second derivatives in y⁻ = (x⁻, u⁻, p, t) are implicit.  They
are checked here against central differences, Λ against the momentum balance it must satisfy
(an independent formulation: the impulse that makes the feet stop, from the change of the
body's momentum), and the transition constraints against their closed form.
"""

import numpy as np
import pytest
import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, ModelError, PlasticImpact, Transition,
                              constraints, make_model)
from sqp_robust.model.compiled import load_model
from sqp_robust.models import planar_quadruped as pq
from tests.test_lagrangian import N_Q, check_derivatives, random_points

MODEL = load_model("planar_quadruped")
TRANSITIONS = [(t.source, t.target) for t in MODEL.transitions]


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impulse_and_impact_constraint_derivatives(transition):
    tr = MODEL.transition(*transition)
    y = random_points(11)
    check_derivatives(tr.impulse, y)
    check_derivatives(tr.constraints, y)


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impulse_is_the_momentum_change(transition):
    """M (q̇⁺ − q̇⁻) = J_cᵀ Λ; with massless legs the body's momentum changes by ΣΛ:
    m Δẋ = Σ Λ_x, m Δż = Σ Λ_z (the impulse of the ground on the feet)."""
    tr = MODEL.transition(*transition)
    target = MODEL.mode(tr.target)
    y = random_points(12)
    lam = tr.impulse(y).value
    dqd = tr.reset(y).value[..., N_Q:] - y[..., N_Q:2 * N_Q]
    M = target.mass_matrix(y, 0).value
    J = target.contact_jacobian(y, 0).value
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", M, dqd),
                               np.einsum("...ji,...j->...i", J, lam), atol=1e-12)
    m = y[..., MODEL.p_slice][..., 0]
    np.testing.assert_allclose(m * dqd[..., 0], lam[..., 0::2].sum(axis=-1), atol=1e-12)
    np.testing.assert_allclose(m * dqd[..., 1], lam[..., 1::2].sum(axis=-1), atol=1e-12)
    assert tr.impulse_names == tuple(f"{c}_L{a}" for c in target.contacts for a in "xz")


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impact_cone_rows_in_closed_form(transition):
    tr = MODEL.transition(*transition)
    y = random_points(13)
    lam = tr.impulse(y).value
    c = tr.constraints(y).value
    for k, foot in enumerate(MODEL.mode(tr.target).contacts):
        lx, lz = lam[..., 2 * k], lam[..., 2 * k + 1]
        for name, expected in ((f"{foot}_impulse_z", lz),
                               (f"{foot}_impact_slip_pos", pq.FRICTION * lz + lx),
                               (f"{foot}_impact_slip_neg", pq.FRICTION * lz - lx)):
            np.testing.assert_allclose(c[..., tr.constraint_names.index(name)], expected,
                                       rtol=1e-13, atol=1e-13)


def test_falling_foot_gets_an_upward_impulse():
    """At rest pose, falling straight down at 1 m/s: Λ_z > 0 and no tangential impulse is
    needed beyond what the leg geometry asks (the front foot lands below its hip's left)."""
    tr = MODEL.transition("flight", "front_stance")
    x = np.array(pq.Q0 + (0.0, -1.0) + (0.0,) * (N_Q - 2))
    y = MODEL.stack(x, np.zeros(MODEL.n_u), MODEL.nominal_parameters, 0.0)
    lx, lz = tr.impulse(y).value
    assert lz > 0


def _tiny_model(**transition):
    q = sp.Matrix(sp.symbols("x z"))
    qd = sp.Matrix(sp.symbols("xdot zdot"))
    m = sp.Symbol("m")
    M, Q = sp.diag(m, m), sp.Matrix([0, -9.81 * m])
    modes = [Mode("air", LagrangianDynamics(M, Q)),
             Mode("ground", LagrangianDynamics(M, Q, ("foot",)))]
    return make_model("tiny", states=list(q) + list(qd), inputs=[], parameters=[m],
                      nominal_parameters=[1.0], coordinates=list(q), velocities=list(qd),
                      contact_points={"foot": q}, modes=modes,
                      transitions=[Transition("air", "ground", guard=q[1], **transition)])


def test_user_model_impact_constraints_are_validated():
    lx, lz = sp.symbols("foot_Lx foot_Lz")
    model = _tiny_model(reset=PlasticImpact(), constraints=constraints(cone=0.3 * lz - lx))
    assert model.transition_impulse_symbols(model.transitions[0]) == (lx, lz)
    with pytest.raises(ModelError, match="foot_Lx, foot_Lz"):
        _tiny_model(reset=PlasticImpact(), constraints=constraints(cone=sp.Symbol("foot_Fz")))
    with pytest.raises(ModelError, match="PlasticImpact"):
        _tiny_model(reset="identity", constraints=constraints(cone=lz))


def test_user_model_impulse_compiled():
    """A point mass landing with velocity (v_x, v_z): Λ = −m (v_x, v_z) (it stops), and the
    model's own cone row 0.3 Λ_z − Λ_x, with its derivatives."""
    from sqp_robust.model.usermodel import compile_model

    lx, lz = sp.symbols("foot_Lx foot_Lz")
    compiled = compile_model(_tiny_model(reset=PlasticImpact(),
                                         constraints=constraints(cone=0.3 * lz - lx)))
    tr = compiled.transition("air", "ground")
    assert tr.constraint_names == ("cone",) and tr.impulse_names == ("foot_Lx", "foot_Lz")
    y = compiled.stack(np.array([0.1, 0.0, 0.4, -2.0]), np.zeros(0), np.array([1.5]), 0.0)
    np.testing.assert_allclose(tr.impulse(y).value, [-0.6, 3.0], atol=1e-12)
    np.testing.assert_allclose(tr.constraints(y).value, [0.3 * 3.0 + 0.6], atol=1e-12)
    check_derivatives(tr.constraints, y[None] + 0.01 * np.arange(y.size))
