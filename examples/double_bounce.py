"""A parcel bounced off a trampoline onto a conveyor: two touchdowns (user model, issue 33).

Written from docs/writing-a-model.md.  A parcel (mass m [kg]) with a horizontal drive u_x and
an upward thruster u_z [N] is released at 0.8 m above the ground moving forward at 1 m/s.  It
falls onto a trampoline that throws it back up (the vertical velocity reversed and scaled by
the coefficient of restitution e, uncertain), flies under a 0.55 m ceiling, lands on a belt
(a plastic impact: the vertical velocity is lost) and rolls on it under Coulomb friction μN,
N = m g − u_z, to be handed over at x = 1.6 m with 0.2 m/s before the belt's end at 1.7 m.

States (x, z, ẋ, ż) [m, m, m/s, m/s]; inputs (u_x, u_z) [N]; parameters (m, e, μ).  Modes
``fall`` → ``rebound`` (touchdown 1 on the trampoline, reset ż⁺ = −e ż⁻) → ``belt``
(touchdown 2, ż⁺ = 0).  Both guards are the height z.  Constraints: ``height`` = z in the
flight modes (the guard: not robust), ``ceiling`` = 0.55 − z in ``rebound``, and on the belt
``N`` ≥ 0, ``forward`` = ẋ ≥ 0 and ``edge`` = 1.7 − x ≥ 0.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81   # m/s²
CEILING = 0.55   # m
BELT_END = 1.7   # m


def build_model():
    x, z, xd, zd = sp.symbols("x z xdot zdot")
    ux, uz = sp.symbols("u_x u_z")
    m, e, mu = sp.symbols("m e mu")
    g = sp.Float(GRAVITY)
    flying = sp.Matrix([xd, zd, ux / m, uz / m - g])
    normal = m * g - uz
    fall = Mode("fall", ExplicitDynamics(flying), constraints(height=z))
    rebound = Mode("rebound", ExplicitDynamics(flying),
                   constraints(height=z, ceiling=sp.Float(CEILING) - z))
    belt = Mode("belt", ExplicitDynamics(sp.Matrix([xd, 0, (ux - mu * normal) / m, 0])),
                constraints(N=normal, forward=xd, edge=sp.Float(BELT_END) - x))
    return make_model(
        "double_bounce", states=[x, z, xd, zd], inputs=[ux, uz], parameters=[m, e, mu],
        nominal_parameters=[1.0, 0.6, 0.3], modes=[fall, rebound, belt],
        transitions=[Transition("fall", "rebound", guard=z, reset=sp.Matrix([x, z, xd, -e * zd])),
                     Transition("rebound", "belt", guard=z, reset=sp.Matrix([x, z, xd, 0]))],
        description="Parcel bounced off a trampoline onto a belt: two touchdowns (user model)",
        units={"x": "m", "z": "m", "xdot": "m/s", "zdot": "m/s", "u_x": "N", "u_z": "N",
               "m": "kg", "e": "1", "mu": "1", "height": "m", "ceiling": "m", "N": "N",
               "forward": "m/s", "edge": "m"})
