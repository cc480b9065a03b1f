"""The built-in planar quadruped (models/planar_quadruped.py, PROBLEMS.md §3) built from its URDF.

``models/urdf/planar_quadruped.urdf`` describes the robot;
:mod:`sqp_robust.model.urdf_planar` derives M(q, p), gravity and the velocity terms in the
built-in's coordinates (absolute joint angles α, β measured from the body's x-axis).  This
file adds what a URDF does not hold — the joint springs and dampers Q_j = τ_j − k (q_j −
rest) − b q̇_j, which act on the absolute joint coordinates as in the built-in — and the
modes, transitions and constraints, so that the model has the built-in's name, states,
inputs, parameters and constraints and the same generated dynamics (tests/model/test_urdf.py):

    sqp-robust solve planar_quadruped --model-file examples/urdf_planar_quadruped.py
"""

import math
from pathlib import Path

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, LinkInertia, LinkMass, Mode, Parameter,
                              PlasticImpact, Transition, constraints, impact_cone, make_model,
                              planar_robot, read_urdf)

# the description this model is built from (the code cache keys on its content too)
DATA_FILES = ("../models/urdf/planar_quadruped.urdf",)
FRICTION = 0.5
REST = {"alpha_f": -3 * math.pi / 4, "beta_f": -math.pi / 4,
        "alpha_r": -3 * math.pi / 4, "beta_r": -math.pi / 4}
JOINT_NAMES = {"front_hip": "alpha_f", "front_knee": "beta_f",
               "rear_hip": "alpha_r", "rear_knee": "beta_r"}
# the built-in's units (models/planar_quadruped.py), for axis labels
UNITS = {"m": "kg", "I": "kg m²", "k": "N m/rad", "b": "N m s/rad",
         "x": "m", "z": "m", "theta": "rad", **{j: "rad" for j in JOINT_NAMES.values()},
         "xdot": "m/s", "zdot": "m/s", "thetadot": "rad/s",
         **{f"{j}dot": "rad/s" for j in JOINT_NAMES.values()},
         **{f"tau_{j}": "N m" for j in JOINT_NAMES.values()},
         "front_Fz": "N", "rear_Fz": "N", "front_height": "m", "rear_height": "m",
         **{f"{leg}_slip_{side}": "N" for leg in ("front", "rear") for side in ("pos", "neg")},
         **{f"{leg}_impulse_z": "N s" for leg in ("front", "rear")},
         **{f"{leg}_impact_slip_{side}": "N s" for leg in ("front", "rear")
            for side in ("pos", "neg")}}



def robot():
    """The PlanarRobot: uncertain body mass m and pitch inertia I, joint stiffness k and
    damping b (parameters of the springs this file adds)."""
    description = read_urdf(Path(__file__).parent / DATA_FILES[0])
    return planar_robot(description, base="floating", coordinates="absolute",
                        names=JOINT_NAMES,
                        uncertain=[LinkMass("body", "m", delta=0.2),
                                   LinkInertia("body", "I", delta=0.02),
                                   Parameter("k", 15.0, delta=2.0),
                                   Parameter("b", 0.2, delta=0.02)])


def build_model():
    rb = robot()
    q, qd = rb.coordinates, rb.velocities
    joints = [str(s) for s in q[3:]]
    u = sp.symbols([f"tau_{j}" for j in joints])
    k, b = sp.symbols("k b")
    speeds = dict(zip(joints, qd[3:]))
    springs = {j: u_j - k * (q_j - sp.Float(REST[j])) - b * speeds[j]
               for j, u_j, q_j in zip(joints, u, q[3:])}
    mass, forces = rb.mass_matrix, rb.passive_forces + rb.coordinate_forces(springs)
    front, rear = rb.point("front_foot"), rb.point("rear_foot")
    fx, fz, rx, rz = sp.symbols("front_Fx front_Fz rear_Fx rear_Fz")
    mu = sp.Float(FRICTION)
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
        "planar_quadruped", states=list(q) + list(qd), inputs=u, parameters=rb.parameters,
        nominal_parameters=rb.nominal_parameters, coordinates=q, velocities=qd,
        contact_points={"front": front, "rear": rear},
        modes=[flight, front_stance, double_stance],
        transitions=[
            Transition("flight", "front_stance", guard=front[1], reset=PlasticImpact(),
                       constraints=impact_cone(("front",), mu)),
            Transition("front_stance", "double_stance", guard=rear[1], reset=PlasticImpact(),
                       constraints=impact_cone(("front", "rear"), mu))],
        description="Planar quadruped with parallel-elastic joints landing, built from "
                    "models/urdf/planar_quadruped.urdf", units=UNITS)
