"""A rimless-wheel walker with an ankle torque: stance → stance → stance, two heel strikes
with an angular reset (user model, issue 33; written from docs/writing-a-model.md).

A point mass m [kg] at the hip on massless legs of length l [m] held at a fixed split angle
2α (α = 0.25 rad): an inverted pendulum over the stance foot, driven by an ankle torque u
[N m] (positive pushes the hip forward).  The stance angle θ [rad] is the stance leg's angle
from the vertical, positive with the hip ahead of the foot:

    m l² θ̈ = m g l sin θ + u.

The leading foot strikes the ground at θ = α on level ground; the ground there lies h [m]
lower (a step down; h < 0 a step up), so the heel-strike guard is the leading foot's height
above it, l cos θ − l cos(θ − 2α) + h (it falls through 0 as θ grows).  The strike is an
instantaneous exchange of legs: the new stance angle is θ − 2α and the angular momentum about
the new foot is conserved (the trailing foot leaves the ground, the ankle torque is finite),
so θ̇⁺ = cos(2α) θ̇⁻ — an explicit reset.  The second strike is on level ground (h = 0).

Ground force on the stance foot (massless legs: the force on the hip), F = m a_hip − m g:

    F_x = m l (θ̈ cos θ − θ̇² sin θ),   F_z = m g − m l (θ̈ sin θ + θ̇² cos θ).

The foot's sole reaches d_heel = 0.08 m behind and d_toe = 0.12 m ahead of the ankle, so the
centre of pressure stays on the sole while d_heel F_z − u ≥ 0 (``cop_heel``) and
d_toe F_z + u ≥ 0 (``cop_toe``); friction μ = 0.6: μF_z ± F_x ≥ 0.

States (θ, θ̇) [rad, rad/s]; input u [N m]; parameters (m [kg], l [m], h [m]).
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81        # m/s²
HALF_SPLIT = 0.25     # α [rad]
HEEL = 0.08           # d_heel [m]
TOE = 0.12            # d_toe [m]
FRICTION = 0.6        # μ
NOMINAL_PARAMETERS = (5.0, 0.8, 0.0)    # (m, l, h)


def stance_mode(name, theta, thetadot, u, m, l):
    """The inverted pendulum over one stance foot with its ground-force constraints."""
    g = sp.Float(GRAVITY)
    accel = g / l * sp.sin(theta) + u / (m * l ** 2)
    fx = m * l * (accel * sp.cos(theta) - thetadot ** 2 * sp.sin(theta))
    fz = m * g - m * l * (accel * sp.sin(theta) + thetadot ** 2 * sp.cos(theta))
    mu = sp.Float(FRICTION)
    return Mode(name, ExplicitDynamics(sp.Matrix([thetadot, accel])),
                constraints(F_z=fz, slip_fwd=mu * fz - fx, slip_back=mu * fz + fx,
                            cop_heel=sp.Float(HEEL) * fz - u, cop_toe=sp.Float(TOE) * fz + u))


def build_model():
    theta, thetadot = sp.symbols("theta thetadot")
    u = sp.Symbol("u")
    m, l, h = sp.symbols("m l h")
    alpha = sp.Float(HALF_SPLIT)
    leading_foot = l * sp.cos(theta) - l * sp.cos(theta - 2 * alpha)
    strike = sp.Matrix([theta - 2 * alpha, sp.cos(2 * alpha) * thetadot])
    modes = [stance_mode(name, theta, thetadot, u, m, l)
             for name in ("stance1", "stance2", "stance3")]
    transitions = [Transition("stance1", "stance2", guard=leading_foot + h, reset=strike),
                   Transition("stance2", "stance3", guard=leading_foot, reset=strike)]
    force_units = {name: "N" for name in ("F_z", "slip_fwd", "slip_back")}
    return make_model(
        "ankle_walker", states=[theta, thetadot], inputs=[u], parameters=[m, l, h],
        nominal_parameters=NOMINAL_PARAMETERS, modes=modes, transitions=transitions,
        description="Rimless-wheel walker with an ankle torque, two heel strikes (user model)",
        units={"theta": "rad", "thetadot": "rad/s", "u": "N m", "m": "kg", "l": "m", "h": "m",
               **force_units, "cop_heel": "N m", "cop_toe": "N m"})
