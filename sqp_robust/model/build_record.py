"""What building a user's model read: the inputs the code cache's key must cover.

:func:`recording` runs the model file's import and ``build_model()`` under a Python audit
hook (PEP 578, ``sys.addaudithook``) that notes, in the recording thread only:

* ``import`` — every module imported for the first time; afterwards its file (the source of a
  ``.pyc``) is a dependency;
* ``open`` (``open``, ``io.open_code``, ``os.open``, ``sqlite3.connect``) — every file opened
  for reading;
* ``os.listdir`` / ``os.scandir`` (``glob``, ``Path.iterdir``) — the names a directory held;
  where the import system looked for modules in the model's directory tree, the names of
  the modules there (a new helper beside the model could shadow another);
* anything whose input it cannot see (:data:`UNKNOWABLE`: the network, a subprocess, native
  code loaded with ctypes) makes the build *unknowable*.

:meth:`BuildRecord.manifest` then hashes the dependencies outside the *environment* (the
standard library, site-packages, the interpreter's prefixes, the sqp_robust package — their
state is in the key as versions, :func:`environment_digest`); a module that the build
imported from site-packages adds its distribution's name and version.  A build is
unknowable, too, if it loaded a compiled extension from outside the environment (native code
reads files unseen) or read something that is not a regular file (``/proc``, a device).
User modules already imported when the build starts (a script's own helpers) are
dependencies as well; modules from the model's directory tree are imported afresh, and the
user modules a build imports are removed from ``sys.modules`` after it, so that an edited
helper, or another model's module of the same name, is never taken from ``sys.modules``.

Not seen: files that native code of an installed package reads (HDF5 through h5py),
environment variables, the clock, a check that only stats a path.  A model whose build
depends on those should run with ``SQP_ROBUST_CACHE_DIR=off``.
"""

from __future__ import annotations

import contextvars
import hashlib
import importlib.machinery
import importlib.util
import os
import site
import sys
import sysconfig
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

from sqp_robust.common.io import package_directories

UNKNOWABLE = {
    "socket.connect": "connected to the network", "socket.getaddrinfo": "looked up a host",
    "socket.gethostbyname": "looked up a host", "urllib.Request": "opened a URL",
    "subprocess.Popen": "ran a subprocess", "os.system": "ran a shell command",
    "os.exec": "ran a program", "os.posix_spawn": "ran a program", "os.spawn": "ran a program",
    "os.fork": "forked", "ctypes.dlopen": "loaded native code with ctypes",
}
_MODEL_MODULES = "sqp_robust_user_model_"      # the model file's own module (usermodel)
_IMPORT_SYSTEM = ("_frozen_importlib_external", "importlib._bootstrap_external", "zipimport")
_LIVE_TREES = ("/proc/", "/sys/", "/dev/")
_RECORD: contextvars.ContextVar = contextvars.ContextVar("sqp_robust_build_record",
                                                         default=None)
_HOOK_LOCK = threading.Lock()
_hook_installed = []        # an audit hook cannot be removed: installed once per process


class BuildRecord:
    """The events of one build (filled by the audit hook; read by :meth:`manifest`)."""

    def __init__(self, model_dir: Path):
        self.model_dir = os.path.realpath(model_dir)
        self.modules: list[str] = []
        self.opened: list[str] = []
        self.listed: list[str] = []
        self.searched: list[str] = []
        self.module_files: dict[str, Optional[str]] = {}    # filled when the build ends
        self.unknowable: list[str] = []
        self.roots = _environment_roots()
        self.preloaded = [path for path in _user_module_files(self.roots)
                          if not self._in_tree(path)]
        self.busy = False

    def _outside(self, path: str) -> bool:
        """In the model's tree, or outside the environment: a dependency to hash."""
        return self._in_tree(path) or not _in_environment(path, self.roots)

    def _in_tree(self, path: str) -> bool:
        path = os.path.realpath(path)
        return path == self.model_dir or path.startswith(self.model_dir + os.sep)

    def manifest(self) -> dict:
        """``{"files": [[path, sha256]], "listings": [[dir, sha256]], "distributions":
        [[name, version]], "unknowable": [reason]}`` (see the module docstring)."""
        files, distributions = dict.fromkeys(self.preloaded), set()
        unknowable = list(self.unknowable)
        for name, path in self.module_files.items():
            if path is None:
                continue
            if not self._outside(path):
                distributions.update(_distributions_of(name))
            elif path.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)):
                unknowable.append(f"loaded the compiled extension {name} ({path}), whose "
                                  "reads are not seen")
            else:
                files[path] = None
        for path in self.opened:
            path = _source_of(path)
            if not self._outside(path) or os.path.isdir(path):
                continue
            if path.startswith(_LIVE_TREES) or (os.path.exists(path) and
                                                not os.path.isfile(path)):
                unknowable.append(f"read {path}, which is not a regular file")
                continue
            files[path] = None
        listings = [d for d in dict.fromkeys(self.listed) if self._outside(d)]
        return {"files": [[p, file_digest(p)] for p in sorted(files)],
                "listings": [[d, listing_digest(d)] for d in sorted(listings)],
                "module_listings": [[d, listing_digest(d, modules_only=True)]
                                    for d in sorted(set(self.searched))],
                "distributions": sorted([list(d) for d in distributions]),
                "unknowable": list(dict.fromkeys(unknowable))}


def file_digest(path: str) -> Optional[str]:
    """SHA-256 of a file's bytes (None if it cannot be read: e.g. removed since)."""
    try:
        with open(path, "rb") as handle:
            return hashlib.file_digest(handle, "sha256").hexdigest()
    except OSError:
        return None


