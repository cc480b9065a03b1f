"""Names of a package that live in its submodules, imported on first use (PEP 562).

``import sqp_robust`` and the ``sqp-robust`` command's start-up stay light (no SymPy, no SciPy
until a command needs them), while ``from sqp_robust.model import Mode`` still works.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from typing import Callable, Optional


def lazy_exports(package: str, table: dict[str, str],
                 deprecated: Optional[dict[str, tuple[str, str]]] = None
                 ) -> tuple[Callable, Callable]:
    """(``__getattr__``, ``__dir__``) for ``package``.

    ``table`` maps each exported name to the module that defines it (absolute, or relative to
    ``package`` when it starts with a dot); ``deprecated`` maps an old name to (module, the
    name to use instead): it still resolves, with a :class:`DeprecationWarning`.
    """
    deprecated = deprecated or {}

    def __getattr__(name: str):
        if name in deprecated:
            where, instead = deprecated[name]
            warnings.warn(f"{package}.{name} is deprecated; use {instead}", DeprecationWarning,
                          stacklevel=2)
            return getattr(importlib.import_module(where), name)
        where = table.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(where, package if where.startswith(".") else None)
        value = getattr(module, name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__
