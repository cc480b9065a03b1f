"""A URDF robot in 3-D in MuJoCo — Solo-12 first — as a validation tool (issue 35, item 6;
optional ``validate`` extra, ``pip install mujoco``).

:func:`robot_mjcf` writes the MJCF of a :class:`~sqp_robust.model.urdf.UrdfRobot` read from the
same URDF as the project's 3-D dynamics (:mod:`sqp_robust.compiled.rigid3d`): one MuJoCo body
per URDF link (fixed joints are bodies without a joint), the root link on a ``freejoint``,
each link's inertial (mass, centre of mass, full inertia tensor) as the URDF states it, the
movable joints as hinges / slides about the URDF's axis, no joint damping or armature.  An
off-centre payload (a point mass, the project's ``Payload``) is a jointless body on its link.
The URDF has no foot spheres (its feet are meshes, which the project does not read): each
contact point of the project is a sphere of radius :data:`FOOT_RADIUS` centred at its frame, on
a floor at ``h − FOOT_RADIUS`` (h the ground height), so that it touches the floor when the
project's foot point reaches z = h.  The only contacts are foot–floor (elliptic cone).

The joint law: one ``general`` actuator per actuated joint, force
τ = u − k (q − q_rest) − b q̇ (an affine bias; :class:`JointLaw`, default k = b = 0: the input is
the joint torque, as the project's ``B u`` with B the joint rows).

Coordinates.  The project's floating base is q = (x, y, z, ψ, θ, φ, joints) with the ZYX Euler
angles (R = R_z(ψ) R_y(θ) R_x(φ)) and v = q̇; MuJoCo's free joint has qpos = (x, y, z, w, i, j, k)
(a unit quaternion) and qvel = (ṗ in world axes, ω in the body's axes).  With
ω_body = E(θ, φ) (ψ̇, θ̇, φ̇) (:func:`euler_rate_matrix`), the maps are exact:
:func:`to_mujoco` (q, v) → (qpos, qvel), :func:`acceleration_to_mujoco` q̈ → qacc
(ω̇_body = E q̈_Euler + Ė q̇_Euler) and back :func:`acceleration_from_mujoco`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.model.urdf import UrdfRobot

FOOT_RADIUS = 1e-3            # m
PAYLOAD_INERTIA = 1e-12       # kg m²: MuJoCo needs a positive inertia (a point mass has none)


@dataclass(frozen=True)
class JointLaw:
    """τ_j = u_j − stiffness (q_j − rest_j) − damping q̇_j on every actuated joint."""

    stiffness: float = 0.0
    damping: float = 0.0
    rest: Optional[tuple[float, ...]] = None      # one per actuated joint; None: zeros


@dataclass(frozen=True)
class Contact3d:
    """MuJoCo's contact: soft-constraint time constant and damping ratio (``solref``), the
    impedance (``solimp`` d_0 = d_width), friction μ (elliptic cone), the time step."""

    timestep: float = 5e-5
    time_constant: float = 2e-4
    damping_ratio: float = 10.0
    impedance: float = 0.95
    friction: float = 0.5
    foot_radius: float = FOOT_RADIUS


def _quat_of_matrix(R: np.ndarray) -> np.ndarray:
    """A unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(R, dtype=float).reshape(-1))
    return quat


def _fmt(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in values)


def _inertial(link) -> str:
    I = np.asarray(link.inertial.inertia, dtype=float)
    full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    return (f'<inertial pos="{_fmt(link.inertial.com)}" mass="{link.inertial.mass:.17g}" '
            f'fullinertia="{_fmt(full)}"/>')


def _body(robot: UrdfRobot, link: str, extras: dict, depth: int) -> str:
    """The MJCF of ``link``'s subtree (its body's header is written by the caller)."""
    pad = "  " * depth
    parts = [pad + _inertial(robot.link(link))] + extras.get(link, [])
    for joint in robot.children(link):
        quat = _quat_of_matrix(np.asarray(joint.rotation, dtype=float))
        head = f'{pad}<body name="{joint.child}" pos="{_fmt(joint.xyz)}" quat="{_fmt(quat)}">'
        inner = []
        if joint.movable:
            kind = "slide" if joint.type == "prismatic" else "hinge"
            inner.append(f'{pad}  <joint name="{joint.name}" type="{kind}" '
                         f'axis="{_fmt(joint.axis)}"/>')
        inner.append(_body(robot, joint.child, extras, depth + 1))
        parts.append("\n".join([head] + inner + [pad + "</body>"]))
    return "\n".join(parts)


