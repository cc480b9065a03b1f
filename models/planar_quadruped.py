"""Planar quadruped with parallel-elastic joints of the paper §V-B / PROBLEMS.md §3.

Generalised coordinates q = (x, z, θ, α_f, β_f, α_r, β_r): body centre-of-mass position and
pitch, and thigh (α) and shank (β) angles of the front and rear leg pair, both measured from the
body's x-axis.  The legs are massless; each joint coordinate carries a rotor inertia J_r that
rotates with the absolute rate θ̇ + q̇_j, so

    T = ½m(ẋ² + ż²) + ½Iθ̇² + Σ_j ½J_r(θ̇ + q̇_j)²,    V = m g z.

The equations of motion M(p) q̈ = Q(q, q̇, u, p) (+ J_cᵀλ in contact) are derived here from T
and V with Lagrange's equations; M is constant in q, so the Coriolis terms vanish, but they are
derived, not assumed.  Joint torques, springs and dampers act between the body and the leg
coordinate they drive (see :func:`_joint_forces`).  Feet in contact are pinned (holonomic
constraint, contact force λ = (F_x, F_z) applied by the ground on the foot, F_z > 0 pushing up)
and touchdown is a perfectly plastic impact onto all feet in contact after it.  Each impact
carries the friction cone of its impulse Λ = (Λ_x, Λ_z) for every foot in contact after it
(``{foot}_impulse_z`` = Λ_z ≥ 0, ``{foot}_impact_slip_pos/neg`` = μΛ_z ± Λ_x ≥ 0): a foot that
lands with more tangential impulse than μΛ_z slides instead of sticking (issue 37).
"""

import math

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, PlasticImpact, Transition, constraints,
                              impact_cone, make_model)

GRAVITY = 9.81
BODY_LENGTH = 0.4        # L: hips at body-frame (±L/2, 0)
THIGH_LENGTH = 0.15      # l₁
SHANK_LENGTH = 0.15      # l₂
ROTOR_INERTIA = 0.005    # J_r
FRICTION = 0.5           # μ
ALPHA_REST = -3 * math.pi / 4
BETA_REST = -math.pi / 4
NOMINAL_PARAMETERS = (5.0, 0.1, 15.0, 0.2)    # (m, I, k, b)
Q0 = (0.0, 0.25, 0.0, ALPHA_REST, BETA_REST, ALPHA_REST, BETA_REST)
QDOT0 = (0.5, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0)

_COORDINATES = ("x", "z", "theta", "alpha_f", "beta_f", "alpha_r", "beta_r")
_JOINTS = _COORDINATES[3:]
# units of the named quantities (states, inputs, parameters, constraints), for axis labels
UNITS = {"m": "kg", "I": "kg m²", "k": "N m/rad", "b": "N m s/rad",
         "x": "m", "z": "m", "theta": "rad", **{j: "rad" for j in _JOINTS},
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s",
         **{f"{j}dot": "rad/s" for j in _JOINTS}, **{f"tau_{j}": "N m" for j in _JOINTS},
         "front_Fz": "N", "rear_Fz": "N", "front_height": "m", "rear_height": "m",
         **{f"{leg}_slip_{side}": "N" for leg in ("front", "rear") for side in ("pos", "neg")},
         **{f"{leg}_impulse_z": "N s" for leg in ("front", "rear")},
         **{f"{leg}_impact_slip_{side}": "N s" for leg in ("front", "rear")
            for side in ("pos", "neg")}}


def _lagrange_forces(T, V, q, qd):
    """M and the right-hand side ∂L/∂q − (∂²L/∂q̇∂q) q̇ of Lagrange's equations.

    d/dt ∂L/∂q̇ − ∂L/∂q = Q_nc with L = T − V and no explicit time dependence gives
    M q̈ = Q_nc + ∂L/∂q − (∂(∂L/∂q̇)/∂q) q̇ with M = ∂²T/∂q̇².
    """
    lagrangian = T - V
    momentum = sp.Matrix([lagrangian]).jacobian(qd).T
    mass = sp.hessian(T, qd)
    rhs = sp.Matrix([lagrangian]).jacobian(q).T - momentum.jacobian(q) * qd
    return sp.simplify(mass), sp.simplify(rhs)


def _joint_forces(joint_torques, qd):
    """Generalised forces of torques τ_j acting on leg coordinate j and reacted on the body.

    Virtual power: τ_j turns the leg element (absolute rate θ̇ + q̇_j) and −τ_j turns the body
    (rate θ̇), so it acts through the relative rate ω_j = (θ̇ + q̇_j) − θ̇ and its generalised
    force is (∂ω/∂q̇)ᵀ τ — τ_j on q_j and, the reaction cancelling, nothing on θ.  Computed from
    the partial velocities, not typed.
    """
    theta_dot = qd[2]
    relative_rates = sp.Matrix([(theta_dot + qd_j) - theta_dot for qd_j in qd[3:]])
    return relative_rates.jacobian(qd).T * sp.Matrix(joint_torques)


