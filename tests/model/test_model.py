"""Model definitions are validated on construction with errors that say what is wrong."""

import pytest
import sympy as sp

from sqp_robust.model import (ExplicitDynamics, LagrangianDynamics, Mode, ModelError,
                              Transition, make_model)

x, v, u, p = sp.symbols("x v u p")


def build(**changes):
    spec = dict(states=[x, v], inputs=[u], parameters=[p], nominal_parameters=[1.0],
                modes=[Mode("a", ExplicitDynamics(sp.Matrix([v, -p * u]))),
                       Mode("b", ExplicitDynamics(sp.Matrix([v, -p])))],
                transitions=[Transition("a", "b", guard=x, reset=sp.Matrix([x, -v]))])
    spec.update(changes)
    return make_model("toy", **spec)


def test_a_valid_model_builds():
    assert build().n_x == 2


@pytest.mark.parametrize("changes, message", [
    (dict(transitions=[Transition("a", "c", guard=x)]), "unknown mode 'c'"),
    (dict(modes=[Mode("a", ExplicitDynamics(sp.Matrix([v])))]), "1 rows for 2 states"),
    (dict(transitions=[Transition("a", "b", guard=x - sp.Symbol("q"))]),
     "uses q, which is not a declared"),
    (dict(transitions=[Transition("a", "b", guard=x, reset=sp.Matrix([x]))]),
     "reset has 1 rows for 2 states"),
    (dict(nominal_parameters=[1.0, 2.0]), "2 nominal parameter values for 1 parameters"),
    (dict(modes=[Mode("a", LagrangianDynamics(sp.Matrix([[1]]), sp.Matrix([u])))]),
     "Lagrangian dynamics need model coordinates"),
])
def test_inconsistent_models_are_rejected(changes, message):
    with pytest.raises(ModelError, match=message):
        build(**changes)


def _hopping_mass(constraint):
    """A point mass on a pinned foot (Lagrangian), with one stance constraint."""
    zq, zd = sp.symbols("zq zd")
    m = sp.Symbol("m")
    stance = Mode("stance", LagrangianDynamics(sp.Matrix([[m]]), sp.Matrix([-9.81 * m + u]),
                                               ("foot",)), (("c", constraint),))
    flight = Mode("flight", LagrangianDynamics(sp.Matrix([[m]]), sp.Matrix([-9.81 * m])),
                  (("c", constraint),))
    return make_model("hop", states=[zq, zd], inputs=[u], parameters=[m],
                      nominal_parameters=[1.0], coordinates=[zq], velocities=[zd],
                      contact_points={"foot": sp.Matrix([0, zq])}, modes=[stance, flight],
                      transitions=[Transition("stance", "flight", guard=zq)])


def test_a_wrong_force_name_says_the_expected_names():
    with pytest.raises(ModelError, match=r"mode stance constraint c uses Fz_foot.*expected "
                                         r"names in mode stance: foot_Fx, foot_Fz"):
        _hopping_mass(sp.Symbol("Fz_foot"))
    with pytest.raises(ModelError, match=r"mode flight holds no contact"):
        _hopping_mass(sp.Symbol("foot_Fz"))
