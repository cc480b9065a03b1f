"""The generated code of a user's model as a module loaded from a file, so that its compiled
kernels are cached across runs.

The compiled kernels (:mod:`sqp_robust.kernels`, the ``fast`` extra) compile the generated
point functions of a model with numba's ``cache=True``: numba keeps the machine code next to
the function's source file and loads it in later runs.  A module built in memory has no
source file, so numba cannot cache it, and :func:`sqp_robust.kernels.is_usable` sends such a
model to the NumPy reference.  Here the generated source of a model file
(:mod:`sqp_robust.compiled.usermodel`) or of a model received by a worker process
(:mod:`sqp_robust.analysis.model_ref`) is written — atomically, once — to
``<cache directory>/modules/gen_<SHA-1 of the source>.py`` and executed from there
(:func:`module_from_file`), so the model runs on the compiled kernels, compiled on its first
run on the machine and loaded from ``modules/__pycache__`` afterwards.

The file is named by the SHA-1 of the source it holds, so it can never be stale: a model
whose build is not cached (its inputs are unknowable, :mod:`sqp_robust.compiled.codecache`)
still reuses its compiled kernels while its generated code is the same.  The bytes executed
are the generated source in hand (compiled with the file's name), never what is read back
from the file; the file is rewritten when its bytes differ (damaged, truncated).

numba's cache files are pickles, loaded without checks: the module file is only used when
the cache directory (after following a symbolic link to it), ``modules/`` and
``modules/__pycache__`` (neither a symbolic link) are directories owned by this user and not
writable by group or others (``modules/`` and its
``__pycache__`` are created 0700).  Otherwise — the cache switched off
(``SQP_ROBUST_CACHE_DIR=off``), a directory that cannot be written or is shared — the module
is built in memory and the model runs on the NumPy reference (the caller says so, once:
:class:`~sqp_robust.compiled.codecache.CodeCacheWarning`).
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
from pathlib import Path
from types import ModuleType
from typing import Optional

from sqp_robust.common.io import OutputPathError, write_text_atomic

__all__ = ["ModuleFileUnavailable", "module_from_file", "module_path"]

MODULES = "modules"


class ModuleFileUnavailable(Exception):
    """The module file cannot be used (the message says why, one line)."""


def module_path(directory: Path, source: str) -> Path:
    """Where the module file of ``source`` lives in the cache ``directory``."""
    digest = hashlib.sha1(source.encode("utf-8")).hexdigest()
    return directory / MODULES / f"gen_{digest}.py"


def module_from_file(source: str, directory: Optional[Path]) -> ModuleType:
    """The module of ``source`` executed from its file in the cache ``directory`` (written
    there if absent or different), registered in ``sys.modules`` (numba rebuilds a cached
    function's environment from its module by name).  Raises :class:`ModuleFileUnavailable`
    when the directory is None (cache off), not private to this user, or cannot be written."""
    if directory is None:
        raise ModuleFileUnavailable("the code cache is switched off")
    try:                     # the directory itself may be a link (to a directory checked below)
        Path(directory).mkdir(mode=0o700, parents=True, exist_ok=True)
        directory = Path(directory).resolve()
    except (OSError, RuntimeError) as exc:
        raise ModuleFileUnavailable(f"cannot create {directory}: {_reason(exc)}") from None
    path = module_path(directory, source)
    digest = path.stem[len("gen_"):]
    name = f"sqp_robust_generated_{digest[:20]}"
    held = sys.modules.get(name)
    if held is not None and getattr(held, "__file__", None) == str(path) and \
            getattr(held, "SOURCE_SHA1", None) == digest and _holds(path, source):
        return held
    for folder in (directory, path.parent, path.parent / "__pycache__"):
        _private_directory(folder, create=True)
    if not _holds(path, source):
        try:
            write_text_atomic(path, source)
            os.chmod(path, 0o644)
        except (OSError, OutputPathError) as exc:
            raise ModuleFileUnavailable(f"cannot write {path}: {_reason(exc)}") from None
    module = ModuleType(name)
    module.__file__ = str(path)
    code = compile(source, str(path), "exec")
    exec(code, module.__dict__)  # noqa: S102 - generated code, made by codegen from the model
    module.SOURCE_SHA1 = digest
    module.GENERATED_SOURCE = source     # so that the model can travel to worker processes
    sys.modules[name] = module
    return module


def _holds(path: Path, source: str) -> bool:
    """Whether ``path`` is a regular file of this user (not a symbolic link) with exactly
    the bytes of ``source``."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) |
                     getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False
    with os.fdopen(fd, "rb") as handle:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_mode & 0o022 or \
                (hasattr(os, "geteuid") and st.st_uid != os.geteuid()):
            return False
        return handle.read() == source.encode("utf-8")


def _private_directory(path: Path, create: bool) -> None:
    """Check (and with ``create``, make, mode 0700) that ``path`` is a directory of this
    user alone: not a symbolic link, not writable by group or others."""
    if create:
        try:
            path.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError as exc:
            raise ModuleFileUnavailable(f"cannot create {path}: {_reason(exc)}") from None
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise ModuleFileUnavailable(f"cannot read {path}: {_reason(exc)}") from None
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise ModuleFileUnavailable(f"{path} is not a directory")
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        raise ModuleFileUnavailable(f"{path} is owned by another user (uid {st.st_uid})")
    if st.st_mode & 0o022:
        raise ModuleFileUnavailable(f"{path} is writable by group or others (mode "
                                    f"{stat.S_IMODE(st.st_mode):04o})")


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or " ".join(str(exc).split())
