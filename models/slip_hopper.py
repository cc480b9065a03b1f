"""Vertical SLIP hopper of the paper §V-A / PROBLEMS.md §2.

A point-mass body on a massless spring leg (stiffness k, rest length ℓ₀) with a force actuator
in parallel.  In flight the actuator force uᵃ sets the leg length ℓ = ℓ₀ + uᵃ/k (uᵃ < 0 is a
preload); touchdown happens when the foot reaches the ground, g = z − (ℓ₀ + uᵃ/k) = 0.
In stance m z̈ = k(ℓ₀ − z) + uˢ − m g and the ground reaction force is F_z = k(ℓ₀ − z) + uˢ.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

REST_LENGTH = 0.25
GRAVITY = 9.81
# units of the named quantities (states, inputs, parameters, constraints), for axis labels
UNITS = {"z": "m", "zdot": "m/s", "u": "N", "m": "kg", "k": "N/m", "F_z": "N",
         "foot_height": "m"}


def build_model():
    z, zd = sp.symbols("z zdot")
    u = sp.Symbol("u")
    m, k = sp.symbols("m k")
    l0, g = sp.Float(REST_LENGTH), sp.Float(GRAVITY)
    leg_length = l0 + u / k
    ground_force = k * (l0 - z) + u
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([zd, -g])),
                  constraints(foot_height=z - leg_length))
    stance = Mode("stance", ExplicitDynamics(sp.Matrix([zd, ground_force / m - g])),
                  constraints(z=z, F_z=ground_force))
    return make_model(
        "slip_hopper",
        states=[z, zd], inputs=[u], parameters=[m, k], nominal_parameters=[1.0, 100.0],
        modes=[flight, stance],
        transitions=[Transition("flight", "stance", guard=z - leg_length)],
        description="Vertical spring-loaded inverted pendulum hopper, flight→stance (paper §V-A)",
        units=UNITS)