def foot_position(q, sign):
    """p_foot = (x, z) + R(θ)(±L/2, 0) + l₁(cos(θ+α), sin(θ+α)) + l₂(cos(θ+β), sin(θ+β))."""
    x, z, theta = q[0], q[1], q[2]
    alpha, beta = (q[3], q[4]) if sign > 0 else (q[5], q[6])
    half = sp.Float(BODY_LENGTH / 2) * sign
    l1, l2 = sp.Float(THIGH_LENGTH), sp.Float(SHANK_LENGTH)
    return sp.Matrix([
        x + half * sp.cos(theta) + l1 * sp.cos(theta + alpha) + l2 * sp.cos(theta + beta),
        z + half * sp.sin(theta) + l1 * sp.sin(theta + alpha) + l2 * sp.sin(theta + beta)])


def stick_figure(x):
    """Polylines of the robot at state x (for plots): body, and front/rear thigh + shank."""
    import numpy as np

    px, pz, th = x[0], x[1], x[2]
    lines = []
    hips = {}
    for leg, sign, a, b, colour in (("front", 1.0, x[3], x[4], "tab:blue"),
                                    ("rear", -1.0, x[5], x[6], "tab:red")):
        hip = np.array([px + sign * BODY_LENGTH / 2 * np.cos(th),
                        pz + sign * BODY_LENGTH / 2 * np.sin(th)])
        knee = hip + THIGH_LENGTH * np.array([np.cos(th + a), np.sin(th + a)])
        foot = knee + SHANK_LENGTH * np.array([np.cos(th + b), np.sin(th + b)])
        hips[leg] = hip
        lines.append({"points": [hip, knee, foot], "colour": colour, "width": 1.5,
                      "marker": "o", "label": f"{leg} leg"})
    lines.insert(0, {"points": [hips["rear"], hips["front"]], "colour": "k", "width": 3,
                     "label": "body"})
    return lines



def build_model():
    """The hybrid model flight → front_stance → double_stance of PROBLEMS.md §3."""
    q = sp.Matrix(sp.symbols(_COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in _COORDINATES]))
    u = sp.symbols([f"tau_{name}" for name in _JOINTS])
    m, inertia, k, b = sp.symbols("m I k b")
    g, j_r, mu = sp.Float(GRAVITY), sp.Float(ROTOR_INERTIA), sp.Float(FRICTION)

    T = (m * (qd[0] ** 2 + qd[1] ** 2) / 2 + inertia * qd[2] ** 2 / 2
         + sum(j_r * (qd[2] + qd_j) ** 2 / 2 for qd_j in qd[3:]))
    V = m * g * q[1]
    mass, conservative = _lagrange_forces(T, V, q, qd)
    rests = [sp.Float(ALPHA_REST), sp.Float(BETA_REST)] * 2
    joint_torques = [u_j - k * (q_j - rest) - b * qd_j
                     for u_j, q_j, qd_j, rest in zip(u, q[3:], qd[3:], rests)]
    forces = conservative + _joint_forces(joint_torques, qd)

    front, rear = foot_position(q, +1), foot_position(q, -1)
    fx, fz = sp.symbols("front_Fx front_Fz")
    rx, rz = sp.symbols("rear_Fx rear_Fz")

    flight = Mode("flight", LagrangianDynamics(mass, forces),
                  constraints(front_height=front[1], rear_height=rear[1]))
    front_stance = Mode(
        "front_stance", LagrangianDynamics(mass, forces, ("front",)),
        constraints(front_Fz=fz, front_slip_pos=mu * fz + fx, front_slip_neg=mu * fz - fx,
                    rear_height=rear[1]))
    double_stance = Mode(
        "double_stance", LagrangianDynamics(mass, forces, ("front", "rear")),
        constraints(front_Fz=fz, front_slip_pos=mu * fz + fx, front_slip_neg=mu * fz - fx,
                    rear_Fz=rz, rear_slip_pos=mu * rz + rx, rear_slip_neg=mu * rz - rx))
    return make_model(
        "planar_quadruped",
        states=list(q) + list(qd), inputs=u, parameters=[m, inertia, k, b],
        nominal_parameters=NOMINAL_PARAMETERS,
        coordinates=list(q), velocities=list(qd),
        contact_points={"front": front, "rear": rear},
        modes=[flight, front_stance, double_stance],
        transitions=[
            Transition("flight", "front_stance", guard=front[1], reset=PlasticImpact(),
                       constraints=impact_cone(("front",), mu)),
            Transition("front_stance", "double_stance", guard=rear[1], reset=PlasticImpact(),
                       constraints=impact_cone(("front", "rear"), mu))],
        description="Planar quadruped with parallel-elastic joints landing, "
                    "flight→front→double stance (paper §V-B)", units=UNITS)
