"""A pogo hopper with a massive foot landing: Lagrangian, plastic impact (user model, issue 33).

Written from docs/writing-a-model.md.  A body (mass M [kg], uncertain) and a foot (m_f =
0.5 kg) are joined by a vertical telescopic leg: a spring (stiffness k [N/m], uncertain,
rest length ℓ₀ = 0.3 m), a damper (b = 10 N s/m) and an actuator force u [N] in parallel,
pushing the body up and the foot down.  The hopper falls at 1 m/s with its foot 0.3 m above
ground of uncertain height h [m]; at touchdown the foot stops (a plastic impact pins it: the
foot's momentum is lost, the body's kept) and the leg must catch the body and bring it to
rest at 0.25 m above the foot without bottoming out or lifting the foot.

Generalised coordinates q = (x, z_b, z_f) [m]: the common horizontal position, body and foot
heights; state (q, q̇).  Input u [N]; parameters (M, k, h).  Modes ``flight`` → ``stance``
(contact point ``foot`` = (x, z_f − h), forces foot_Fx, foot_Fz [N]).  Constraints:
``foot_height`` = z_f − h in flight (the guard: not robust); in stance ``Fz`` ≥ 0 (no
liftoff) and ``stroke`` = z_b − z_f − 0.1 ≥ 0 (the leg does not bottom out).
"""

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, PlasticImpact, Transition, constraints,
                              make_model)

GRAVITY = 9.81       # m/s²
FOOT_MASS = 0.5      # m_f [kg]
REST_LENGTH = 0.3    # ℓ₀ [m]
DAMPING = 10.0       # b [N s/m]
MIN_LENGTH = 0.1     # m
COORDINATES = ("x", "z_b", "z_f")


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    u = sp.Symbol("u")
    big_m, k, h = sp.symbols("M k h")
    g, m_f = sp.Float(GRAVITY), sp.Float(FOOT_MASS)
    x, zb, zf = q
    xd, zbd, zfd = qd
    kinetic = big_m * (xd ** 2 + zbd ** 2) / 2 + m_f * (xd ** 2 + zfd ** 2) / 2
    mass = sp.hessian(kinetic, qd)
    leg = k * (sp.Float(REST_LENGTH) - (zb - zf)) - sp.Float(DAMPING) * (zbd - zfd) + u
    forces = sp.Matrix([0, -big_m * g + leg, -m_f * g - leg])
    foot = sp.Matrix([x, zf - h])
    fz = sp.Symbol("foot_Fz")
    stroke = zb - zf - sp.Float(MIN_LENGTH)
    flight = Mode("flight", LagrangianDynamics(mass, forces), constraints(foot_height=zf - h))
    stance = Mode("stance", LagrangianDynamics(mass, forces, ("foot",)),
                  constraints(Fz=fz, stroke=stroke))
    return make_model(
        "massive_foot_pogo", states=list(q) + list(qd), inputs=[u], parameters=[big_m, k, h],
        nominal_parameters=[2.0, 500.0, 0.0], coordinates=list(q), velocities=list(qd),
        contact_points={"foot": foot}, modes=[flight, stance],
        transitions=[Transition("flight", "stance", guard=zf - h, reset=PlasticImpact())],
        description="Pogo hopper with a massive foot landing (user model, Lagrangian)",
        units={"x": "m", "z_b": "m", "z_f": "m", "xdot": "m/s", "z_bdot": "m/s",
               "z_fdot": "m/s", "u": "N", "M": "kg", "k": "N/m", "h": "m", "Fz": "N",
               "stroke": "m", "foot_height": "m"})
