"""A thruster-braked mass landing as softly as it can (tests/tubes/test_transversality.py).

States (z, ż) [m, m/s], input u [N] (thrust), parameters (m [kg], h [m]: the ground height).
Modes ``flight`` → ``landed`` (guard z − h, identity reset; ``landed`` coasts, ż̇ = 0).  The
problem's terminal cost on ż drives the touchdown speed to 0: the optimum is a grazing switch.
"""

import sympy as sp

from sqp_robust.model import IDENTITY, ExplicitDynamics, Mode, Transition, constraints, make_model


def build_model():
    z, zd, u, m, h = sp.symbols("z zdot u m h")
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([zd, u / m - sp.Float(9.81)])),
                  constraints(height=z - h))
    landed = Mode("landed", ExplicitDynamics(sp.Matrix([zd, 0])), constraints(height=z - h))
    return make_model("soft_lander", states=[z, zd], inputs=[u], parameters=[m, h],
                      nominal_parameters=[1.0, 0.0], modes=[flight, landed],
                      transitions=[Transition("flight", "landed", guard=z - h, reset=IDENTITY)])
