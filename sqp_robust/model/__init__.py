"""Hybrid models: the symbolic definition a user writes, and the compiled model the method runs.

The user-model API (stable): :func:`make_model`, :class:`Mode`, :class:`Transition`,
:func:`constraints`, the dynamics types :class:`ExplicitDynamics`, :class:`LagrangianDynamics`
and the reset :class:`PlasticImpact` (:mod:`sqp_robust.model.definition`, SymPy).  The rest of
the package runs on :class:`~sqp_robust.model.compiled.CompiledModel` (generated NumPy, no
SymPy at run time); a user's model file becomes one through :mod:`sqp_robust.model.usermodel`.
"""

from sqp_robust.common.lazy import lazy_exports

_DEFINITION = ("ModelError", "ExplicitDynamics", "LagrangianDynamics", "PlasticImpact",
               "IDENTITY", "Mode", "Transition", "HybridModel", "make_model", "constraints")
__all__ = list(_DEFINITION)
__getattr__, __dir__ = lazy_exports(__name__, {n: ".definition" for n in _DEFINITION})
