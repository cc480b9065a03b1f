"""On-disk cache of the generated code of users' model files, across runs.

Generating the NumPy code of a model (SymPy derivatives up to second order) takes seconds to
tens of seconds for a multi-body Lagrangian model, and every CLI call would otherwise repeat
it.  The cache keeps one generated module per model file, found by its *key* and valid while
its *dependencies* are unchanged:

* the key (:func:`model_file_key`): the model file's resolved path and bytes, the bytes of
  the data files it names in a module-level ``DATA_FILES = ("path", ...)`` (paths relative
  to the model file, e.g. the URDF a model is built from; read with ``ast.literal_eval``,
  the file is not executed — for data read where the audit hook cannot see it), and the
  environment (:func:`~sqp_robust.compiled.build_record.environment_digest`: Python's, NumPy's
  and SymPy's versions and the source of the sqp_robust package, code generator and URDF
  reader included);
* the dependencies, recorded while the model was built
  (:mod:`sqp_robust.compiled.build_record`: an audit hook notes the modules imported and the
  files and directories read) and stored in the entry: each file's SHA-256 (taken when the
  build opened it, site-packages and the interpreter's prefix included), each directory
  listing's, and the version of each installed distribution the build imported.  A lookup
  hashes them again; any difference (an edited helper module, a changed data file, a new
  file in a globbed directory) is a miss, and the model is built afresh.

A build whose inputs cannot be known (it used the network, ran a subprocess, loaded native
code from outside the environment, read a device or ``/proc``) is not cached: every run builds
the model, and says so once (:class:`CodeCacheWarning`).

Location: ``$SQP_ROBUST_CACHE_DIR``, else ``$XDG_CACHE_HOME/sqp-robust``, else
``~/.cache/sqp-robust``; ``SQP_ROBUST_CACHE_DIR=off`` disables it.  Entries are written
atomically (temporary file + rename, mode 0644, the directory created 0700) and carry the
SHA-1 of their own body, checked on read: a corrupt or truncated entry is never executed; it
is regenerated and replaced, with one warning.  The checksum finds damage, not tampering: an
entry is executed only if this user alone can have written it — a regular file, not a
symbolic link, owned by this user and not writable by group or others (checked on the opened
file); any other entry (another user's, in a shared cache directory) is removed and
regenerated, with one warning.  A cache directory or entry that cannot be read or written (read-only, not a
directory) is skipped with one warning; the command goes on without it.
"""

from __future__ import annotations

import ast
import errno
import hashlib
import json
import os
import stat
import warnings
from pathlib import Path
from typing import Optional

from sqp_robust.common.io import OutputPathError, write_text_atomic
from sqp_robust.compiled.build_record import (
    distribution_version,
    environment_digest,
    file_digest,
    listing_digest,
)

_HEADER = "# sqp-robust code cache entry, body sha1 "
_MANIFEST = "# dependencies "


class CodeCacheWarning(UserWarning):
    """The code cache was skipped, or an entry replaced (one line)."""


def cache_dir() -> Optional[Path]:
    """The cache directory (None when disabled)."""
    explicit = os.environ.get("SQP_ROBUST_CACHE_DIR")
    if explicit:
        return None if explicit.lower() == "off" else Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sqp-robust"


def model_file_key(path: Path) -> str:
    """The cache key of a model file (see the module docstring)."""
    digest = hashlib.sha256(environment_digest().encode())
    digest.update(b"\0path\0" + str(path).encode("utf-8", "surrogateescape"))
    digest.update(b"\0model\0" + path.read_bytes())
    for name in data_files(path):
        data = path.parent / name
        digest.update(b"\0data\0" + name.encode() + b"\0")
        digest.update(data.read_bytes() if data.is_file() else b"\0missing")
    return digest.hexdigest()[:32]


class DataFilesError(ValueError):
    """A ``DATA_FILES`` entry that cannot name a file (the message names the entry)."""