def robot_mjcf(robot: UrdfRobot, points: Sequence[tuple[str, tuple]], *,
               payloads: Sequence[tuple[str, str, tuple, float]] = (),
               law: JointLaw = JointLaw(), contact: Contact3d = Contact3d(),
               ground: float = 0.0, gravity: float = 9.81) -> str:
    """The MJCF text of ``robot`` with a foot sphere and a site ``name`` at each point
    (frame, offset) of ``points`` and a payload body ``name`` (link, name, at, mass) per
    ``payloads`` (module docstring)."""
    r = contact.foot_radius
    extras: dict = {}
    for i, (frame, offset) in enumerate(points):
        name = _point_name(points, i)
        extras.setdefault(frame, []).append(
            f'<geom name="{name}" type="sphere" size="{r}" pos="{_fmt(offset)}" '
            f'contype="1" conaffinity="0"/><site name="{name}" pos="{_fmt(offset)}"/>')
    for link, name, at, mass in payloads:
        extras.setdefault(link, []).append(
            f'<body name="{name}" pos="{_fmt(at)}"><inertial pos="0 0 0" mass="{mass:.17g}" '
            f'diaginertia="{_fmt([PAYLOAD_INERTIA] * 3)}"/></body>')
    movable = [j for j in robot.tree_order() if j.movable]
    rest = law.rest if law.rest is not None else (0.0,) * len(movable)
    actuators = "".join(
        f'<general name="tau_{j.name}" joint="{j.name}" gainprm="1" biastype="affine" '
        f'biasprm="{_fmt((law.stiffness * q0, -law.stiffness, -law.damping))}" '
        'ctrllimited="false"/>' for j, q0 in zip(movable, rest))
    friction = f'friction="{contact.friction:.17g} 0.005 0.0001"'
    solimp = f"{contact.impedance:.17g} {contact.impedance:.17g} 0.001 0.5 2"
    return f"""<mujoco model="{robot.name}_3d">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{contact.timestep:.17g}" gravity="0 0 {-gravity:.17g}" cone="elliptic"
          integrator="implicitfast"/>
  <default><geom solref="{contact.time_constant:.17g} {contact.damping_ratio:.17g}"
                 solimp="{solimp}" condim="3" {friction}/></default>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1" pos="0 0 {ground - r:.17g}"
          contype="0" conaffinity="1"/>
    <body name="{robot.root}">
      <freejoint name="root"/>
{_body(robot, robot.root, extras, 3)}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>
"""


def _point_name(points, i: int) -> str:
    frame, offset = points[i]
    plain = not any(offset) and sum(1 for f, _ in points if f == frame) == 1
    return frame if plain else f"{frame}_point{i}"


def point_names(points) -> tuple[str, ...]:
    """The MJCF geom and site names of the contact points (the frame's name for a point at
    a frame's origin)."""
    return tuple(_point_name(points, i) for i in range(len(points)))


# ---- the coordinate maps ------------------------------------------------------------------

