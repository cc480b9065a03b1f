"""A box with a reaction wheel that lands on one corner and balances there (a user model
written from docs/writing-a-model.md, for issue 33: a contact the corpus did not have).

A rigid box (half-width a = 0.05 m, half-height b = 0.15 m, mass m and pitch inertia I about
its centre, both uncertain) carries a reaction wheel (inertia J_w = 0.001 kg m²) driven by a
motor torque τ [N m] that is reacted on the box.  It is dropped, tilted, and lands on its
lower-left corner A; the plastic impact pins A (its tangential impulse must lie in the friction
cone, μ = 0.5), and the wheel must then bring the box up onto its balance point — the centre
of mass straight above A, θ* = atan(a/b) — without the corner slipping or lifting and without
the other bottom corner B touching the ground (at height h, uncertain).  In flight the wheel
can already turn the box (angular momentum is conserved, the wheel exchanges it).

Generalised coordinates q = (x, z, θ, φ) [m, m, rad, rad]: centre position, pitch (counter-
clockwise), wheel angle relative to the box; state (q, q̇).  Input τ on φ.  Parameters
(m [kg], I [kg m²], h [m]).

Modes ``flight`` → ``corner`` (A pinned; contact force (A_Fx, A_Fz) [N]).  Touchdown guard:
the height of A above the ground, z_A − h.  Constraints: in flight ``A_height`` (the guard:
not robust) and ``B_height_flight``; on the corner ``A_Fz`` ≥ 0, ``A_slip_pos``/``A_slip_neg``
= μF_z ± F_x ≥ 0 and ``B_height`` = z_B − h ≥ 0 (no second contact); the impact's cone by
``impact_cone``.
"""

import math

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, PlasticImpact, Transition, constraints,
                              impact_cone, make_model)

GRAVITY = 9.81            # m/s²
HALF_WIDTH = 0.05         # a [m]
HALF_HEIGHT = 0.15        # b [m]
WHEEL_INERTIA = 0.001     # J_w [kg m²]
FRICTION = 0.5            # μ
NOMINAL_PARAMETERS = (1.0, 0.00833, 0.0)     # (m, I, h): I = m (a² + b²) / 3
BALANCE_ANGLE = math.atan2(HALF_WIDTH, HALF_HEIGHT)   # θ* [rad]
THETA0 = 0.15             # initial tilt [rad]
CORNER_DROP = 0.05        # initial height of corner A [m]
COORDINATES = ("x", "z", "theta", "phi")
UNITS = {"x": "m", "z": "m", "theta": "rad", "phi": "rad", "xdot": "m/s", "zdot": "m/s",
         "thetadot": "rad/s", "phidot": "rad/s", "tau": "N m", "m": "kg", "I": "kg m^2",
         "h": "m", "A_Fz": "N", "A_slip_pos": "N", "A_slip_neg": "N", "A_height": "m",
         "B_height": "m", "B_height_flight": "m"}


def corner_position(q, sx, sz):
    """Position of the body-frame point (sx·a, sz·b): (x, z) + R(θ)(sx a, sz b)."""
    x, z, theta = q[0], q[1], q[2]
    px, pz = sx * sp.Float(HALF_WIDTH), sz * sp.Float(HALF_HEIGHT)
    return sp.Matrix([x + px * sp.cos(theta) - pz * sp.sin(theta),
                      z + px * sp.sin(theta) + pz * sp.cos(theta)])


def initial_state():
    """Centre position such that corner A is CORNER_DROP above h = 0, at rest, tilted θ₀."""
    a, b = HALF_WIDTH, HALF_HEIGHT
    z0 = CORNER_DROP + a * math.sin(THETA0) + b * math.cos(THETA0)
    return [0.0, z0, THETA0, 0.0, 0.0, 0.0, 0.0, 0.0]


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    tau = sp.Symbol("tau")
    m, inertia, h = sp.symbols("m I h")
    g, j_w, mu = sp.Float(GRAVITY), sp.Float(WHEEL_INERTIA), sp.Float(FRICTION)
    # T = ½m(ẋ² + ż²) + ½Iθ̇² + ½J_w(θ̇ + φ̇)², V = m g z (the wheel's mass is in m)
    T = (m * (qd[0] ** 2 + qd[1] ** 2) / 2 + inertia * qd[2] ** 2 / 2
         + j_w * (qd[2] + qd[3]) ** 2 / 2)
    V = m * g * q[1]
    lagrangian = T - V
    momentum = sp.Matrix([lagrangian]).jacobian(qd).T
    mass = sp.hessian(T, qd)
    forces = (sp.Matrix([lagrangian]).jacobian(q).T - momentum.jacobian(q) * qd
              + sp.Matrix([0, 0, 0, tau]))
    corner_a = corner_position(q, -1, -1)
    corner_b = corner_position(q, 1, -1)
    fx, fz = sp.symbols("A_Fx A_Fz")
    flight = Mode("flight", LagrangianDynamics(mass, forces),
                  constraints(A_height=corner_a[1] - h, B_height_flight=corner_b[1] - h))
    corner = Mode("corner", LagrangianDynamics(mass, forces, ("A",)),
                  constraints(A_Fz=fz, A_slip_pos=mu * fz + fx, A_slip_neg=mu * fz - fx,
                              B_height=corner_b[1] - h))
    touchdown = Transition("flight", "corner", guard=corner_a[1] - h, reset=PlasticImpact(),
                           constraints=impact_cone(("A",), mu))
    return make_model(
        "wheel_box_corner", states=list(q) + list(qd), inputs=[tau],
        parameters=[m, inertia, h], nominal_parameters=NOMINAL_PARAMETERS,
        coordinates=list(q), velocities=list(qd), contact_points={"A": corner_a},
        modes=[flight, corner], transitions=[touchdown], units=UNITS,
        description="Box with a reaction wheel landing on a corner and balancing (user model)")


def touchdown_time():
    """Free-fall time of corner A from CORNER_DROP with τ = 0 (the box does not turn):
    the initial-guess δt of flight is this / N."""
    return math.sqrt(2 * CORNER_DROP / GRAVITY)
