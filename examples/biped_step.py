"""A walking step of a planar biped: single support on leg A → touchdown of leg B → double
support (user model, issue 33; written from docs/writing-a-model.md).

A point-mass body (mass m [kg], uncertain) on two massless telescopic legs of rest length
ℓ₀ = 1 m, each a spring of stiffness k [N/m] (uncertain) with a force actuator along it.
Leg A's foot is on the ground at x = 0; the body vaults over it (an inverted pendulum on a
spring) while the swing leg B is held at the angle φ_B = 0.3 rad ahead of the body.  Leg B
touches down when its foot reaches the ground; the body then decelerates on both legs in the
double support and must end at 0.94 m high moving forward at 0.9 m/s, with no vertical speed.

States (x, z, ẋ, ż, x_B) [m, m, m/s, m/s, m]: body position and velocity and leg B's foot
position (where the swing foot hangs — x + ℓ₀ sin φ_B — in single support, fixed on the ground
in double support).  Inputs (u_A, u_B) [N]: the actuator forces (u_B is fixed to 0 in single
support by the problem).  Parameters (m, k).

* leg i from its foot (x_i, 0) to the body: d_i = (x − x_i, z), ℓ_i = ‖d_i‖,
  F_i = k (ℓ₀ − ℓ_i) + u_i along d_i; m (ẍ, z̈) = Σ F_i d_i/ℓ_i − m g (0, 1).
* **single_support**: leg A only; ẋ_B = ẋ (the swing foot moves with the body).
* **touchdown** single_support → double_support: guard = swing foot height z − ℓ₀ cos φ_B
  (falls through 0); identity reset (x_B is already the foot's position).
* **double_support**: both legs; ẋ_B = 0.

Constraints: ``FA_z`` ≥ 0 (leg A's vertical ground force: no liftoff) and the friction cone of
leg A (``slipA_pos``, ``slipA_neg``, μ = 0.8) in both modes; ``FB_z`` ≥ 0 and leg B's cone in
double support; ``swing_height`` (single support, the guard itself: robust in the problem
file, so the contact-robust tube keeps the swing foot clear at mid-stance,
tubes/guard_clearance.py).  At touchdown leg B is at its rest length, so F_B = u_B there: its force rows need the actuator.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, IDENTITY, constraints, make_model

GRAVITY = 9.81             # m/s²
REST_LENGTH = 1.0          # ℓ₀ [m]
SWING_ANGLE = 0.3          # φ_B [rad]: leg B ahead of the body
FRICTION = 0.8             # μ
NOMINAL_PARAMETERS = (60.0, 15000.0)   # (m [kg], k [N/m])


def _leg(x, z, x_foot, k, u, l0):
    """(F_x, F_z) the ground pushes the body with through one leg [N], and the leg force."""
    dx = x - x_foot
    length = sp.sqrt(dx ** 2 + z ** 2)
    force = k * (l0 - length) + u
    return force * dx / length, force * z / length


def build_model():
    x, z, xd, zd, xb = sp.symbols("x z xdot zdot x_B")
    ua, ub = sp.symbols("u_A u_B")
    m, k = sp.symbols("m k")
    g, l0, mu = sp.Float(GRAVITY), sp.Float(REST_LENGTH), sp.Float(FRICTION)
    fax, faz = _leg(x, z, sp.Float(0.0), k, ua, l0)
    fbx, fbz = _leg(x, z, xb, k, ub, l0)
    swing_height = z - l0 * sp.cos(sp.Float(SWING_ANGLE))
    leg_a = dict(FA_z=faz, slipA_pos=mu * faz + fax, slipA_neg=mu * faz - fax)
    single = Mode("single_support",
                  ExplicitDynamics(sp.Matrix([xd, zd, fax / m, faz / m - g, xd])),
                  constraints(swing_height=swing_height, **leg_a))
    double = Mode("double_support",
                  ExplicitDynamics(sp.Matrix([xd, zd, (fax + fbx) / m, (faz + fbz) / m - g,
                                              0])),
                  constraints(FB_z=fbz, slipB_pos=mu * fbz + fbx, slipB_neg=mu * fbz - fbx,
                              **leg_a))
    touchdown = Transition("single_support", "double_support", guard=swing_height,
                           reset=IDENTITY)
    return make_model(
        "biped_step", states=[x, z, xd, zd, xb], inputs=[ua, ub], parameters=[m, k],
        nominal_parameters=NOMINAL_PARAMETERS, modes=[single, double], transitions=[touchdown],
        description="Planar biped step: single support on leg A, touchdown of leg B, double "
                    "support (user model)",
        units={"x": "m", "z": "m", "xdot": "m/s", "zdot": "m/s", "x_B": "m", "u_A": "N",
               "u_B": "N", "m": "kg", "k": "N/m", "FA_z": "N", "slipA_pos": "N",
               "slipA_neg": "N", "FB_z": "N", "slipB_pos": "N", "slipB_neg": "N",
               "swing_height": "m"})
