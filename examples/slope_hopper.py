"""A telescopic-leg hopper taking one hop down a slope: flight → stance → flight, with a
liftoff on the ground's normal force (user model, issue 33; written from
docs/writing-a-model.md).

A planar body (mass m [kg], uncertain; pitch inertia I_b = 0.02 kg m²) with one prismatic leg
at its centre: leg angle φ from the body's x-axis, driven by a hip torque τ [N m] (reacted on
the body; a rotor of inertia J_r = 0.002 kg m² turns at the leg's absolute rate), leg length ℓ
on a spring (stiffness k = 800 N/m, rest length ℓ₀ = 0.3 m, damping b = 4 N s/m) in parallel
with a leg actuator force f [N].  A foot of mass m_f = 0.1 kg sits at the leg's end.  The
ground is a slope of angle γ = −0.1 rad (downhill in +x) through (0, h), h uncertain; its
friction coefficient μ is uncertain too.

The hopper arrives at 0.8 m/s with its leg angled forward, touches down (a plastic impact
pins the foot), bounces on its leg, lifts off when the ground stops pushing (the normal force
falls through 0) and must reach the apex of the next flight (ż = 0) with its body level,
still moving forward at 0.8 m/s.

Generalised coordinates q = (x, z, θ, φ, ℓ) [m, m, rad, rad, m]; state (q, q̇).  Inputs
(τ [N m], f [N]).  Parameters (m [kg], μ [1], h [m]).

Modes ``flight1`` → ``stance`` → ``flight2``.  Touchdown guard: the foot's clearance above
the slope along its normal; liftoff guard: the ground's normal force on the foot,
F_n = −sin γ F_x + cos γ F_z (the source mode's contact force).  Constraints in stance, in the
slope's frame (normal (−sin γ, cos γ), tangent (cos γ, sin γ)): ``F_normal`` (the liftoff
guard: not robust, failure ``early_liftoff``), ``slip_up``/``slip_down`` = μF_n ± F_t ≥ 0,
``leg_travel`` = ℓ − 0.2 m ≥ 0; at the impact the impulse in the slope's cone; in flight 2
``clearance`` ≥ 0 (0 at liftoff: no scuffing after it).
"""

import math

import sympy as sp

from sqp_robust.model import (IDENTITY, LagrangianDynamics, Mode, PlasticImpact, Transition,
                              constraints, make_model)

GRAVITY = 9.81            # m/s²
BODY_INERTIA = 0.02       # I_b [kg m²]
ROTOR_INERTIA = 0.002     # J_r [kg m²]
FOOT_MASS = 0.1           # m_f [kg]
STIFFNESS = 800.0         # k [N/m]
REST_LENGTH = 0.3         # ℓ₀ [m]
LEG_DAMPING = 4.0         # b [N s/m]
MIN_LENGTH = 0.2          # [m]
SLOPE = -0.1              # γ [rad]
NOMINAL_PARAMETERS = (2.0, 0.8, 0.0)     # (m, μ, h)
COORDINATES = ("x", "z", "theta", "phi", "ell")
Q0 = (0.0, 0.40, 0.0, -math.pi / 2 + 0.2, REST_LENGTH)   # leg 0.2 rad forward of vertical
QDOT0 = (0.8, 0.0, 0.0, 0.0, 0.0)
UNITS = {"x": "m", "z": "m", "theta": "rad", "phi": "rad", "ell": "m",
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s", "phidot": "rad/s",
         "elldot": "m/s", "tau": "N m", "f_leg": "N", "m": "kg", "mu": "1", "h": "m",
         "clearance": "m", "F_normal": "N", "slip_up": "N", "slip_down": "N",
         "leg_travel": "m"}


def foot_position(q):
    """p_foot = (x, z) + ℓ (cos(θ+φ), sin(θ+φ))."""
    x, z, theta, phi, ell = q
    return sp.Matrix([x + ell * sp.cos(theta + phi), z + ell * sp.sin(theta + phi)])


def slope_frame(vector):
    """(normal, tangential) components of a world-frame (x, z) vector on the slope γ."""
    gamma = sp.Float(SLOPE)
    return (-sp.sin(gamma) * vector[0] + sp.cos(gamma) * vector[1],
            sp.cos(gamma) * vector[0] + sp.sin(gamma) * vector[1])


def lagrangian_terms(q, qd, m, tau, f_leg):
    """M(q) and Q(q, q̇, u) of M q̈ = Q for the body, the rotor, the leg and the foot."""
    g = sp.Float(GRAVITY)
    foot = foot_position(q)
    foot_velocity = foot.jacobian(q) * qd
    T = (m * (qd[0] ** 2 + qd[1] ** 2) / 2 + sp.Float(BODY_INERTIA) * qd[2] ** 2 / 2
         + sp.Float(ROTOR_INERTIA) * (qd[2] + qd[3]) ** 2 / 2
         + sp.Float(FOOT_MASS) * (foot_velocity[0] ** 2 + foot_velocity[1] ** 2) / 2)
    V = m * g * q[1] + sp.Float(FOOT_MASS) * g * foot[1]
    lagrangian = T - V
    momentum = sp.Matrix([lagrangian]).jacobian(qd).T
    mass = sp.simplify(sp.hessian(T, qd))
    conservative = sp.Matrix([lagrangian]).jacobian(q).T - momentum.jacobian(q) * qd
    leg = (f_leg + sp.Float(STIFFNESS) * (sp.Float(REST_LENGTH) - q[4])
           - sp.Float(LEG_DAMPING) * qd[4])
    return mass, sp.simplify(conservative + sp.Matrix([0, 0, 0, tau, leg]))


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    tau, f_leg = sp.symbols("tau f_leg")
    m, mu, h = sp.symbols("m mu h")
    mass, forces = lagrangian_terms(q, qd, m, tau, f_leg)
    foot = foot_position(q)
    clearance = slope_frame(foot - sp.Matrix([0, h]))[0]
    fn, ft = slope_frame(sp.symbols("foot_Fx foot_Fz"))
    ln, lt = slope_frame(sp.symbols("foot_Lx foot_Lz"))
    flight1 = Mode("flight1", LagrangianDynamics(mass, forces), constraints(clearance=clearance))
    stance = Mode("stance", LagrangianDynamics(mass, forces, ("foot",)),
                  constraints(F_normal=fn, slip_up=mu * fn + ft, slip_down=mu * fn - ft,
                              leg_travel=q[4] - sp.Float(MIN_LENGTH)))
    flight2 = Mode("flight2", LagrangianDynamics(mass, forces), constraints(clearance=clearance))
    touchdown = Transition("flight1", "stance", guard=clearance, reset=PlasticImpact(),
                           constraints=constraints(impulse_normal=ln,
                                                   impact_slip_up=mu * ln + lt,
                                                   impact_slip_down=mu * ln - lt))
    liftoff = Transition("stance", "flight2", guard=fn, reset=IDENTITY)
    return make_model(
        "slope_hopper", states=list(q) + list(qd), inputs=[tau, f_leg],
        parameters=[m, mu, h], nominal_parameters=NOMINAL_PARAMETERS,
        coordinates=list(q), velocities=list(qd), contact_points={"foot": foot},
        modes=[flight1, stance, flight2], transitions=[touchdown, liftoff], units=UNITS,
        description="Telescopic-leg hopper, one hop down a slope of uncertain height and "
                    "friction (user model)")
