"""A running SLIP landing: a planar spring-loaded inverted pendulum with horizontal motion.

A point-mass body (mass m, uncertain) on a massless spring leg (stiffness k, uncertain, rest
length ℓ₀ = 0.3 m) with a force actuator along the leg.  It arrives running in flight, places
its foot at the leg angle φ (an input of the flight: the foot is ahead of the body for φ > 0),
touches down and must come to rest on its leg within the stance (the problem file: at 0.25 m,
about the static compression ℓ₀ − mg/k) — without its foot slipping (friction coefficient
μ = 0.8) or lifting off.

States (x, z, ẋ, ż, x_f) [m, m, m/s, m/s, m]: body position and velocity, and the foot's
ground position (set at touchdown, constant in stance; unused in flight).  Inputs (φ [rad],
u [N]): the leg angle in flight and the actuator force in stance (a problem fixes the unused
one of each mode to 0).  Parameters (m [kg], k [N/m]).

* **flight**: ẍ = 0, z̈ = −g; the foot hangs at (x + ℓ₀ sin φ, z − ℓ₀ cos φ).
* **touchdown** flight → stance: guard = foot height z − ℓ₀ cos φ (depends on the input, as
  the vertical SLIP's does); reset: x_f⁺ = x + ℓ₀ sin φ, the rest unchanged.
* **stance**: with d = (x − x_f, z), ℓ = ‖d‖ and the leg force F = k (ℓ₀ − ℓ) + u along d,
  m (ẍ, z̈) = F d/ℓ − m g (0, 1).  The ground pushes the foot with (F_x, F_z) = F d/ℓ.

Constraints: ``foot_height`` (flight, the guard itself: not robust); in stance ``F_z`` ≥ 0 (no
liftoff), ``slip_pos`` = μF_z + F_x ≥ 0 and ``slip_neg`` = μF_z − F_x ≥ 0 (the friction cone)
and ``clearance`` = z − 0.1 ≥ 0 [m] (the body stays clear of the ground).
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81             # m/s²
REST_LENGTH = 0.3          # ℓ₀ [m]
FRICTION = 0.8             # μ
MIN_HEIGHT = 0.1           # [m]
NOMINAL_PARAMETERS = (1.0, 200.0)      # (m [kg], k [N/m])
X0 = (0.0, 0.4, 1.0, 0.0, 0.0)         # running at 1 m/s, 0.4 m high, at the apex
UNITS = {"x": "m", "z": "m", "xdot": "m/s", "zdot": "m/s", "x_f": "m", "phi": "rad",
         "u": "N", "F_z": "N", "slip_pos": "N", "slip_neg": "N", "clearance": "m",
         "foot_height": "m"}


def build_model():
    x, z, xd, zd, xf = sp.symbols("x z xdot zdot x_f")
    phi, u = sp.symbols("phi u")
    m, k = sp.symbols("m k")
    g, l0, mu = sp.Float(GRAVITY), sp.Float(REST_LENGTH), sp.Float(FRICTION)
    foot_height = z - l0 * sp.cos(phi)
    dx = x - xf
    length = sp.sqrt(dx ** 2 + z ** 2)
    force = k * (l0 - length) + u
    fx, fz = force * dx / length, force * z / length
    flight = Mode("flight", ExplicitDynamics(sp.Matrix([xd, zd, 0, -g, 0])),
                  constraints(foot_height=foot_height))
    stance = Mode("stance", ExplicitDynamics(sp.Matrix([xd, zd, fx / m, fz / m - g, 0])),
                  constraints(F_z=fz, slip_pos=mu * fz + fx, slip_neg=mu * fz - fx,
                              clearance=z - sp.Float(MIN_HEIGHT)))
    touchdown = Transition("flight", "stance", guard=foot_height,
                           reset=sp.Matrix([x, z, xd, zd, x + l0 * sp.sin(phi)]))
    return make_model(
        "running_slip", states=[x, z, xd, zd, xf], inputs=[phi, u], parameters=[m, k],
        nominal_parameters=NOMINAL_PARAMETERS, modes=[flight, stance], transitions=[touchdown],
        description="Planar SLIP landing from a run and stopping over its foot (user model)")


def touchdown_time(phi, x0=X0):
    """Time at which the foot, held at leg angle ``phi`` [rad], reaches the ground from x0
    (closed form of the ballistic flight): the problem's initial-guess δt is this / N."""
    import math

    z0, zd0 = x0[1], x0[3]
    drop = z0 - REST_LENGTH * math.cos(phi)
    return (zd0 + math.sqrt(zd0 ** 2 + 2 * GRAVITY * drop)) / GRAVITY
