"""A two-link leg with massive links jumping: a user model written from docs/writing-a-model.md.

A planar body (mass m [kg] and pitch inertia I [kg m²]) on one leg at its centre: a thigh and
a shank (each l = 0.25 m long, 0.4 kg, a uniform rod), driven by a hip torque (thigh against
body) and a knee torque (shank against thigh).  It starts crouched and at rest on its foot,
pushes off, lifts off when the ground stops pushing (the normal force reaches 0) and flies to
a target apex.  The ground's friction coefficient μ is uncertain, as are m and I.

Generalised coordinates q = (x, z, θ, α, β) [m, m, rad, rad, rad]: body position and pitch,
thigh and shank angles from the body's x-axis; state (q, q̇).  Inputs (τ_hip, τ_knee) [N m].

Modes ``push`` (foot pinned, contact force (foot_Fx, foot_Fz) [N]) → ``flight``.  Liftoff
guard: foot_Fz.  Constraints: in push ``Fz`` ≥ 0 (the guard itself), the friction cone
``slip_pos`` = μF_z + F_x ≥ 0 and ``slip_neg`` = μF_z − F_x ≥ 0; in flight ``foot_height``
≥ 0 (zero at liftoff) and the knee's range ``knee_range`` = β − α ≥ 0 (the shank never
folds forward past the thigh line: β ≥ α).
"""

import math

import sympy as sp

from sqp_robust.model import IDENTITY, LagrangianDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81            # m/s²
LINK_LENGTH = 0.25        # l [m], thigh and shank
LINK_MASS = 0.4           # m_l [kg], each
ALPHA_CROUCH = -3 * math.pi / 4     # thigh angle of the crouch [rad] (back and down)
BETA_CROUCH = -math.pi / 4          # shank angle of the crouch [rad] (forward and down)
NOMINAL_PARAMETERS = (3.0, 0.06, 0.7)     # (m, I, μ)
COORDINATES = ("x", "z", "theta", "alpha", "beta")
UNITS = {"x": "m", "z": "m", "theta": "rad", "alpha": "rad", "beta": "rad",
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s", "alphadot": "rad/s",
         "betadot": "rad/s", "tau_hip": "N m", "tau_knee": "N m", "m": "kg", "I": "kg m^2",
         "mu": "1", "Fz": "N", "slip_pos": "N", "slip_neg": "N", "foot_height": "m",
         "knee_range": "rad"}


def _points(q):
    """Knee, foot, and the two links' centres of mass, in the world frame."""
    x, z, theta, alpha, beta = q
    l = sp.Float(LINK_LENGTH)
    thigh = sp.Matrix([sp.cos(theta + alpha), sp.sin(theta + alpha)])
    shank = sp.Matrix([sp.cos(theta + beta), sp.sin(theta + beta)])
    hip = sp.Matrix([x, z])
    knee = hip + l * thigh
    return knee, knee + l * shank, hip + l / 2 * thigh, knee + l / 2 * shank


def crouch_height() -> float:
    """Body height with the foot on the ground in the crouch (foot straight below the hip)."""
    return -LINK_LENGTH * (math.sin(ALPHA_CROUCH) + math.sin(BETA_CROUCH))


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    tau_hip, tau_knee = sp.symbols("tau_hip tau_knee")
    m, inertia, mu = sp.symbols("m I mu")
    g, ml, l = sp.Float(GRAVITY), sp.Float(LINK_MASS), sp.Float(LINK_LENGTH)
    knee, foot, c_thigh, c_shank = _points(q)
    v_thigh, v_shank = c_thigh.jacobian(q) * qd, c_shank.jacobian(q) * qd
    rod = ml * l ** 2 / 12
    T = (m * (qd[0] ** 2 + qd[1] ** 2) / 2 + inertia * qd[2] ** 2 / 2
         + ml * (v_thigh.dot(v_thigh) + v_shank.dot(v_shank)) / 2
         + rod * ((qd[2] + qd[3]) ** 2 + (qd[2] + qd[4]) ** 2) / 2)
    V = g * (m * q[1] + ml * (c_thigh[1] + c_shank[1]))
    lagrangian = T - V
    momentum = sp.Matrix([lagrangian]).jacobian(qd).T
    mass = sp.hessian(T, qd)
    conservative = sp.Matrix([lagrangian]).jacobian(q).T - momentum.jacobian(q) * qd
    # the hip torque turns the thigh against the body (acts on α), the knee torque the shank
    # against the thigh (on β, and −τ on α)
    forces = conservative + sp.Matrix([0, 0, 0, tau_hip - tau_knee, tau_knee])
    mass, forces = sp.simplify(mass), sp.simplify(forces)
    fx, fz = sp.symbols("foot_Fx foot_Fz")
    push = Mode("push", LagrangianDynamics(mass, forces, ("foot",)),
                constraints(Fz=fz, slip_pos=mu * fz + fx, slip_neg=mu * fz - fx))
    flight = Mode("flight", LagrangianDynamics(mass, forces),
                  constraints(foot_height=foot[1], knee_range=q[4] - q[3]))
    return make_model(
        "jumping_leg", states=list(q) + list(qd), inputs=[tau_hip, tau_knee],
        parameters=[m, inertia, mu], nominal_parameters=NOMINAL_PARAMETERS,
        coordinates=list(q), velocities=list(qd), contact_points={"foot": foot},
        modes=[push, flight],
        transitions=[Transition("push", "flight", guard=fz, reset=IDENTITY)],
        units=UNITS,
        description="Two-link leg with massive links jumping: push-off, liftoff, flight "
                    "(user model)")
