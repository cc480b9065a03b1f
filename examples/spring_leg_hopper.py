"""A point mass on a massless spring leg: stance → flight → stance (user model, issue 33).

Written from docs/writing-a-model.md.  A body of mass m [kg] rides on a massless leg of rest
length ℓ₀ = 1 m: a spring of stiffness k [N/m] with a linear actuator in parallel pushing
with the force u [N].  The body starts in stance, compressed, pushes off, flies and lands on
the same leg, and must come to rest at z = 0.9 m.

States (z, ż) [m, m/s]: the body's height (= the leg length in stance); input u [N];
parameters (m, k).  The ground force of the leg is F = k(ℓ₀ − z) + u [N]: at touchdown the
leg is at its rest length (z = ℓ₀), so F equals the actuator force there — with u = 0 the
force is 0 at touchdown by construction.

Modes ``stance1`` → ``flight`` → ``stance2``.  Liftoff guard: F itself (it reaches 0 from
above); touchdown guard: the foot height z − ℓ₀.  Constraints: ``F`` ≥ 0 in the stance modes
(stance 1's is its liftoff guard, so it cannot be robust), ``stroke`` = z − 0.7 ≥ 0 (the leg
does not bottom out), ``foot_height`` = z − ℓ₀ in flight (the guard: not robust).
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, IDENTITY, constraints, make_model

GRAVITY = 9.81      # m/s²
REST_LENGTH = 1.0   # ℓ₀ [m]
MIN_LENGTH = 0.7    # m


def build_model():
    z, zd = sp.symbols("z zdot")
    u = sp.Symbol("u")
    m, k = sp.symbols("m k")
    g, l0 = sp.Float(GRAVITY), sp.Float(REST_LENGTH)
    force = k * (l0 - z) + u
    stance_f = sp.Matrix([zd, force / m - g])
    stance1 = Mode("stance1", ExplicitDynamics(stance_f),
                   constraints(F=force, stroke=z - sp.Float(MIN_LENGTH)))
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([zd, -g])),
                  constraints(foot_height=z - l0))
    stance2 = Mode("stance2", ExplicitDynamics(stance_f),
                   constraints(F=force, stroke=z - sp.Float(MIN_LENGTH)))
    return make_model(
        "spring_leg_hopper", states=[z, zd], inputs=[u], parameters=[m, k],
        nominal_parameters=[10.0, 2000.0], modes=[stance1, flight, stance2],
        transitions=[Transition("stance1", "flight", guard=force, reset=IDENTITY),
                     Transition("flight", "stance2", guard=z - l0, reset=IDENTITY)],
        description="Point mass on a massless spring leg, stance → flight → stance (user model)",
        units={"z": "m", "zdot": "m/s", "u": "N", "m": "kg", "k": "N/m", "F": "N",
               "stroke": "m", "foot_height": "m"})