def listing_digest(directory: str, modules_only: bool = False) -> Optional[str]:
    """SHA-256 of a directory's names (``modules_only``: of those an import could find —
    Python files, compiled extensions and packages — so that a new data file or output
    beside a model does not count, a new helper module that could shadow another does)."""
    try:
        names = sorted(os.listdir(directory))
    except OSError:
        return None
    if modules_only:
        suffixes = tuple(importlib.machinery.all_suffixes())
        names = [n for n in names if n.endswith(suffixes) or
                 os.path.isfile(os.path.join(directory, n, "__init__.py"))]
    return hashlib.sha256("\0".join(names).encode("utf-8", "surrogateescape")).hexdigest()


def distribution_version(name: str) -> Optional[str]:
    import importlib.metadata

    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


@contextmanager
def recording(model_path: Path):
    """Record what the build inside the ``with`` reads (this thread only): a
    :class:`BuildRecord`.  Modules of the model's directory tree are imported afresh."""
    _install_hook()
    record = BuildRecord(model_path.parent)
    for name, module in list(sys.modules.items()):
        path = _module_file(module)
        if path is not None and record._in_tree(path):
            del sys.modules[name]
    present = set(sys.modules)
    token = _RECORD.set(record)
    try:
        yield record
    finally:
        _RECORD.reset(token)
        record.module_files = {name: _module_file(sys.modules.get(name))
                               for name in record.modules}
        for name in set(sys.modules) - present:     # the build's own helpers stay private:
            path = _module_file(sys.modules[name])  # another model's `helpers` is not these
            if path is not None and record._outside(path) and \
                    not name.startswith(_MODEL_MODULES):
                del sys.modules[name]


def _install_hook() -> None:
    with _HOOK_LOCK:
        if not _hook_installed:
            sys.addaudithook(_audit)
            _hook_installed.append(True)


def _audit(event: str, args) -> None:
    record = _RECORD.get()
    if record is None or record.busy:
        return
    record.busy = True
    try:
        _note(record, event, args)
    except Exception:  # noqa: BLE001 - an odd argument must never break the user's build
        pass
    finally:
        record.busy = False


def _note(record: BuildRecord, event: str, args) -> None:
    if event == "import":
        record.modules.append(args[0])
    elif event == "open":
        path, mode, flags = args
        if isinstance(path, int):
            return
        reads = ("r" in mode or "+" in mode) if mode else \
            (flags & os.O_ACCMODE) != os.O_WRONLY
        if reads:
            record.opened.append(os.path.abspath(os.fsdecode(path)))
    elif event == "sqlite3.connect":
        if args and args[0] not in (":memory:", b":memory:", ""):
            record.opened.append(os.path.abspath(os.fsdecode(args[0])))
    elif event in ("os.listdir", "os.scandir"):
        if isinstance(args[0], int):
            return
        path = os.path.abspath(os.fsdecode(args[0] or "."))
        if sys._getframe(2).f_globals.get("__name__", "") not in _IMPORT_SYSTEM:
            record.listed.append(path)
        elif record._in_tree(path):     # where the model's own imports are looked up
            record.searched.append(path)
    elif event in UNKNOWABLE:
        record.unknowable.append(f"{UNKNOWABLE[event]} ({event})")


def _module_file(module) -> Optional[str]:
    path = getattr(module, "__file__", None)
    if not isinstance(path, str) or not os.path.isabs(path):
        return None
    return _source_of(path)


def _source_of(path: str) -> str:
    """The source of a ``__pycache__`` bytecode file (the file itself otherwise)."""
    if path.endswith(".pyc") and "__pycache__" in path:
        try:
            source = importlib.util.source_from_cache(path)
        except ValueError:
            return path
        return source if os.path.exists(source) else path
    return path


def _environment_roots() -> tuple[str, ...]:
    paths = set(sysconfig.get_paths().values())
    paths.update({sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix})
    try:
        paths.update(site.getsitepackages())
        paths.add(site.getusersitepackages())
    except AttributeError:          # a virtualenv's site without these
        pass
    paths.update(str(d) for d in package_directories())
    roots = {os.path.realpath(p) for p in paths if p}
    return tuple(sorted(r + os.sep for r in roots if r != os.sep))   # never the whole disk


def _in_environment(path: str, roots: tuple[str, ...]) -> bool:
    return (os.path.realpath(path) + os.sep).startswith(roots)


def _user_module_files(roots: tuple[str, ...]) -> list[str]:
    """Files of the modules already imported from outside the environment."""
    found = []
    for module in list(sys.modules.values()):
        path = _module_file(module)
        if path is not None and not _in_environment(path, roots) and os.path.isfile(path):
            found.append(path)
    return found


def _distributions_of(module_name: str) -> set:
    import importlib.metadata

    top = module_name.split(".")[0]
    try:
        names = importlib.metadata.packages_distributions().get(top, [])
    except Exception:  # noqa: BLE001 - metadata of an odd installation: nothing to add
        return set()
    return {(name, distribution_version(name)) for name in names}


def environment_digest() -> str:
    """The state of the environment a build runs in: Python's version, the versions of
    NumPy and SymPy, and the source of the installed sqp_robust package (its code
    generator, modelling API and built-in models included)."""
    import numpy
    import sympy

    digest = hashlib.sha256()
    digest.update(f"python {sys.version_info[:2]} numpy {numpy.__version__} sympy "
                  f"{sympy.__version__}\0".encode())
    sources = {os.path.realpath(path): path for directory in package_directories()
               for path in directory.rglob("*.py")}
    for real in sorted(sources):
        digest.update(real.encode("utf-8", "surrogateescape") + b"\0" +
                      sources[real].read_bytes())
    return digest.hexdigest()
