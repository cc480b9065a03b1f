"""3-D rigid-body dynamics of a URDF robot, traced into straight-line NumPy code (docs/urdf.md).

:func:`rigid_tree` (:mod:`.tree`): the URDF's bodies with a ZYX-Euler floating base;
:mod:`.algorithms`: RNEA, CRBA and point kinematics on a :class:`~.tape.Tape`;
:func:`load` (:mod:`.generate`): the generated functions (code-cached);
:class:`RigidBodyDynamics` (:mod:`.contact`): contact-constrained accelerations and forces and
their derivatives; :func:`spatial_robot` (:mod:`.robot`): a 3-D robot for a model file
(coordinates, points, the ``rigid3d`` dynamics of :mod:`sqp_robust.compiled.kinds.rigid3d`).
"""

from sqp_robust.common.lazy import lazy_exports

_EXPORTS = {"RigidTree": ".tree", "rigid_tree": ".tree", "BASE_NAMES": ".tree",
            "load": ".generate", "generate_source": ".generate",
            "RigidBodyDynamics": ".contact", "ConstrainedDynamics": ".contact",
            "EulerSingularityError": ".contact", "euler_margin": ".contact",
            "SpatialRobot": ".robot", "spatial_robot": ".robot",
            "friction_pyramid": ".robot"}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
