"""Solo-12 in full 3-D (models/urdf/solo12.urdf): a ZYX-Euler floating base and all 12 joints.

The model of ``examples/solo12_3d_landing.json`` (docs/urdf.md, "Planning for a 3-D robot"):
q = (x, y, z, yaw, pitch, roll, FL_HAA, FL_HFE, FL_KFE, FR_…, HL_…, HR_…), 18 coordinates,
36 states; the dynamics are the ``rigid3d`` kind (the tree's generated RNEA/CRBA code,
:func:`sqp_robust.compiled.rigid3d.spatial_robot`), the feet point contacts at the
``*_FOOT`` frames with three force components each.

Actuation as the planar Solo-12 (examples/urdf_robot.py), per joint: τ_j = u_j −
K_p (q_j − q_stand) − K_d q̇_j, one motor's impedance (3 N m/rad, 0.15 N m s/rad), the inputs
u the feedforward torques, constraints ``<joint>_torque_hi/_lo`` keeping τ within the motor's
±2.7 N m.

Uncertain: the base mass ``m_base`` (URDF 1.161 kg ± 0.15), a payload ``m_payload`` on the
base (0.3 ± 0.2 kg) at (0.05, ``y_payload``, 0.04) m with its lateral position ``y_payload``
uncertain (0.04 ± 0.02 m: off-centre to the left, so the landing must resist a roll
moment), and the ground height ``h`` (0 ± 2 cm).

Modes — an order of touchdowns the dynamics make generic.  With roll, two feet do not touch
at one instant for every parameter, so every touchdown is one foot with its own guard
(its height above the ground): ``flight`` → ``FL`` (front left) → ``FL_FR`` (front pair) →
``FL_FR_HL`` (tripod: three feet, the least stance whose support polygon has area, so that
it resists a roll moment), the fourth foot HR held off the ground (a robust height row).
Friction: the cone μF_z ≥ ‖(F_x, F_y)‖ replaced by the inscribed pyramid of 4 facets
(``{foot}_facet0..3`` and the normal force ``{foot}_Fz``, each a robust row), the impact
impulses in the same pyramid (``{foot}_impulse_z``, ``{foot}_impact_facet*``).

    sqp-robust solve examples/solo12_3d_landing.json --model-file examples/solo12_3d.py
"""

from pathlib import Path

import sympy as sp

from sqp_robust.compiled.rigid3d import friction_pyramid, spatial_robot
from sqp_robust.model import (LinkMass, Mode, Parameter, Payload, PlasticImpact, Transition,
                              constraints, make_model, read_urdf)

DATA_FILES = ("../models/urdf/solo12.urdf",)
FRICTION = 0.6
FACETS = 4
KP, KD = 3.0, 0.15      # one motor driver's joint impedance [N m/rad, N m s/rad]
MOTOR_LIMIT = 2.7       # N m
LEGS = ("FL", "FR", "HL", "HR")
STANCE = {**{f"{leg}_HAA": 0.0 for leg in LEGS},
          **{f"{leg}_HFE": (0.8 if leg[0] == "F" else -0.8) for leg in LEGS},
          **{f"{leg}_KFE": (-1.6 if leg[0] == "F" else 1.6) for leg in LEGS}}
MIN_SINK = 0.1          # m/s: the least downward speed of a foot before its touchdown
# the planned sequence: (mode name, feet in contact)
STANCES = (("flight", ()), ("FL", ("FL",)), ("FL_FR", ("FL", "FR")),
           ("FL_FR_HL", ("FL", "FR", "HL")))


def robot():
    """The 3-D Solo-12 (a SpatialRobot) with its uncertain parameters and feet."""
    description = read_urdf(Path(__file__).parent / DATA_FILES[0])
    return spatial_robot(
        description, {leg: f"{leg}_FOOT" for leg in LEGS},
        uncertain=[LinkMass("base_link", "m_base", delta=0.15),
                   Payload("base_link", "m_payload", at=(0.05, sp.Symbol("y_payload"), 0.04),
                           nominal=0.3, delta=0.2),
                   Parameter("y_payload", nominal=0.04, delta=0.02),
                   Parameter("h", nominal=0.0, delta=0.02)])


def build_model():
    return build_model_of(STANCES, "solo12_3d",
                          "Solo-12 (URDF, example-robot-data) in 3-D, landing flight→FL→FL+FR→"
                          "tripod FL+FR+HL with an off-centre payload")


def build_model_of(stances, name, description):
    """The model with the planned sequence ``stances`` ((mode name, feet in contact), …; each
    mode one foot more than the one before): its modes, guards and plastic impacts."""
    rb = robot()
    q, qd = rb.coordinates, rb.velocities
    joints = [str(s) for s in rb.joints]
    u = sp.symbols([f"tau_{j}" for j in joints])
    h = sp.Symbol("h")
    torques = {j: u_j - sp.Float(KP) * (q_j - sp.Float(STANCE[j])) - sp.Float(KD) * qd_j
               for j, u_j, q_j, qd_j in zip(joints, u, rb.joints, qd[6:])}
    forces = rb.joint_forces(torques)
    motors = {}
    for j in joints:
        motors[f"{j}_torque_hi"] = sp.Float(MOTOR_LIMIT) - torques[j]
        motors[f"{j}_torque_lo"] = sp.Float(MOTOR_LIMIT) + torques[j]
    height = {leg: rb.point(leg)[2] - h for leg in LEGS}
    sink = {leg: -rb.point_velocity(leg)[2] for leg in LEGS}
    modes, transitions = [], []
    for i, (mode_name, feet) in enumerate(stances):
        rows = {}
        for leg in feet:
            rows.update(friction_pyramid(leg, FRICTION, FACETS))
        following = stances[i + 1][1] if i + 1 < len(stances) else ()
        for leg in LEGS:
            if leg not in feet:
                rows[f"{leg}_height"] = height[leg]
            if leg in following and leg not in feet:
                rows[f"{leg}_sink"] = sink[leg] - sp.Float(MIN_SINK)
        rows.update(motors)
        modes.append(Mode(mode_name, rb.dynamics(forces, feet), constraints(**rows)))
        if i:
            (source, before), new = stances[i - 1], [leg for leg in feet
                                                    if leg not in stances[i - 1][1]][0]
            cone = {}
            for leg in feet:
                cone.update(friction_pyramid(leg, FRICTION, FACETS, impulse=True))
            transitions.append(Transition(source, mode_name, guard=height[new],
                                          reset=PlasticImpact(), constraints=constraints(**cone)))
    return make_model(
        name, states=list(q) + list(qd), inputs=u, parameters=rb.parameters,
        nominal_parameters=rb.nominal_parameters, coordinates=q, velocities=qd,
        contact_points=rb.contact_points(), modes=modes, transitions=transitions,
        description=description)
