"""The 3-D rigid-body dynamics against Pinocchio (skipped without the ``pin`` package, the dev extra).

Pinocchio loads the same URDF with the ZYX-Euler floating base as a composite root joint
PX–PY–PZ–RZ–RY–RX, so its q and v are ours up to the joints' order (continuous joints as
(cos, sin) in its configuration).  The parameters are written into the URDF text Pinocchio
reads (a link's mass, a centre-of-mass coordinate, a payload as an extra link on a fixed
joint), so its inertias are its own.  At 50 random states each: M (``crba``), the bias forces
(``nonLinearEffects``), point positions, world-aligned Jacobians and J̇v (frame classical
acceleration at a = 0), the free accelerations (``aba``) and the contact-constrained
accelerations and forces (``constraintDynamics``, 3-D point contacts, world-aligned).
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sqp_robust.compiled.rigid3d.contact import RigidBodyDynamics
from sqp_robust.compiled.rigid3d.impact import plastic_impact
from tests.rigid3d_cases import PAYLOAD_AT, SYNTHETIC_3D_URDF, solo, synthetic
from tests.urdf_cases import SOLO_URDF

pin = pytest.importorskip("pinocchio")

TOLERANCE = 1e-10


def _urdf_with(text, masses=(), coms=(), payload=None):
    root = ET.fromstring(text)
    for link in root.iter("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        if name in dict(masses):
            inertial.find("mass").set("value", repr(float(dict(masses)[name])))
        for link_name, axis, value in coms:
            if link_name == name:
                origin = inertial.find("origin")
                xyz = [float(c) for c in origin.get("xyz").split()]
                xyz["xyz".index(axis)] = float(value)
                origin.set("xyz", " ".join(repr(c) for c in xyz))
    if payload is not None:
        parent, mass, at = payload
        ET.SubElement(root, "link", name="payload").append(ET.fromstring(
            f'<inertial><origin xyz="0 0 0"/><mass value="{float(mass)!r}"/><inertia ixx="0" ixy="0" '
            f'ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'))
        joint = ET.SubElement(root, "joint", name="payload_mount", type="fixed")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link="payload")
        ET.SubElement(joint, "origin", xyz=" ".join(repr(c) for c in at))
    return ET.tostring(root, encoding="unicode")


def _pinocchio(text, floating, points):
    if floating:
        root = pin.JointModelComposite()
        for joint in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                      pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
            root.addJoint(joint)
        model = pin.buildModelFromXML(text, root)
    else:
        model = pin.buildModelFromXML(text)
    frames = []
    for c, (link, offset) in enumerate(points):
        frame = model.frames[model.getFrameId(link)]
        placement = frame.placement * pin.SE3(np.eye(3), np.array(offset))
        frames.append(model.addFrame(pin.Frame(f"point{c}", frame.parentJoint,
                                               model.getFrameId(link), placement,
                                               pin.FrameType.OP_FRAME)))
    return model, frames


def _layout(model, coordinates, floating):
    """Our coordinate index → Pinocchio's (idx_q, nq, idx_v) per joint."""
    out = [(k, k, 1, k) for k in range(6)] if floating else []
    for k, name in enumerate(coordinates[6 if floating else 0:], start=6 if floating else 0):
        joint = model.joints[model.getJointId(name)]
        out.append((k, joint.idx_q, joint.nq, joint.idx_v))
    return out


def _to_pin(layout, model, x, v):
    qp, vp = np.zeros(model.nq), np.zeros(model.nv)
    for k, iq, nq, iv in layout:
        qp[iq:iq + nq] = [np.cos(x[k]), np.sin(x[k])] if nq == 2 else [x[k]]
        vp[iv] = v[k]
    return qp, vp


