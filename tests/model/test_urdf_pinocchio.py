"""The URDF dynamics against Pinocchio (skipped without the ``pin`` package, the dev extra).

Pinocchio loads the same URDF with the planar base as a prismatic-x / prismatic-z / revolute-y
chain (a composite root joint), the held joints locked (``buildReducedModel``).  Our
coordinates map to its (x, z, φ = −θ, URDF joint values; merged joints repeat their primary's
value) linearly, q_pin = S q (continuous joints as (cos, sin) in its configuration), so for
the planar system M = Sᵀ M_pin S, g = Sᵀ g_pin, h = Sᵀ (RNEA(q, v, 0) − g_pin), and the foot
Jacobian J = J_pin S, J̇q̇ the frame's classical acceleration at q̈ = 0.  50 random states each.
"""

import numpy as np
import pytest
import sympy as sp

from sqp_robust.model import LinkCom, LinkInertia, LinkMass, Payload, planar_robot, read_urdf
from tests.urdf_cases import QUADRUPED_URDF, SOLO_FIXED, SOLO_MERGE, SOLO_URDF, SYNTHETIC_URDF

pin = pytest.importorskip("pinocchio")

TOLERANCE = 1e-10


def _pinocchio_model(urdf_text, locked, payloads=(), overrides=()):
    root = pin.JointModelComposite()
    for joint in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
        root.addJoint(joint)
    model = pin.buildModelFromXML(urdf_text, root)
    if locked:
        model = pin.buildReducedModel(model, [model.getJointId(j) for j in locked],
                                      pin.neutral(model))
    for link, mass, at in payloads:         # point masses fixed on a link
        frame = model.frames[model.getFrameId(link)]
        model.inertias[frame.parentJoint] += pin.Inertia(
            mass, frame.placement.act(np.array(at, dtype=float)), np.zeros((3, 3)))
    return model


def _map(rb, model):
    """S with q_pin(tangent) = S q, and the configuration vector of a point q."""
    angles = dict(rb.joint_angles)
    q = rb.coordinates
    names = [model.names[j] for j in range(2, model.njoints)]
    rows = [q[0], q[1], -q[2]] + [angles[n] for n in names]
    matrix = np.array(sp.Matrix(rows).jacobian(q), dtype=float)

    def configuration(x):
        tangent = matrix @ x
        parts = [tangent[:3]]
        for i, j in enumerate(range(2, model.njoints)):
            a = tangent[3 + i]
            parts.append([np.cos(a), np.sin(a)] if model.nqs[j] == 2 else [a])
        return np.concatenate(parts)

    return matrix, configuration


def _max_errors(rb, model, feet, p, states=50, seed=0):
    data = model.createData()
    S, configuration = _map(rb, model)
    q, qd, params = rb.coordinates, rb.velocities, rb.parameters
    subs = dict(zip(params, p))

    def f(expr, args):
        return sp.lambdify(args, sp.Matrix(expr).subs(subs), "numpy")

    mass, gravity = f(rb.mass_matrix, [q]), f(rb.gravity, [q])
    coriolis = f(rb.coriolis, [q, qd])
    jac = {foot: f(rb.point_jacobian(foot), [q]) for foot in feet}
    bias = {foot: f(rb.point_bias(foot), [q, qd]) for foot in feet}
    errors = dict.fromkeys(("M", "gravity", "coriolis", "J", "Jdqd"), 0.0)
    rng = np.random.default_rng(seed)
    zero = np.zeros(model.nv)
    for _ in range(states):
        x, v = rng.uniform(-np.pi, np.pi, len(q)), rng.uniform(-3, 3, len(q))
        qp, vp = configuration(x), S @ v
        m = pin.crba(model, data, qp)
        m = np.triu(m) + np.triu(m, 1).T
        g = pin.computeGeneralizedGravity(model, data, qp)
        h = pin.rnea(model, data, qp, vp, zero) - g
        updates = {"M": S.T @ m @ S - mass(x), "gravity": S.T @ g - gravity(x).ravel(),
                   "coriolis": S.T @ h - coriolis(x, v).ravel()}
        pin.forwardKinematics(model, data, qp, vp, zero)
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        for foot in feet:
            fid = model.getFrameId(foot)
            j_pin = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[[0, 2]]
            a_pin = pin.getFrameClassicalAcceleration(model, data, fid,
                                                      pin.LOCAL_WORLD_ALIGNED).linear[[0, 2]]
            updates[f"J {foot}"] = j_pin @ S - jac[foot](x)
            updates[f"Jdqd {foot}"] = a_pin - bias[foot](x, v).ravel()
        for key, diff in updates.items():
            name = key.split()[0]
            errors[name] = max(errors[name], float(np.abs(diff).max()))
    return errors


def _check(errors):
    assert max(errors.values()) < TOLERANCE, errors


def test_shipped_quadruped_urdf_agrees_with_pinocchio():
    text = QUADRUPED_URDF.read_text()
    model = _pinocchio_model(text, ())
    for coordinates in ("absolute", "relative"):
        rb = planar_robot(read_urdf(QUADRUPED_URDF), coordinates=coordinates,
                          uncertain=[LinkMass("body", "m"), LinkInertia("body", "I")])
        _check(_max_errors(rb, model, ("front_foot", "rear_foot"), rb.nominal_parameters))


def test_solo_reduced_model_agrees_with_pinocchio():
    """The planar Solo-12 of examples/urdf_robot.py (abduction held, left/right merged) with
    a payload on the base, against the full Pinocchio model with the abduction joints
    locked and the same payload."""
    text = SOLO_URDF.read_text()
    at = (0.05, 0.0, 0.05)
    model = _pinocchio_model(text, SOLO_FIXED, payloads=[("base_link", 0.3, at)])
    rb = planar_robot(read_urdf(SOLO_URDF), fixed_joints={j: 0.0 for j in SOLO_FIXED},
                      merge=SOLO_MERGE,
                      uncertain=[LinkMass("base_link", "m_base"),
                                 Payload("base_link", "m_payload", at, nominal=0.3)])
    _check(_max_errors(rb, model, ("FL_FOOT", "HL_FOOT", "FR_FOOT", "HR_FOOT"),
                       rb.nominal_parameters))


def test_solo_unmerged_agrees_with_pinocchio():
    text = SOLO_URDF.read_text()
    model = _pinocchio_model(text, SOLO_FIXED)
    rb = planar_robot(read_urdf(SOLO_URDF), fixed_joints={j: 0.0 for j in SOLO_FIXED})
    assert len(rb.coordinates) == 11
    _check(_max_errors(rb, model, ("FL_FOOT", "HR_FOOT"), ()))


def test_synthetic_robot_agrees_with_pinocchio():
    """Rotated frames, a prismatic joint, fixed links with mass, opposite merged axes and
    parameters (COM, mass, inertia) set to values away from the URDF's in both models."""
    rb = planar_robot(read_urdf(SYNTHETIC_URDF), merge={"right_hip": "left_hip"},
                      uncertain=[LinkMass("arm", "m_arm"), LinkCom("arm", "z", "c_arm")])
    p = (0.7, 0.09)
    text = SYNTHETIC_URDF.replace('<origin xyz="0 0.0 0.12" rpy="0 0.4 0"/><mass value="0.5"/>',
                                  '<origin xyz="0 0.0 0.09" rpy="0 0.4 0"/><mass value="0.7"/>')
    assert text != SYNTHETIC_URDF
    model = _pinocchio_model(text, ())
    _check(_max_errors(rb, model, ("tip", "left", "right"), p))