def data_files(path: Path) -> tuple[str, ...]:
    """The paths of a model file's module-level ``DATA_FILES`` literal (() without one, or
    when it is not a literal tuple or list of strings, or the file is not a regular file —
    a FIFO is never read).  Raises :class:`DataFilesError` for an entry that is no file
    name (a lone surrogate, which no file system path can hold, or a NUL)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return ()
        tree = ast.parse(path.read_bytes())
    except (SyntaxError, ValueError, OSError):
        return ()
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "DATA_FILES"
                                                for t in node.targets):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                return ()
            if isinstance(value, (tuple, list)) and all(isinstance(v, str) for v in value):
                for i, name in enumerate(value):
                    _check_name(i, name)
                return tuple(value)
    return ()


def _check_name(i: int, name: str) -> None:
    try:
        name.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise DataFilesError(f"DATA_FILES[{i}]: {name!r} is not a file name (it holds a lone "
                             f"surrogate, U+{ord(name[exc.start]):04X})") from None
    if "\0" in name or not name:
        raise DataFilesError(f"DATA_FILES[{i}]: {name!r} is not a file name")


def data_file_paths(path) -> list[Path]:
    """The files a model file's ``DATA_FILES`` names (relative to it); [] if it names none
    or an entry is no file name (loading the model file reports that)."""
    try:
        return [Path(path).parent / name for name in data_files(Path(path))]
    except DataFilesError:
        return []


def unchanged(manifest: dict) -> bool:
    """Whether every dependency of an entry still has the digest (version) it was built with."""
    return all(file_digest(p) == d for p, d in manifest.get("files", [])) and \
        all(listing_digest(p) == d for p, d in manifest.get("listings", [])) and \
        all(listing_digest(p, True) == d for p, d in manifest.get("module_listings", [])) and \
        all(distribution_version(n) == v for n, v in manifest.get("distributions", []))


class CodeCache:
    """The cache as one load uses it: at most one warning, after which an unusable cache is
    left alone."""

    def __init__(self, label: str = "model file"):
        self.directory = cache_dir()
        self.label = label
        self.skipped = self.directory is None
        self._warned = False

    def warn(self, text: str) -> None:
        if not self._warned:
            self._warned = True
            warnings.warn(CodeCacheWarning(text), stacklevel=3)

    def skip(self, what: str, exc: BaseException) -> None:
        reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())
        self.skipped = True
        self.warn(f"the code cache is skipped ({what}: {reason}); the model's code is "
                  "generated in this run and not kept (nor its compiled kernels: it runs on "
                  "the NumPy reference)")

    def entry(self, key: str) -> Path:
        return self.directory / f"model-{key}.py"

    def lookup(self, key: str) -> Optional[tuple[str, dict]]:
        """(generated source, manifest) of ``key`` if its dependencies are unchanged.  An
        entry that another user could have written (owned by another user, writable by
        group or others, a symbolic link) is never executed: it is removed (replaced by the
        generated code), with one warning."""
        if self.skipped:
            return None
        entry = self.entry(key)
        try:
            raw = _read_own_entry(entry)
        except FileNotFoundError:
            return None
        except _Untrusted as exc:
            self.warn(f"the code cache entry {entry} {exc}; it is not executed: generating "
                      "the model's code again")
            self.forget(key)
            return None
        except OSError as exc:          # a directory, no permission, a file in the way
            self.skip(f"cannot read {entry}", exc)
            return None
        parsed = _parse(raw)
        if parsed is None:
            self.warn(f"the code cache entry {entry} is damaged (its checksum does not "
                      "match); generating the model's code again")
            return None
        manifest, source = parsed
        return (source, manifest) if unchanged(manifest) else None

    def store(self, key: str, source: str, manifest: dict) -> None:
        """Keep ``source`` for the next run (atomically); a cache that cannot be written is
        skipped with one warning."""
        if self.skipped:
            return
        body = f"{_MANIFEST}{json.dumps(manifest, separators=(',', ':'))}\n{source}"
        text = f"{_HEADER}{hashlib.sha1(body.encode('utf-8')).hexdigest()}\n{body}"
        entry = self.entry(key)
        try:
            entry.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            write_text_atomic(entry, text)
            os.chmod(entry, 0o644)      # never group-writable (a umask of 002): trusted
        except (OSError, OutputPathError) as exc:
            self.skip(f"cannot write {entry}", exc)

    def forget(self, key: str) -> None:
        """Remove the entry of ``key`` (e.g. one whose code no longer loads)."""
        if not self.skipped:
            try:
                self.entry(key).unlink()
            except OSError:
                pass


class _Untrusted(Exception):
    """A cache entry that another user could have written (the message says why)."""


def _read_own_entry(entry: Path) -> bytes:
    """The bytes of a cache entry that only this user can have written: a regular file (not
    a symbolic link: ``O_NOFOLLOW``), owned by this user, not writable by group or others —
    checked on the open file, so that a swap after the check is not read."""
    try:
        fd = os.open(entry, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) |
                     getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        if exc.errno == errno.ELOOP or entry.is_symlink():
            raise _Untrusted("is a symbolic link") from None
        raise
    with os.fdopen(fd, "rb") as handle:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR))
        if not stat.S_ISREG(st.st_mode):
            raise _Untrusted("is not a regular file")
        if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
            raise _Untrusted(f"is owned by another user (uid {st.st_uid})")
        if st.st_mode & 0o022:
            raise _Untrusted(f"is writable by group or others (mode "
                             f"{stat.S_IMODE(st.st_mode):04o})")
        return handle.read()


def _parse(raw: bytes) -> Optional[tuple[dict, str]]:
    """(manifest, source) of an entry's bytes; None if damaged."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return None
    head, _, body = text.partition("\n")
    if not head.startswith(_HEADER) or \
            head[len(_HEADER):] != hashlib.sha1(body.encode("utf-8")).hexdigest():
        return None
    line, _, source = body.partition("\n")
    if not line.startswith(_MANIFEST):
        return None
    try:
        manifest = json.loads(line[len(_MANIFEST):])
    except ValueError:
        return None
    return (manifest, source) if isinstance(manifest, dict) else None


# the functions of the old interface (tests and callers that hold one key)

def read_cached(key: str) -> Optional[str]:
    """The cached source of ``key`` if present, undamaged and its dependencies unchanged."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodeCacheWarning)
        hit = CodeCache().lookup(key)
    return None if hit is None else hit[0]


def write_cached(key: str, source: str, manifest: Optional[dict] = None) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodeCacheWarning)
        CodeCache().store(key, source, manifest or {})


def forget(key: str) -> None:
    CodeCache().forget(key)
