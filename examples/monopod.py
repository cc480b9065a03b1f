"""A two-link monopod landing: a user model written from docs/writing-a-model.md.

A planar body (mass m and pitch inertia I, both uncertain) with one leg at its centre: a thigh
(l₁ = 0.2 m) and a shank (l₂ = 0.2 m), massless, driven by a hip and a knee torque, each joint
with a parallel spring-damper (stiffness k and damping b, both uncertain) about its rest angle.
As in the built-in quadruped, every joint coordinate carries a rotor inertia J_r = 0.005 kg m²
turning at its absolute rate, so that the joints have second-order dynamics.  It falls from
flight, lands on its foot (a plastic impact pins the foot) and must come to rest standing, its
joints back at their rest angles, without slipping (friction coefficient μ = 0.6) or lifting
its foot.

Generalised coordinates q = (x, z, θ, α, β) [m, m, rad, rad, rad]: body position and pitch,
thigh and shank angles from the body's x-axis; state (q, q̇).  Inputs (τ_α, τ_β) [N m], reacted
on the body.  Parameters (m [kg], I [kg m²], k [N m/rad], b [N m s/rad]).

Modes ``flight`` → ``stance`` (foot pinned, contact force (foot_Fx, foot_Fz) [N] of the
ground on the foot).  Touchdown guard: the foot height.  Constraints: ``foot_height`` in
flight (the guard itself: not robust); in stance ``Fz`` ≥ 0 (no liftoff), ``slip_pos`` =
μF_z + F_x ≥ 0, ``slip_neg`` = μF_z − F_x ≥ 0 (the friction cone).
"""

import math

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, PlasticImpact, Transition, constraints,
                              make_model)

GRAVITY = 9.81           # m/s²
THIGH_LENGTH = 0.2       # l₁ [m]
SHANK_LENGTH = 0.2       # l₂ [m]
ROTOR_INERTIA = 0.005    # J_r [kg m²]
FRICTION = 0.6           # μ
ALPHA_REST = -2 * math.pi / 3     # thigh rest angle [rad] (back and down)
BETA_REST = -math.pi / 3          # shank rest angle [rad] (forward and down)
NOMINAL_PARAMETERS = (3.0, 0.05, 20.0, 0.3)    # (m, I, k, b)
Q0 = (0.0, 0.40, 0.0, ALPHA_REST, BETA_REST)   # foot 0.054 m above the ground
QDOT0 = (0.3, 0.0, 0.0, 0.0, 0.0)
COORDINATES = ("x", "z", "theta", "alpha", "beta")
UNITS = {"x": "m", "z": "m", "theta": "rad", "alpha": "rad", "beta": "rad",
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s", "alphadot": "rad/s",
         "betadot": "rad/s", "tau_alpha": "N m", "tau_beta": "N m", "Fz": "N",
         "slip_pos": "N", "slip_neg": "N", "foot_height": "m"}


def foot_position(q):
    """p_foot = (x, z) + l₁ (cos(θ+α), sin(θ+α)) + l₂ (cos(θ+β), sin(θ+β))."""
    x, z, theta, alpha, beta = q
    l1, l2 = sp.Float(THIGH_LENGTH), sp.Float(SHANK_LENGTH)
    return sp.Matrix([x + l1 * sp.cos(theta + alpha) + l2 * sp.cos(theta + beta),
                      z + l1 * sp.sin(theta + alpha) + l2 * sp.sin(theta + beta)])


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    tau = sp.symbols("tau_alpha tau_beta")
    m, inertia, k, b = sp.symbols("m I k b")
    g, j_r, mu = sp.Float(GRAVITY), sp.Float(ROTOR_INERTIA), sp.Float(FRICTION)
    # T = ½m(ẋ² + ż²) + ½Iθ̇² + Σ_j ½J_r(θ̇ + q̇_j)², V = m g z (massless links)
    T = (m * (qd[0] ** 2 + qd[1] ** 2) / 2 + inertia * qd[2] ** 2 / 2
         + sum(j_r * (qd[2] + qd_j) ** 2 / 2 for qd_j in qd[3:]))
    V = m * g * q[1]
    lagrangian = T - V
    momentum = sp.Matrix([lagrangian]).jacobian(qd).T
    mass = sp.hessian(T, qd)
    conservative = sp.Matrix([lagrangian]).jacobian(q).T - momentum.jacobian(q) * qd
    # a joint torque turns its leg element and is reacted on the body: it acts on q_j alone
    rests = (sp.Float(ALPHA_REST), sp.Float(BETA_REST))
    joint = [t - k * (q[3 + j] - rests[j]) - b * qd[3 + j] for j, t in enumerate(tau)]
    forces = conservative + sp.Matrix([0, 0, 0] + joint)
    foot = foot_position(q)
    fx, fz = sp.symbols("foot_Fx foot_Fz")
    flight = Mode("flight", LagrangianDynamics(sp.simplify(mass), sp.simplify(forces)),
                  constraints(foot_height=foot[1]))
    stance = Mode("stance", LagrangianDynamics(sp.simplify(mass), sp.simplify(forces),
                                               ("foot",)),
                  constraints(Fz=fz, slip_pos=mu * fz + fx, slip_neg=mu * fz - fx))
    return make_model(
        "monopod", states=list(q) + list(qd), inputs=list(tau), parameters=[m, inertia, k, b],
        nominal_parameters=NOMINAL_PARAMETERS, coordinates=list(q), velocities=list(qd),
        contact_points={"foot": foot}, modes=[flight, stance],
        transitions=[Transition("flight", "stance", guard=foot[1], reset=PlasticImpact())],
        description="Two-link monopod with parallel-elastic joints landing (user model)")


def touchdown_time():
    """Foot touchdown time from (Q0, QDOT0) under zero input: the joints stay at rest, so
    the foot falls with the body (closed form); the initial-guess δt of flight is this / N."""
    drop = Q0[1] + THIGH_LENGTH * math.sin(ALPHA_REST) + SHANK_LENGTH * math.sin(BETA_REST)
    return math.sqrt(2 * drop / GRAVITY)