def rotation_zyx(yaw, pitch, roll) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ) (the project's base orientation)."""
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def euler_rate_matrix(pitch, roll) -> np.ndarray:
    """E with ω_body = E (ψ̇, θ̇, φ̇) for R = R_z(ψ) R_y(θ) R_x(φ); det E = −cos θ."""
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    return np.array([[-sp, 0.0, 1.0], [cp * sr, cr, 0.0], [cp * cr, -sr, 0.0]])


def _euler_rate_matrix_dot(pitch, roll, pitch_rate, roll_rate) -> np.ndarray:
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    return np.array([[-cp * pitch_rate, 0.0, 0.0],
                     [-sp * sr * pitch_rate + cp * cr * roll_rate, -sr * roll_rate, 0.0],
                     [-sp * cr * pitch_rate - cp * sr * roll_rate, -cr * roll_rate, 0.0]])


def to_mujoco(q, v) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of the project's floating-base (q, q̇) (joints in the same order)."""
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    quat = _quat_of_matrix(rotation_zyx(*q[3:6]))
    omega = euler_rate_matrix(q[4], q[5]) @ v[3:6]
    return (np.concatenate([q[:3], quat, q[6:]]),
            np.concatenate([v[:3], omega, v[6:]]))


def from_mujoco(qpos, qvel) -> tuple[np.ndarray, np.ndarray]:
    """(q, q̇) of MuJoCo's (qpos, qvel): the ZYX angles of the quaternion (pitch in
    [−π/2, π/2]), the Euler rates E⁻¹ ω_body."""
    import mujoco

    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, qpos[3:7] / np.linalg.norm(qpos[3:7]))
    R = R.reshape(3, 3)
    yaw, pitch = np.arctan2(R[1, 0], R[0, 0]), np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    rates = np.linalg.solve(euler_rate_matrix(pitch, roll), qvel[3:6])
    return (np.concatenate([qpos[:3], [yaw, pitch, roll], qpos[7:]]),
            np.concatenate([qvel[:3], rates, qvel[6:]]))


def acceleration_to_mujoco(q, v, a) -> np.ndarray:
    """MuJoCo's qacc of the project's q̈ at (q, q̇): ω̇_body = E q̈_Euler + Ė q̇_Euler."""
    q, v, a = (np.asarray(x, dtype=float) for x in (q, v, a))
    E = euler_rate_matrix(q[4], q[5])
    Edot = _euler_rate_matrix_dot(q[4], q[5], v[4], v[5])
    return np.concatenate([a[:3], E @ a[3:6] + Edot @ v[3:6], a[6:]])


def acceleration_from_mujoco(q, v, qacc) -> np.ndarray:
    """The project's q̈ of MuJoCo's qacc at (q, q̇) (the inverse of :func:`acceleration_to_mujoco`)."""
    q, v, qacc = (np.asarray(x, dtype=float) for x in (q, v, qacc))
    E = euler_rate_matrix(q[4], q[5])
    Edot = _euler_rate_matrix_dot(q[4], q[5], v[4], v[5])
    return np.concatenate([qacc[:3], np.linalg.solve(E, qacc[3:6] - Edot @ v[3:6]), qacc[6:]])


# ---- a loaded robot with the project's parameters ----------------------------------------

@dataclass(frozen=True)
class ParameterTarget:
    """Where one model parameter goes in MuJoCo: ``kind`` ``mass`` (body ``name``'s mass),
    ``com`` (its centre of mass, coordinate ``axis``), ``position`` (the payload body
    ``name``'s position, coordinate ``axis``) or ``ground`` (the floor's height)."""

    kind: str
    name: str = ""
    axis: int = 0


def _payload_specs(uncertain: Sequence) -> list:
    from sqp_robust.model.urdf_planar import Payload

    return [s for s in uncertain if isinstance(s, Payload)]


def _position_symbols(uncertain: Sequence) -> dict:
    """{symbol name: (payload body name, axis)} of the payload coordinates that are symbols."""
    out = {}
    for i, spec in enumerate(_payload_specs(uncertain)):
        for axis, c in enumerate(spec.at):
            if not isinstance(c, (int, float)):
                out[str(c)] = (f"payload{i}", axis)
    return out


