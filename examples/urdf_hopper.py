"""A one-legged hopper with massive links from its URDF, landing (user model, issue 33).

Written from docs/writing-a-model.md and docs/urdf.md.  ``urdf_hopper_leg.urdf``: a body of
2 kg (pitch inertia 0.02 kg m²) with a two-link leg of massive links (thigh 0.25 kg, shank
0.15 kg, 0.2 m each).  Planar floating base; coordinates q = (x, z, θ, hip, knee) [m, m, rad,
rad, rad] (the URDF's relative joint values, counter-clockwise positive).  Each joint runs
under an impedance law about the standing pose, τ = u − K_p (q_j − q_stand) − K_d q̇_j, with
the feedforward torques u [N m] the inputs.  Uncertain: the body mass ``m_body`` (2 ± 0.2 kg)
and the ground height ``h`` (0 ± 1 cm).

Modes ``flight`` → ``stance`` (a plastic impact pins the foot; ground force foot_Fx, foot_Fz
[N]).  Touchdown guard: the foot height above the ground.  Constraints: ``foot_height`` in
flight (the guard: not robust); in stance ``Fz`` ≥ 0, ``slip_pos`` = μF_z + F_x ≥ 0 and
``slip_neg`` = μF_z − F_x ≥ 0 (μ = 0.25).
"""

import math
from pathlib import Path

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, LinkMass, Mode, Parameter, PlasticImpact,
                              Transition, constraints, make_model, planar_robot, read_urdf)

DATA_FILES = ("urdf_hopper_leg.urdf",)
FRICTION = 0.25
KP, KD = 10.0, 0.5                              # N m/rad, N m s/rad
STAND = {"hip": -2 * math.pi / 3, "knee": math.pi / 3}   # foot 0.346 m under the hip
UNITS = {"x": "m", "z": "m", "theta": "rad", "hip": "rad", "knee": "rad", "xdot": "m/s",
         "zdot": "m/s", "thetadot": "rad/s", "hipdot": "rad/s", "kneedot": "rad/s",
         "tau_hip": "N m", "tau_knee": "N m", "m_body": "kg", "h": "m", "Fz": "N",
         "slip_pos": "N", "slip_neg": "N", "foot_height": "m"}


def build_model():
    rb = planar_robot(read_urdf(Path(__file__).parent / DATA_FILES[0]), base="floating",
                      coordinates="relative",
                      uncertain=[LinkMass("body", "m_body", delta=0.2),
                                 Parameter("h", nominal=0.0, delta=0.01)])
    q, qd = rb.coordinates, rb.velocities
    u = sp.symbols("tau_hip tau_knee")
    h = sp.Symbol("h")
    torques = {str(q_j): u_j - sp.Float(KP) * (q_j - sp.Float(STAND[str(q_j)]))
               - sp.Float(KD) * qd_j for u_j, q_j, qd_j in zip(u, q[3:], qd[3:])}
    forces = rb.passive_forces + rb.joint_forces(torques)
    foot = rb.point("foot")
    mu = sp.Float(FRICTION)
    fx, fz = sp.symbols("foot_Fx foot_Fz")
    flight = Mode("flight", LagrangianDynamics(rb.mass_matrix, forces),
                  constraints(foot_height=foot[1] - h))
    stance = Mode("stance", LagrangianDynamics(rb.mass_matrix, forces, ("foot",)),
                  constraints(Fz=fz, slip_pos=mu * fz + fx, slip_neg=mu * fz - fx))
    return make_model(
        "urdf_hopper", states=list(q) + list(qd), inputs=list(u), parameters=rb.parameters,
        nominal_parameters=rb.nominal_parameters, coordinates=q, velocities=qd,
        contact_points={"foot": foot}, modes=[flight, stance],
        transitions=[Transition("flight", "stance", guard=foot[1] - h, reset=PlasticImpact())],
        description="One-legged hopper with massive links (URDF) landing (user model)",
        units=UNITS)
