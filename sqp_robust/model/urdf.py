"""Reading a robot's URDF description: the kinematic tree, masses and inertias (docs/urdf.md).

:func:`read_urdf` parses a URDF file (or its text) with the standard library's
``xml.etree.ElementTree`` — URDF is a small XML schema, and only the elements that the
dynamics use are read — into a :class:`UrdfRobot`: its links (mass, centre of mass and
inertia about it, in the link frame) and joints (type, parent, child, origin, axis, limits),
checked to form one tree.  Every problem raises :class:`UrdfError` with one line naming the
element and the attribute (``solo.urdf: joint 'FL_HFE' <origin xyz>: expected 3 numbers, got
'0 0.014'``).  :mod:`sqp_robust.model.urdf_planar` turns the tree into SymPy dynamics.

Read: ``<robot name>``, ``<link name>`` with ``<inertial>`` (``<origin xyz rpy>``, ``<mass
value>``, ``<inertia ixx ixy ixz iyy iyz izz>``; a link without one is massless), ``<joint
name type>`` of type revolute, continuous, prismatic or fixed with ``<parent link>``, ``<child
link>``, ``<origin xyz rpy>`` (default identity), ``<axis xyz>`` (default 1 0 0, normalised)
and ``<limit lower upper effort velocity>`` (required for revolute and prismatic joints, as in
the URDF specification).  Ignored: visuals, collisions, materials, transmissions, gazebo tags.
Not supported (an error): floating and planar joints (the base is chosen when the dynamics are
built), ``<mimic>``, closed chains (a link with two parents).

Units are the URDF's: metres, radians, kilograms, kg m².  The rotation of ``rpy = (r, p, y)``
is R = R_z(y) R_y(p) R_x(r) (fixed axes: roll about x first), as in the URDF specification.
"""

from __future__ import annotations

import math
import stat
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from sqp_robust.common.io import file_kind
from sqp_robust.model import ModelError

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
MAX_URDF_BYTES = 16 * 2 ** 20


class UrdfError(ModelError):
    """A URDF description cannot be read or used; the message names the element."""


@dataclass(frozen=True)
class Inertial:
    """A link's mass [kg], centre of mass [m] and inertia about it [kg m²], in the link frame
    (the URDF's ``<inertial>`` with its ``<origin rpy>`` already applied to the inertia)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial


@dataclass(frozen=True)
class Joint:
    """One joint: the child frame is placed at ``origin`` (xyz [m], rotation matrix) in the
    parent frame, then moved by the joint coordinate about/along ``axis`` (child frame)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]
    axis: tuple[float, float, float]
    lower: Optional[float] = None
    upper: Optional[float] = None

    @property
    def movable(self) -> bool:
        return self.type != "fixed"


@dataclass(frozen=True)
class UrdfRobot:
    """A URDF kinematic tree: links by name, joints in the document's order, the root link."""

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    root: str
    source: str = ""

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise UrdfError(f"{self.source or self.name}: no link named {name!r}")

    def joint(self, name: str) -> Joint:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise UrdfError(f"{self.source or self.name}: no joint named {name!r} "
                        f"(joints: {', '.join(j.name for j in self.joints)})")

    def children(self, link: str) -> tuple[Joint, ...]:
        """The joints whose parent is ``link``, in the document's order."""
        return tuple(j for j in self.joints if j.parent == link)

    def tree_order(self) -> tuple[Joint, ...]:
        """Joints in depth-first order from the root (children in the document's order)."""
        order, stack = [], list(reversed(self.children(self.root)))
        while stack:
            joint = stack.pop()
            order.append(joint)
            stack.extend(reversed(self.children(joint.child)))
        return tuple(order)