def parameter_targets(uncertain: Sequence, ground: str = "h") -> tuple:
    """The :class:`ParameterTarget` of each of the project's uncertain specifications:
    ``LinkMass``, ``Payload`` (its mass; payload i is body ``payload{i}``), ``LinkCom``, and a
    ``Parameter``: a payload's coordinate where its symbol is one (``Payload(at=(…, y, …))``),
    the ground height if named ``ground``."""
    from sqp_robust.model.urdf_planar import LinkCom, LinkMass, Parameter, Payload

    positions = _position_symbols(uncertain)
    targets, k = [], 0
    for spec in uncertain:
        if isinstance(spec, LinkMass):
            targets.append(ParameterTarget("mass", spec.link))
        elif isinstance(spec, Payload):
            targets.append(ParameterTarget("mass", f"payload{k}"))
            k += 1
        elif isinstance(spec, LinkCom):
            targets.append(ParameterTarget("com", spec.link, "xyz".index(spec.axis)))
        elif isinstance(spec, Parameter) and str(spec.symbol) in positions:
            body, axis = positions[str(spec.symbol)]
            targets.append(ParameterTarget("position", body, axis))
        elif isinstance(spec, Parameter) and str(spec.symbol) == ground:
            targets.append(ParameterTarget("ground"))
        else:
            raise ValueError(f"no MuJoCo counterpart of the parameter {spec!r}")
    return tuple(targets)


def payloads_of(uncertain: Sequence) -> tuple:
    """(link, body name, at, nominal mass) of each ``Payload`` among the project's uncertain
    specifications, named ``payload0``, ``payload1``, … as :func:`parameter_targets` names them
    (a coordinate that is a parameter at the parameter's nominal value)."""
    from sqp_robust.model.urdf_planar import Parameter

    nominal = {str(s.symbol): float(s.nominal) for s in uncertain if isinstance(s, Parameter)}
    return tuple((s.link, f"payload{i}",
                  tuple(float(c) if isinstance(c, (int, float)) else nominal[str(c)]
                        for c in s.at), float(s.nominal))
                 for i, s in enumerate(_payload_specs(uncertain)))


def load_robot(robot: UrdfRobot, coordinates: Sequence[str], points, uncertain: Sequence = (),
               law: JointLaw = JointLaw(), contact: Contact3d = Contact3d(),
               gravity: float = 9.81) -> "MujocoRobot":
    """The :class:`MujocoRobot` of a URDF robot with the project's points and uncertain
    parameters (the tree's ``coordinates``: the project's q order)."""
    text = robot_mjcf(robot, points, payloads=payloads_of(uncertain), law=law, contact=contact,
                      gravity=gravity)
    return MujocoRobot(text, coordinates, points, parameter_targets(uncertain))


class MujocoRobot:
    """A robot's MJCF loaded (``mujoco.MjModel``, ``MjData``) with the project's coordinate
    names (``coordinates``: the project's q order) and parameter targets."""

    def __init__(self, text: str, coordinates: Sequence[str], points, targets: Sequence):
        import mujoco

        self.mj = mujoco.MjModel.from_xml_string(text)
        self.data = mujoco.MjData(self.mj)
        self.text, self.targets = text, tuple(targets)
        self.points = point_names(points)
        joints = list(coordinates[6:])
        adr = [int(self.mj.joint(j).qposadr[0]) for j in joints]
        dof = [int(self.mj.joint(j).dofadr[0]) for j in joints]
        if adr != list(range(7, 7 + len(joints))) or dof != list(range(6, 6 + len(joints))):
            raise ValueError("MuJoCo's joint order differs from the project's coordinates")
        self.floor = self.mj.geom("floor").id
        self.feet = tuple(self.mj.geom(p).id for p in self.points)
        self.sites = tuple(self.mj.site(p).id for p in self.points)
        self.foot_radius = float(self.mj.geom_size[self.feet[0], 0]) if self.feet else 0.0

    def set_parameters(self, p) -> None:
        """The parameters ``p`` (the project's order) into the loaded model."""
        for value, target in zip(np.asarray(p, dtype=float), self.targets):
            if target.kind == "mass":
                self.mj.body_mass[self.mj.body(target.name).id] = value
            elif target.kind == "com":
                self.mj.body_ipos[self.mj.body(target.name).id, target.axis] = value
            elif target.kind == "position":
                self.mj.body_pos[self.mj.body(target.name).id, target.axis] = value
            elif target.kind == "ground":
                self.mj.geom_pos[self.floor, 2] = value - self.foot_radius
        # a body's mass moves the subtree's centre of mass: recompute what depends on it
        import mujoco

        mujoco.mj_setConst(self.mj, self.data)

    def set_state(self, q, v) -> None:
        self.data.qpos[:], self.data.qvel[:] = to_mujoco(q, v)
