"""Old module names: the flat modules of sqp-robust 0.1 (``sqp_robust.hybrid_sim``,
``sqp_robust.nlp``, …) and the 0.2 paths that 0.3 moved (``sqp_robust.model.compiled``, …).

Since 0.2 the modules live in subpackages, one per stage of the pipeline
(``docs/architecture.md``); 0.3 split the model definition (``sqp_robust.model``) from the
compiled model (``sqp_robust.compiled``) and gathered the numba backend in one package
(``sqp_robust.kernels``).  Scripts that import an old name keep working: the name resolves
to a stand-in module that looks each attribute up in the module(s) that now define it, with
one :class:`DeprecationWarning` naming where to import from.  Names that are packages now
(``sqp_robust.model``, ``problem``, ``tubes``, ``results``, ``plotting``, ``cli``, and since
0.3 ``compiled`` and ``kernels``) export their old contents themselves.  Both go in 0.4
(``docs/CHANGELOG.md``).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

MOVED = {
    "io": ("common.io",), "limits": ("common.limits",), "threads": ("common.threads",),
    "parallel": ("common.parallel",),
    "_numba_kernels": ("kernels._solver",), "usermodel": ("compiled.usermodel",),
    "codecache": ("compiled.codecache",),
    "problem_schema": ("problem.schema", "problem.fields"),
    "simulate": ("simulation.planned", "simulation.trajectory", "simulation.flow",
                 "simulation.reset", "problem.layout", "problem.uncertainty"),
    "feedback": ("simulation.feedback",),
    "continuous_tubes": ("tubes.continuous",),
    "dopri5": ("replays.dopri5",),
    "hybrid_sim": ("replays.engine", "replays.plan", "replays.options", "replays.outcome",
                   "replays.ops", "replays.events", "replays.grid", "replays.accurate",
                   "replays.compiled_loop"),
    "_numba_replay": ("kernels._replay",),
    "nlp": ("solver.nlp", "problem.layout", "problem.uncertainty"), "qp": ("solver.qp",),
    "sqp": ("solver.sqp", "solver.api", "solver.progress"), "globalisation": ("solver.globalisation",),
    "sanity": ("solver.sanity",), "second_order": ("solver.backoff",),
    "montecarlo": ("analysis.montecarlo", "analysis.chunks", "analysis.statistics",
                   "analysis.coverage", "analysis.model_ref", "analysis.sampling", "replays"),
    "sampling": ("analysis.sampling",), "prediction": ("analysis.prediction",),
    "sweep": ("analysis.sweep",), "touchdown_plot": ("plotting.touchdown",),
}
# the 0.2 paths that 0.3 moved (model definition | compiled model | kernels), removed in 0.4
MOVED_03 = {
    "model.compiled": ("compiled.model",), "model.evaluation": ("compiled.evaluation",),
    "model.kinds": ("compiled.kinds",), "model.kinds.explicit": ("compiled.kinds.explicit",),
    "model.kinds.lagrangian": ("compiled.kinds.lagrangian",),
    "model.usermodel": ("compiled.usermodel",), "model.codecache": ("compiled.codecache",),
    "model.build_record": ("compiled.build_record",), "model.kernels": ("kernels",),
}
SINCE = {**{old: "0.2" for old in MOVED}, **{old: "0.3" for old in MOVED_03}}


class _StandIn(types.ModuleType):
    """An old module name: attributes come from the modules that define them now."""

    def __getattr__(self, name: str):
        for target in self.__targets__:
            module = importlib.import_module(target)
            if hasattr(module, name):
                return getattr(module, name)
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r} "
                             f"(it moved to {', '.join(self.__targets__)})")

    def __dir__(self):
        return sorted({n for t in self.__targets__ for n in dir(importlib.import_module(t))})


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        root, _, old = fullname.partition(".")
        if root != "sqp_robust" or old not in SINCE:
            return None
        return importlib.machinery.ModuleSpec(fullname, self,
                                              is_package=any(o.startswith(old + ".")
                                                             for o in SINCE))

    def create_module(self, spec):
        old = spec.name.partition(".")[2]
        targets = tuple(f"sqp_robust.{t}" for t in {**MOVED, **MOVED_03}[old])
        # stacklevel 2: the importer (warnings skips the import machinery's frames)
        warnings.warn(f"{spec.name} is deprecated since sqp-robust {SINCE[old]}; import from "
                      f"{' / '.join(targets)}", DeprecationWarning, stacklevel=2)
        module = _StandIn(spec.name)
        module.__targets__ = targets
        if spec.submodule_search_locations is not None:
            module.__path__ = []        # a package once: its old submodules resolve here too
        return module

    def exec_module(self, module):
        pass


FINDER = _Finder()


def install() -> None:
    """Put the finder last on ``sys.meta_path`` (once): it answers only for the old names."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(FINDER)
