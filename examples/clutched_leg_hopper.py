"""A point mass on a spring leg whose actuator force ramps from 0 at touchdown (issue 33, lever 4).

Written from docs/writing-a-model.md, as the spring-leg hopper (examples/spring_leg_hopper.py)
with a series-elastic actuator instead of a force source: the actuator force a [N] is a
state, driven at the rate u [N/s] (ȧ = u in stance); the leg is unloaded in flight and its
clutch re-engages at touchdown with a = 0.  So the ground force F = k(ℓ₀ − z) + a is 0 at
touchdown *by construction* — the leg is at its rest length and the actuator unloaded — for
every mass and stiffness: a robust F − ρ_F ≥ 0 at the touchdown instant (or on a branch that
touched down earlier) cannot hold.

States (z, ż, a) [m, m/s, N]; input u [N/s]; parameters (m, k).  Modes ``stance1`` →
``flight`` → ``stance2``; liftoff guard F (from above), touchdown guard z − ℓ₀ with the reset
(z, ż, 0).  Constraints: ``F`` ≥ 0 in stance (stance 1's is its liftoff guard: not robust),
``stroke`` = z − 0.7 ≥ 0, ``foot_height`` = z − ℓ₀ in flight (the guard: not robust).
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, IDENTITY, constraints, make_model

GRAVITY = 9.81      # m/s²
REST_LENGTH = 1.0   # ℓ₀ [m]
MIN_LENGTH = 0.7    # m


def build_model():
    z, zd, a = sp.symbols("z zdot a")
    u = sp.Symbol("u")
    m, k = sp.symbols("m k")
    g, l0 = sp.Float(GRAVITY), sp.Float(REST_LENGTH)
    force = k * (l0 - z) + a
    stance_f = sp.Matrix([zd, force / m - g, u])
    stance1 = Mode("stance1", ExplicitDynamics(stance_f),
                   constraints(F=force, stroke=z - sp.Float(MIN_LENGTH)))
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([zd, -g, 0])),
                  constraints(foot_height=z - l0))
    stance2 = Mode("stance2", ExplicitDynamics(stance_f),
                   constraints(F=force, stroke=z - sp.Float(MIN_LENGTH)))
    return make_model(
        "clutched_leg_hopper", states=[z, zd, a], inputs=[u], parameters=[m, k],
        nominal_parameters=[10.0, 2000.0], modes=[stance1, flight, stance2],
        transitions=[Transition("stance1", "flight", guard=force, reset=IDENTITY),
                     Transition("flight", "stance2", guard=z - l0,
                                reset=sp.Matrix([z, zd, 0]))],
        description="Point mass on a spring leg with a clutched series actuator: the leg "
                    "force ramps from 0 at touchdown (user model)",
        units={"z": "m", "zdot": "m/s", "a": "N", "u": "N/s", "m": "kg", "k": "N/m",
               "F": "N", "stroke": "m", "foot_height": "m"})
