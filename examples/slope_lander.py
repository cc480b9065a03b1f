"""A spring-legged lander touching down on a slope: a user model written from
docs/writing-a-model.md (not tuned for the solver).

A planar body (mass m, uncertain; pitch inertia I_b = 0.02 kg m²) with one telescopic leg at
its centre: leg angle φ from the body's x-axis, driven by a hip torque τ (a rotor of inertia
J_r = 0.002 kg m² turning at the leg's absolute rate), leg length ℓ on a spring (stiffness k,
uncertain; rest length ℓ₀ = 0.3 m; damping b = 4 N s/m) in parallel with a leg actuator force
f.  A foot of mass m_f = 0.1 kg sits at the leg's end.  The ground is a straight slope of
angle γ through (0, h) — both uncertain (terrain the robot has only estimated).  The lander
arrives moving downhill at 0.6 m/s, touches down (a plastic impact pins the foot), and must
come to rest standing on its leg, body level and leg vertical, without slipping (μ = 0.7,
in the slope's frame), lifting the foot, or bottoming the leg out.

Generalised coordinates q = (x, z, θ, φ, ℓ) [m, m, rad, rad, m]; state (q, q̇).  Inputs
(τ [N m], f [N]).  Parameters (m [kg], k [N/m], γ [rad], h [m]).

Modes ``flight`` → ``stance`` (foot pinned; (foot_Fx, foot_Fz) [N] the ground's force on the
foot in world axes).  Touchdown guard: the foot's height above the slope, along its normal.
Constraints in stance, in the slope's frame (normal n = (−sin γ, cos γ), tangent
t = (cos γ, sin γ)): ``F_normal`` ≥ 0 (no liftoff), ``slip_up``/``slip_down`` = μF_n ± F_t ≥ 0,
``leg_travel`` = ℓ − 0.2 m ≥ 0; at the impact the impulse in the slope's cone.

The problem's guess (examples/slope_lander.json) swings the leg forward in flight (τ = 0.5 N m)
so that the foot lands ahead of the body, as a capture step must; stance starts from zero
inputs.  (From an all-zero guess the leg lands vertical and the body topples over the foot.)
"""

import math

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, Mode, PlasticImpact, Transition, constraints,
                              make_model)

GRAVITY = 9.81            # m/s²
BODY_INERTIA = 0.02       # I_b [kg m²]
ROTOR_INERTIA = 0.002     # J_r [kg m²]
FOOT_MASS = 0.1           # m_f [kg]
REST_LENGTH = 0.3         # ℓ₀ [m]
LEG_DAMPING = 4.0         # b [N s/m]
MIN_LENGTH = 0.2          # [m]
FRICTION = 0.7            # μ
NOMINAL_PARAMETERS = (2.0, 800.0, -0.15, 0.0)     # (m, k, γ, h): downhill in +x
COORDINATES = ("x", "z", "theta", "phi", "ell")
Q0 = (0.0, 0.35, 0.0, -math.pi / 2, REST_LENGTH)    # foot 5 cm above the slope's origin
QDOT0 = (0.6, 0.0, 0.0, 0.0, 0.0)
UNITS = {"x": "m", "z": "m", "theta": "rad", "phi": "rad", "ell": "m",
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s", "phidot": "rad/s",
         "elldot": "m/s", "tau": "N m", "f_leg": "N", "m": "kg", "k": "N/m",
         "gamma": "rad", "h": "m", "clearance": "m", "F_normal": "N", "slip_up": "N",
         "slip_down": "N", "leg_travel": "m"}


def foot_position(q):
    """p_foot = (x, z) + ℓ (cos(θ+φ), sin(θ+φ))."""
    x, z, theta, phi, ell = q
    return sp.Matrix([x + ell * sp.cos(theta + phi), z + ell * sp.sin(theta + phi)])


def slope_frame(vector, gamma):
    """(normal, tangential) components of a world-frame (x, z) vector on the slope γ."""
    return (-sp.sin(gamma) * vector[0] + sp.cos(gamma) * vector[1],
            sp.cos(gamma) * vector[0] + sp.sin(gamma) * vector[1])


def build_model():
    q = sp.Matrix(sp.symbols(COORDINATES))
    qd = sp.Matrix(sp.symbols([f"{name}dot" for name in COORDINATES]))
    tau, f_leg = sp.symbols("tau f_leg")
    m, k, gamma, h = sp.symbols("m k gamma h")
    g, mu = sp.Float(GRAVITY), sp.Float(FRICTION)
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
    # the hip torque turns the leg and is reacted on the body; the leg force acts along ℓ
    leg = f_leg + k * (sp.Float(REST_LENGTH) - q[4]) - sp.Float(LEG_DAMPING) * qd[4]
    forces = sp.simplify(conservative + sp.Matrix([0, 0, 0, tau, leg]))
    clearance = slope_frame(foot - sp.Matrix([0, h]), gamma)[0]
    fn, ft = slope_frame(sp.symbols("foot_Fx foot_Fz"), gamma)
    ln, lt = slope_frame(sp.symbols("foot_Lx foot_Lz"), gamma)
    flight = Mode("flight", LagrangianDynamics(mass, forces), constraints(clearance=clearance))
    stance = Mode("stance", LagrangianDynamics(mass, forces, ("foot",)),
                  constraints(F_normal=fn, slip_up=mu * fn + ft, slip_down=mu * fn - ft,
                              leg_travel=q[4] - sp.Float(MIN_LENGTH)))
    touchdown = Transition("flight", "stance", guard=clearance, reset=PlasticImpact(),
                           constraints=constraints(impulse_normal=ln,
                                                   impact_slip_up=mu * ln + lt,
                                                   impact_slip_down=mu * ln - lt))
    return make_model(
        "slope_lander", states=list(q) + list(qd), inputs=[tau, f_leg],
        parameters=[m, k, gamma, h], nominal_parameters=NOMINAL_PARAMETERS,
        coordinates=list(q), velocities=list(qd), contact_points={"foot": foot},
        modes=[flight, stance], transitions=[touchdown], units=UNITS,
        description="Spring-legged lander touching down on an uncertain slope (user model)")


def touchdown_time():
    """The unloaded touchdown time from (Q0, QDOT0) at the nominal slope: the leg stays at
    rest length in free fall, so the foot's clearance is a quadratic in t."""
    _, _, gamma, h = NOMINAL_PARAMETERS
    x_f, z_f = Q0[0], Q0[1] - REST_LENGTH
    a = -math.cos(gamma) * GRAVITY / 2
    b = -math.sin(gamma) * QDOT0[0]
    c = -math.sin(gamma) * x_f + math.cos(gamma) * (z_f - h)
    return (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)

