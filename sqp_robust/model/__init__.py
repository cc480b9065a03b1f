"""Hybrid models: the symbolic definition a user writes, and the compiled model the method runs.

The user-model API (stable): :func:`make_model`, :class:`Mode`, :class:`Transition`,
:func:`constraints`, the dynamics types :class:`ExplicitDynamics`, :class:`LagrangianDynamics`
and the reset :class:`PlasticImpact` (:mod:`sqp_robust.model.definition`, SymPy).  The rest of
the package runs on :class:`~sqp_robust.compiled.model.CompiledModel` (generated NumPy, no
SymPy at run time); a user's model file becomes one through :mod:`sqp_robust.compiled.usermodel`.
A robot's URDF becomes SymPy dynamics for a model file through :func:`read_urdf` and
:func:`planar_robot` (:mod:`sqp_robust.model.urdf`, :mod:`sqp_robust.model.urdf_planar`,
docs/urdf.md).
"""

from sqp_robust.common.lazy import lazy_exports

_DEFINITION = ("ModelError", "ExplicitDynamics", "LagrangianDynamics", "Rigid3dDynamics",
               "PlasticImpact",
               "IDENTITY", "Mode", "Transition", "HybridModel", "make_model", "constraints",
               "impact_cone")
_URDF = ("UrdfError", "UrdfRobot", "read_urdf")                   # .urdf: the reader
_PLANAR = ("PlanarRobot", "planar_robot", "LinkMass", "LinkInertia", "LinkCom", "Payload",
           "Parameter")                                            # .urdf_planar: its dynamics
__all__ = list(_DEFINITION + _URDF + _PLANAR)
__getattr__, __dir__ = lazy_exports(__name__, {**{n: ".definition" for n in _DEFINITION},
                                               **{n: ".urdf" for n in _URDF},
                                               **{n: ".urdf_planar" for n in _PLANAR}})
