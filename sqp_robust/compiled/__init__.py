"""The compiled model: a generated NumPy module wrapped per mode and transition, run without SymPy.

:class:`CompiledModel` (:mod:`.model`) is what the rest of the package runs on; its values
come with their derivatives as :class:`Evaluation`s (:mod:`.evaluation`), the dynamics and
reset *kinds* of its modes are in :mod:`.kinds`.  A user's model file (a
:class:`~sqp_robust.model.HybridModel` written with :mod:`sqp_robust.model`) becomes one
through :func:`load_model_file` (:mod:`.usermodel`: file → generated code → CompiledModel),
its generated code kept in an on-disk cache (:mod:`.codecache`, :mod:`.build_record`).
The compiled numba kernels that run it fast are the next layer, :mod:`sqp_robust.kernels`.
"""

from sqp_robust.common.lazy import lazy_exports

_MODEL = ("CompiledModel", "CompiledMode", "CompiledTransition", "load_model")
_USER = ("load_model_file", "ModelFileError", "compile_model", "build_model_from_file",
         "generated_source_of_file")
__all__ = list(_MODEL + _USER + ("Evaluation",))
__getattr__, __dir__ = lazy_exports(__name__, {**{n: ".model" for n in _MODEL},
                                               **{n: ".usermodel" for n in _USER},
                                               "Evaluation": ".evaluation"})
