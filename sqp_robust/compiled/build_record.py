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

:meth:`BuildRecord.manifest` then lists every dependency with its SHA-256, taken when the
build *opened* it (before reading it: a file edited during the build is a miss at the next
lookup, never stale) — every file except those whose state is in the key already
(:func:`environment_digest`: the standard library, by Python's version, and the sqp_robust
package, by its source).  Site-packages are hashed like any other file (a distribution
edited without a version change, a bare module installed there), and so is data under the
interpreter's prefix (``sys.prefix/share``); a module that the build imported from
site-packages also adds its distribution's name and version.  A build is unknowable if it
loaded a compiled extension from outside the standard library and site-packages (native code
reads files unseen) or read something that is not a regular file (``/proc``, a device, a
FIFO — never opened by the recorder).  User modules already imported when the build starts (a
script's own helpers) are dependencies as well; the *user* modules of the model's directory
tree (not the standard library's, site-packages' or the sqp_robust package's, wherever the
model file sits — the checkout root with its ``.venv`` included) are imported afresh, and the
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
import stat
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
        self.digests: dict[str, Optional[str]] = {}     # file -> SHA-256 when first opened
        self.listings: dict[str, Optional[str]] = {}    # directory -> digest when listed
        self.searched: dict[str, Optional[str]] = {}    # ... of its module names
        self.module_files: dict[str, Optional[str]] = {}    # filled when the build ends
        self.unknowable: list[str] = []
        self.distributions: set = set()
        self.covered, self.library = _environment_roots()
        for path in _user_module_files(self):
            if not self._in_tree(path):             # a script's own helpers, read before
                self.note_file(path)
        self.busy = False

    def is_covered(self, path: str) -> bool:
        """In the standard library or the sqp_robust package: its state is in the key."""
        real = os.path.realpath(path) + os.sep
        return real.startswith(self.covered) and not real.startswith(self.library)

    def is_user(self, path: str) -> bool:
        """Neither covered nor in site-packages: a user's module (imported afresh)."""
        real = os.path.realpath(path) + os.sep
        return not real.startswith(self.library) and not self.is_covered(path)

    def _in_tree(self, path: str) -> bool:
        path = os.path.realpath(path)
        return path == self.model_dir or path.startswith(self.model_dir + os.sep)

    def note_file(self, path: str) -> None:
        """A file the build opens (or imports): its digest now, before it is read."""
        path = _source_of(path)
        if path in self.digests or self.is_covered(path):
            return
        if path.startswith(_LIVE_TREES):
            self.unknowable.append(f"read {path}, which is not a regular file")
            return
        try:
            mode = os.stat(path).st_mode
        except OSError:
            self.digests[path] = None           # missing now: a file made later is a miss
            return
        if stat.S_ISDIR(mode):
            return
        if not stat.S_ISREG(mode):
            self.unknowable.append(f"read {path}, which is not a regular file")
            return
        self.digests[path] = file_digest(path)

    def note_listing(self, path: str, import_system: bool) -> None:
        if not import_system:
            if path not in self.listings and not self.is_covered(path):
                self.listings[path] = listing_digest(path)
        elif self._in_tree(path) and path not in self.searched:
            self.searched[path] = listing_digest(path, modules_only=True)

    def finish(self) -> None:
        """At the end of the build: the files of the modules it imported (a module whose
        file was not seen opened, e.g. a compiled extension, is hashed now)."""
        for name, path in self.module_files.items():
            if path is None or self.is_covered(path):
                continue
            in_library = not self.is_user(path)
            if in_library:
                self.distributions.update(_distributions_of(name))
            if path.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)) and \
                    not in_library:
                self.unknowable.append(f"loaded the compiled extension {name} ({path}), "
                                       "whose reads are not seen")
                continue
            self.note_file(path)

    def manifest(self) -> dict:
        """``{"files": [[path, sha256]], "listings": [[dir, sha256]], "module_listings":
        [[dir, sha256]], "distributions": [[name, version]], "unknowable": [reason]}`` (see
        the module docstring)."""
        return {"files": [[p, self.digests[p]] for p in sorted(self.digests)],
                "listings": [[d, self.listings[d]] for d in sorted(self.listings)],
                "module_listings": [[d, self.searched[d]] for d in sorted(self.searched)],
                "distributions": sorted([list(d) for d in self.distributions]),
                "unknowable": list(dict.fromkeys(self.unknowable))}


def file_digest(path: str) -> Optional[str]:
    """SHA-256 of a regular file's bytes (None if it cannot be read: e.g. removed since;
    ``"not a regular file"`` for a FIFO or device, which is never read: no hang)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return "not a regular file"
        with os.fdopen(os.dup(fd), "rb") as handle:
            return hashlib.file_digest(handle, "sha256").hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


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
    :class:`BuildRecord`.  The user modules of the model's directory tree are imported
    afresh (never the standard library's, site-packages' or the sqp_robust package's: a
    model file in the checkout root builds with the same HybridModel class); those the
    process had imported before are put back afterwards (the objects it holds: a test
    module whose functions a worker pool pickles by name)."""
    _install_hook()
    record = BuildRecord(model_path.parent)
    aside = {}                  # the process's own user modules of the tree, back afterwards
    for name, module in list(sys.modules.items()):
        path = _module_file(module)
        if path is not None and record._in_tree(path) and record.is_user(path):
            aside[name] = sys.modules.pop(name)
    present = set(sys.modules)
    token = _RECORD.set(record)
    try:
        yield record
    finally:
        _RECORD.reset(token)
        record.module_files = {name: _module_file(sys.modules.get(name))
                               for name in record.modules}
        record.finish()
        for name in set(sys.modules) - present:     # the build's own helpers stay private:
            path = _module_file(sys.modules[name])  # another model's `helpers` is not these
            if path is not None and record.is_user(path) and \
                    not name.startswith(_MODEL_MODULES):
                del sys.modules[name]
        for name, module in aside.items():          # a script's (or pytest's) modules stay
            sys.modules.setdefault(name, module)    # the objects it holds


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
            record.note_file(os.path.abspath(os.fsdecode(path)))
    elif event == "sqlite3.connect":
        if args and args[0] not in (":memory:", b":memory:", ""):
            record.note_file(os.path.abspath(os.fsdecode(args[0])))
    elif event in ("os.listdir", "os.scandir"):
        if isinstance(args[0], int):
            return
        path = os.path.abspath(os.fsdecode(args[0] or "."))
        caller = sys._getframe(2).f_globals.get("__name__", "")
        record.note_listing(path, caller in _IMPORT_SYSTEM)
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


def _environment_roots() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(covered, library): the directories whose state is in the key (the standard library,
    the sqp_robust package) and the site-packages directories (hashed like any file; a
    site-packages directory inside the standard library's is not covered)."""
    covered = {os.path.dirname(os.__file__), sysconfig.get_path("stdlib"),
               sysconfig.get_path("platstdlib")}
    covered.update(str(d) for d in package_directories())
    library = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    try:
        library.update(site.getsitepackages())
        library.add(site.getusersitepackages())
    except AttributeError:          # a virtualenv's site without these
        pass

    def roots(paths) -> tuple[str, ...]:
        real = {os.path.realpath(p) for p in paths if p}
        return tuple(sorted(r + os.sep for r in real if r != os.sep))   # never the disk

    return roots(covered), roots(library)


def _user_module_files(record: BuildRecord) -> list[str]:
    """Files of the user modules already imported (neither covered nor site-packages')."""
    found = []
    for module in list(sys.modules.values()):
        path = _module_file(module)
        if path is not None and record.is_user(path) and os.path.isfile(path):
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
