"""The arguments of :func:`~sqp_robust.model.urdf_planar.planar_robot`, checked before any
SymPy is built: one :class:`~sqp_robust.model.urdf.UrdfError` line naming the argument.

* ``uncertain``: each half-width ``delta`` (Δp_max, paper eq. 1's set) a finite number ≥ 0,
  each ``nominal`` finite; one :class:`LinkMass` (:class:`LinkInertia`, :class:`LinkCom` per
  axis) per link — a link has one mass, so a second one is an error, not a TypeError;
* ``names`` (and ``base_names``): coordinate names that are Python identifiers (they become
  state names, ``q`` and ``qdot`` symbols in generated code);
* ``merge``: only movable joints are merged (a fixed joint has no coordinate to share).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from sqp_robust.model.urdf import UrdfError, UrdfRobot


def _finite(value, what: str, nonnegative: bool = False) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UrdfError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(number) or (nonnegative and number < 0):
        need = "a finite number ≥ 0" if nonnegative else "a finite number"
        raise UrdfError(f"{what}: must be {need}, got {value!r}")


def check_uncertain(robot: UrdfRobot, uncertain: Sequence) -> None:
    """Half-widths, nominal values and one mass (inertia, centre-of-mass coordinate) per
    link."""
    seen: dict[tuple, int] = {}
    for i, spec in enumerate(uncertain):
        kind = type(spec).__name__
        link = getattr(spec, "link", None)
        where = f"uncertain[{i}] ({kind}{'' if link is None else ' ' + repr(link)})"
        _finite(getattr(spec, "delta", 0.0), f"{where}: delta", nonnegative=True)
        if getattr(spec, "nominal", None) is not None:
            _finite(spec.nominal, f"{where}: nominal")
        if kind in ("LinkMass", "LinkInertia", "LinkCom"):
            slot = (kind, spec.link, getattr(spec, "axis", ""))
            if slot in seen:
                raise UrdfError(f"{where}: link {spec.link!r} already has a {kind}"
                                f"{' for axis ' + repr(spec.axis) if kind == 'LinkCom' else ''}"
                                f" (uncertain[{seen[slot]}]); a link has one")
            seen[slot] = i


def check_names(names: Mapping[str, str], base_names: Sequence[str]) -> None:
    """Coordinate names are identifiers (``names`` maps joints to them)."""
    for joint, name in dict(names).items():
        if not isinstance(name, str) or not name.isidentifier():
            raise UrdfError(f"names[{joint!r}]: a coordinate name must be a Python "
                            f"identifier, got {name!r}")
    if len(base_names) != 3:
        raise UrdfError(f"base_names: expected 3 names (x, z, pitch), got {len(base_names)}")
    for name in base_names:
        if not isinstance(name, str) or not name.isidentifier():
            raise UrdfError(f"base_names: a coordinate name must be a Python identifier, "
                            f"got {name!r}")


def check_merge(robot: UrdfRobot, merge: Mapping[str, str]) -> None:
    """A merged joint moves as another: both must be movable."""
    for name in merge:
        if not robot.joint(name).movable:
            raise UrdfError(f"{robot.source}: merge: joint {name!r} is a fixed joint; only "
                            "movable joints are merged (a fixed one has no coordinate)")
