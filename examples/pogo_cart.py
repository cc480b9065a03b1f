"""A thrown cart landing on a conveyor: a user model written from docs/writing-a-model.md.

A cart (mass m) with a horizontal drive u_x and an upward thruster u_z is released at 1 m above
a belt whose height h and friction coefficient μ are uncertain.  It flies, lands (a plastic
impact: the vertical velocity is lost, the horizontal one kept) and then rolls on the belt
under Coulomb friction μN with the normal force N = m g − u_z, to be handed over at x = 1.2 m
with 0.2 m/s before the belt's end at x = 1.3 m.

States (x, z, ẋ, ż) [m, m, m/s, m/s]; inputs (u_x, u_z) [N]; parameters (m, h, μ).
Modes ``flight`` → ``belt``; the touchdown guard is the height above the belt, z − h (positive
in flight, crossing zero from above).  Belt constraints: ``N`` ≥ 0 (the cart stays on the
belt), ``forward`` = ẋ ≥ 0 (it keeps rolling forward — the friction law assumes it), ``edge``
= 1.3 − x ≥ 0 (it does not run off the end).  Flight constraint ``clearance`` = z − h is the
guard itself (0 at touchdown), so a problem must not make it robust.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81
BELT_END = 1.3


def build_model():
    x, z, xd, zd = sp.symbols("x z xdot zdot")
    ux, uz = sp.symbols("u_x u_z")
    m, h, mu = sp.symbols("m h mu")
    g = sp.Float(GRAVITY)
    normal_force = m * g - uz
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([xd, zd, ux / m, uz / m - g])),
                  constraints(clearance=z - h))
    belt = Mode("belt", ExplicitDynamics(sp.Matrix([xd, 0, (ux - mu * normal_force) / m, 0])),
                constraints(N=normal_force, forward=xd, edge=sp.Float(BELT_END) - x))
    landing = Transition("flight", "belt", guard=z - h, reset=sp.Matrix([x, z, xd, 0]))
    return make_model(
        "pogo_cart", states=[x, z, xd, zd], inputs=[ux, uz], parameters=[m, h, mu],
        nominal_parameters=[1.0, 0.0, 0.3], modes=[flight, belt], transitions=[landing],
        description="Cart thrown onto a conveyor of uncertain height and friction (user model)")