def _errors(tree, fns, text_of, p_of, states=50, seed=0, contact_sets=((),)):
    floating = tree.base == "floating"
    rb = RigidBodyDynamics(fns, floating=floating,
                           actuation=np.eye(tree.n)[:, 6:] if floating else np.eye(tree.n))
    rng = np.random.default_rng(seed)
    errors = {}
    n = tree.n

    def update(key, ours, theirs, relative=False):
        scale = max(1.0, float(np.abs(theirs).max())) if relative else 1.0
        errors[key] = max(errors.get(key, 0.0), float(np.abs(ours - theirs).max()) / scale)

    for _ in range(states):
        p = p_of(rng)
        model, frames = _pinocchio(text_of(p), floating, fns.POINTS)
        data = model.createData()
        layout = _layout(model, tree.coordinates, floating)
        perm = np.zeros((model.nv, n))
        for k, _, _, iv in layout:
            perm[iv, k] = 1.0
        x, v = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)
        if floating:
            x[4] = rng.uniform(-1.4, 1.4)       # away from the Euler singularity
        u = rng.uniform(-2, 2, rb.actuation.shape[1])
        qp, vp = _to_pin(layout, model, x, v)
        mass = pin.crba(model, data, qp)
        update("M", fns.mass_matrix(x, p), perm.T @ (np.triu(mass) + np.triu(mass, 1).T) @ perm)
        update("h", rb.bias_forces(x, v, p), perm.T @ pin.nonLinearEffects(model, data, qp, vp))
        pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        pos, jac = fns.point_positions(x), fns.point_jacobians(x)
        bias = fns.point_accelerations(x, v, np.zeros(n))
        for c, fid in enumerate(frames):
            update("position", pos[c], data.oMf[fid].translation)
            update("J", jac[c], pin.getFrameJacobian(model, data, fid,
                                                     pin.LOCAL_WORLD_ALIGNED)[:3] @ perm)
            update("Jdot v", bias[c], pin.getFrameClassicalAcceleration(
                model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
        tau = perm @ (rb.actuation @ u)
        for contacts in contact_sets:
            ours = rb.constrained(x, v, u, p, contacts)
            acc, lam = _pin_constrained(model, data, qp, vp, tau, [frames[c] for c in contacts])
            update(f"a {len(contacts)} contacts", ours.acceleration, perm.T @ acc, True)
            if contacts:
                update(f"lambda {len(contacts)} contacts", ours.forces, lam, True)
    return errors


def _pin_constrained(model, data, qp, vp, tau, frame_ids):
    if not frame_ids:
        return pin.aba(model, data, qp, vp, tau), None
    models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    for fid in frame_ids:
        frame = model.frames[fid]
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, frame.parentJoint,
                                      frame.placement, pin.LOCAL_WORLD_ALIGNED)
        models.append(cm)
        datas.append(cm.createData())
    pin.initConstraintDynamics(model, data, models, datas)
    acc = pin.constraintDynamics(model, data, qp, vp, tau, models, datas,
                                 pin.ProximalSettings(1e-14, 0.0, 1))
    return acc, data.lambda_c.copy()


def _report(errors):
    assert max(errors.values()) < TOLERANCE, errors


def test_solo12_3d_agrees_with_pinocchio():
    """Solo-12, 18 velocity coordinates: base mass, payload (off-centre), a lower leg's
    centre of mass set at random away from the URDF's in both models."""
    tree, fns = solo()
    text = SOLO_URDF.read_text()

    def text_of(p):
        return _urdf_with(text, masses=[("base_link", p[0])], coms=[("FL_LOWER_LEG", "y", p[2])],
                          payload=("base_link", p[1], PAYLOAD_AT))

    def p_of(rng):
        return np.array([rng.uniform(0.8, 1.5), rng.uniform(0.1, 0.5),
                         rng.uniform(-0.02, 0.03), 0.0])

    errors = _errors(tree, fns, text_of, p_of,
                     contact_sets=((), (0, 1, 2, 3), (0, 3), (1, 2, 4)))
    print(errors)
    assert tree.n == 18
    _report(errors)


@pytest.mark.parametrize("base", ["floating", "fixed"])
def test_synthetic_robot_agrees_with_pinocchio(base):
    """Rotated frames, a prismatic joint along a slanted axis, massive fixed links, an axis
    out of every coordinate plane, continuous joints, parameters away from the URDF's."""
    tree, fns = synthetic(base)

    def text_of(p):
        return _urdf_with(SYNTHETIC_3D_URDF, masses=[("arm", p[0])], coms=[("arm", "z", p[1])])

    def p_of(rng):
        return np.array([rng.uniform(0.3, 0.9), rng.uniform(0.05, 0.15)])

    contacts = ((), (0, 1, 2)) if base == "floating" else ((),)
    _report(_errors(tree, fns, text_of, p_of, contact_sets=contacts))


def test_solo12_plastic_impacts_agree_with_pinocchio():
    """Plastic impacts of one, two and four feet against Pinocchio's ``impulseDynamics``
    (its own Jacobians, restitution 0), 50 random states, parameters as above."""
    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    text = SOLO_URDF.read_text()
    rng = np.random.default_rng(4)
    errors = {}
    for _ in range(50):
        p = np.array([rng.uniform(0.8, 1.5), rng.uniform(0.1, 0.5), rng.uniform(-0.02, 0.03),
                      0.0])
        model, frames = _pinocchio(_urdf_with(text, masses=[("base_link", p[0])],
                                              coms=[("FL_LOWER_LEG", "y", p[2])],
                                              payload=("base_link", p[1], PAYLOAD_AT)),
                                   True, fns.POINTS)
        data = model.createData()
        layout = _layout(model, tree.coordinates, True)
        assert all(k == iv for k, _, _, iv in layout)     # Solo: the same order as ours
        x, v = rng.uniform(-np.pi, np.pi, 18), rng.uniform(-3, 3, 18)
        x[4] = rng.uniform(-1.4, 1.4)
        qp, vp = _to_pin(layout, model, x, v)
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        for contacts in ((0,), (0, 3), (0, 1, 2, 3)):
            J = np.vstack([pin.getFrameJacobian(model, data, frames[c],
                                                pin.LOCAL_WORLD_ALIGNED)[:3] for c in contacts])
            after = pin.impulseDynamics(model, data, qp, vp, J, 0.0, 0.0)
            ours = plastic_impact(rb, x, v, p, contacts)
            for key, a, b in ((f"v+ {len(contacts)}", ours.velocity, after),
                              (f"impulse {len(contacts)}", ours.impulses, data.impulse_c)):
                scale = max(1.0, float(np.abs(b).max()))
                errors[key] = max(errors.get(key, 0.0), float(np.abs(a - b).max()) / scale)
    print(errors)
    _report(errors)
