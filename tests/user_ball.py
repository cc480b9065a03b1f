"""A user's model and problem (a ball with uncertain gravity scale and restitution), written
the way docs/writing-a-model.md says: the fixture of the CLI tests that take ``--model-file``."""

USER_MODEL = '''\
"""A user's model: a ball with uncertain gravity scale k and restitution e."""
import sympy as sp
from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model


def build_model():
    x, v, u = sp.symbols("x v u")
    k, e = sp.symbols("k e")
    rhs = sp.Matrix([v, -k * u])
    return make_model("user_ball", states=[x, v], inputs=[u], parameters=[k, e],
                      nominal_parameters=[1.0, 0.9],
                      modes=[Mode("down", ExplicitDynamics(rhs), constraints(height=x)),
                             Mode("up", ExplicitDynamics(rhs), constraints(height=x))],
                      transitions=[Transition("down", "up", guard=x,
                                              reset=sp.Matrix([x, -e * v]))])
'''

USER_PROBLEM = {
    "model": "user_ball", "x0": [0.5, 0.0], "parameters": {"delta_max": [0.1, 0.05]},
    "modes": [{"name": "down", "intervals": 8, "dt_bounds": [0.001, 0.05],
               "input_lower": [10], "input_upper": [10],
               "initial_guess": {"u": [10], "dt": 0.0395284707521047}},
              {"name": "up", "intervals": 8, "dt_bounds": [0.001, 0.05],
               "input_lower": [10], "input_upper": [10],
               "initial_guess": {"u": [10], "dt": 0.02}}],
    "constraints": [{"mode": "up", "name": "height", "failure": "ground"}]}