def rpy_matrix(rpy) -> np.ndarray:
    """R = R_z(yaw) R_y(pitch) R_x(roll) of a URDF ``rpy`` attribute."""
    r, p, y = rpy
    cr, sr, cp, sp_, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                               math.cos(y), math.sin(y))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp_], [0, 1, 0], [-sp_, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_rotation(axis, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the unit vector ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


class _Reader:
    """Attribute readers that name the element on error."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, what: str):
        raise UrdfError(f"{self.source}: {where}: {what}")

    def text(self, element, attribute: str, where: str, default=None) -> str:
        value = element.get(attribute) if element is not None else None
        if value is None:
            if default is not None:
                return default
            tag = element.tag if element is not None else "?"
            self.fail(where, f"<{tag}> has no attribute {attribute!r}")
        return value

    def numbers(self, element, attribute: str, where: str, count: int, default=None) -> tuple:
        if element is None or element.get(attribute) is None:
            if default is None:
                self.fail(where, f"missing {attribute!r}")
            return tuple(default)
        raw = element.get(attribute)
        try:
            values = tuple(float(v) for v in raw.split())
        except ValueError:
            values = ()
        if len(values) != count or not all(math.isfinite(v) for v in values):
            self.fail(f"{where} <{element.tag} {attribute}>",
                      f"expected {count} finite number{'s' * (count > 1)}, got {raw!r}")
        return values

    def number(self, element, attribute: str, where: str, default=None) -> float:
        return self.numbers(element, attribute, where, 1,
                            None if default is None else (default,))[0]

    def origin(self, parent, where: str) -> tuple[tuple, np.ndarray]:
        origin = parent.find("origin")
        xyz = self.numbers(origin, "xyz", where, 3, (0.0, 0.0, 0.0))
        rpy = self.numbers(origin, "rpy", where, 3, (0.0, 0.0, 0.0))
        return xyz, rpy_matrix(rpy)


def _as_tuple(matrix) -> tuple:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(matrix))


def _inertial(reader: _Reader, element, where: str) -> Inertial:
    if element is None:
        return Inertial(0.0, (0.0, 0.0, 0.0), _as_tuple(np.zeros((3, 3))))
    where = f"{where} <inertial>"
    mass = reader.number(element.find("mass"), "value", f"{where} <mass>")
    if mass < 0:
        reader.fail(f"{where} <mass value>", f"a mass must be ≥ 0, got {mass}")
    com, rotation = reader.origin(element, where)
    node = element.find("inertia")
    if node is None:
        reader.fail(where, "no <inertia>")
    entries = {k: reader.number(node, k, f"{where} <inertia>")
               for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = np.array([[entries["ixx"], entries["ixy"], entries["ixz"]],
                        [entries["ixy"], entries["iyy"], entries["iyz"]],
                        [entries["ixz"], entries["iyz"], entries["izz"]]])
    if np.linalg.eigvalsh(inertia).min() < -1e-12 * max(1.0, np.abs(inertia).max()):
        reader.fail(f"{where} <inertia>", "the inertia matrix is not positive semi-definite")
    return Inertial(mass, com, _as_tuple(rotation @ inertia @ rotation.T))


def _joint(reader: _Reader, element) -> Joint:
    name = reader.text(element, "name", "<joint>")
    where = f"joint {name!r}"
    kind = reader.text(element, "type", where)
    if kind not in JOINT_TYPES:
        hint = " (the base is chosen when the dynamics are built: base='floating')" \
            if kind in ("floating", "planar") else ""
        reader.fail(f"{where} <joint type>", f"type {kind!r} is not supported (supported: "
                                              f"{', '.join(JOINT_TYPES)}){hint}")
    if element.find("mimic") is not None:
        reader.fail(where, "<mimic> joints are not supported")
    links = {}
    for end in ("parent", "child"):
        node = element.find(end)
        if node is None:
            reader.fail(where, f"no <{end}>")
        links[end] = reader.text(node, "link", f"{where} <{end}>")
    xyz, rotation = reader.origin(element, where)
    axis = _unit_axis(reader, element.find("axis"), where, kind != "fixed")
    lower = upper = None
    limit = element.find("limit")
    if kind in ("revolute", "prismatic"):
        if limit is None:
            reader.fail(where, f"a {kind} joint needs a <limit> (lower, upper)")
        lower = reader.number(limit, "lower", f"{where} <limit>", 0.0)
        upper = reader.number(limit, "upper", f"{where} <limit>", 0.0)
        if lower > upper:
            reader.fail(f"{where} <limit>", f"lower {lower} exceeds upper {upper}")
    return Joint(name, kind, links["parent"], links["child"], xyz, _as_tuple(rotation), axis,
                 lower, upper)


def _unit_axis(reader: _Reader, element, where: str, movable: bool) -> tuple:
    """A joint's ``<axis xyz>`` as a unit vector, scaled by its largest entry first so that
    neither 1e200 (whose square overflows) nor 1e-200 (which underflows) is lost."""
    axis = reader.numbers(element, "xyz", f"{where} <axis>", 3, (1.0, 0.0, 0.0))
    scale = max(abs(a) for a in axis)
    if scale == 0.0:
        if movable:
            given = element.get("xyz") if element is not None else ""
            reader.fail(f"{where} <axis xyz>", f"the axis is the zero vector (got {given!r})")
        return axis
    scaled = [a / scale for a in axis]
    norm = math.hypot(*scaled)
    return tuple(a / norm for a in scaled)


def _check_tree(reader: _Reader, links: dict, joints: list) -> str:
    parents: dict[str, str] = {}
    for joint in joints:
        for end in (joint.parent, joint.child):
            if end not in links:
                reader.fail(f"joint {joint.name!r}", f"link {end!r} is not defined")
        if joint.child in parents:
            reader.fail(f"link {joint.child!r}", f"has two parent joints ({parents[joint.child]},"
                                                  f" {joint.name}): closed chains are not "
                                                  "supported")
        parents[joint.child] = joint.name
    roots = [name for name in links if name not in parents]
    if len(roots) != 1:
        reader.fail("<robot>", f"expected one root link (a link that is no joint's child), "
                               f"found {len(roots)}: {roots[:5]}" +
                    (" — a kinematic loop?" if not roots else ""))
    reached, stack = {roots[0]}, [roots[0]]
    while stack:
        here = stack.pop()
        for joint in joints:
            if joint.parent == here and joint.child not in reached:
                reached.add(joint.child)
                stack.append(joint.child)
    if len(reached) != len(links):
        stray = sorted(set(links) - reached)
        reader.fail("<robot>", f"links {stray[:5]} are not connected to the root "
                               f"{roots[0]!r} (a kinematic loop?)")
    return roots[0]


def read_urdf(source) -> UrdfRobot:
    """The :class:`UrdfRobot` of a URDF file path, or of URDF text (a string holding ``<``).

    Raises :class:`UrdfError` (one line naming the file, element and attribute).
    """
    text_given = isinstance(source, str) and source.lstrip().startswith("<")
    label = "URDF text" if text_given else str(source)
    if text_given:
        text = source
    else:
        path = Path(source)
        try:
            st = path.stat()
            if not stat.S_ISREG(st.st_mode):        # a FIFO would block the read
                raise UrdfError(f"{label}: is {file_kind(st.st_mode)}, not a regular file")
            if st.st_size > MAX_URDF_BYTES:
                raise UrdfError(f"{label}: larger than {MAX_URDF_BYTES >> 20} MiB")
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise UrdfError(f"{label}: file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise UrdfError(f"{label}: cannot read it: {exc}") from None
    reader = _Reader(label)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"{label}: not well-formed XML: {exc}") from None
    if root.tag != "robot":
        reader.fail(f"<{root.tag}>", "the document element must be <robot>")
    name = reader.text(root, "name", "<robot>")
    links: dict[str, Link] = {}
    for element in root.findall("link"):
        link_name = reader.text(element, "name", "<link>")
        if link_name in links:
            reader.fail(f"link {link_name!r}", "defined twice")
        links[link_name] = Link(link_name, _inertial(reader, element.find("inertial"),
                                                      f"link {link_name!r}"))
    if not links:
        reader.fail("<robot>", "no <link>")
    joints = [_joint(reader, element) for element in root.findall("joint")]
    seen = set()
    for joint in joints:
        if joint.name in seen:
            reader.fail(f"joint {joint.name!r}", "defined twice")
        seen.add(joint.name)
    root_link = _check_tree(reader, links, joints)
    return UrdfRobot(name, tuple(links.values()), tuple(joints), root_link, label)


__all__ = ["UrdfError", "UrdfRobot", "Link", "Joint", "Inertial", "read_urdf", "rpy_matrix",
           "axis_rotation", "JOINT_TYPES"]
