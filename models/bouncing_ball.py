"""Bouncing ball of the paper §IV-A / PROBLEMS.md §1 — the sensitivity validation model.

ẍ = −p₁F with a constant force F (the input), guard g = x − p₃, reset T = (x, −p₂ẋ).  The
parameters p = (p₁, p₂, p₃) are named ``force_scale`` (the force multiplier),
``restitution`` and ``surface_height``.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

# units of the named quantities (states, inputs, parameters, constraints), for axis labels
UNITS = {"x": "m", "xdot": "m/s", "F": "N", "surface_height": "m", "height": "m"}


def build_model():
    x, xd = sp.symbols("x xdot")
    force = sp.Symbol("F")
    p1, p2, p3 = sp.symbols("force_scale restitution surface_height")
    rhs = sp.Matrix([xd, -p1 * force])
    height = constraints(height=x - p3)
    return make_model(
        "bouncing_ball",
        states=[x, xd], inputs=[force], parameters=[p1, p2, p3],
        nominal_parameters=[1.0, 1.0, 0.0],
        modes=[Mode("falling", ExplicitDynamics(rhs), height),
               Mode("rising", ExplicitDynamics(rhs), height)],
        transitions=[Transition("falling", "rising", guard=x - p3,
                                reset=sp.Matrix([x, -p2 * xd]))],
        description="Ball under a constant force bouncing on an uncertain surface (paper §IV-A)",
        units=UNITS)
