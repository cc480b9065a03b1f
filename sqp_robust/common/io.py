"""File input and output that never loses anything.

Output (:func:`check_output_path`, :func:`write_bytes_atomic`): an output is a regular file —
never a device, FIFO, socket, directory, a name with a trailing slash, a symbolic link (unless
the caller follows it to its target), a read-only file, a file of the installed package or an
input of the same command.  It is written to a temporary file beside its destination (a name
that fits the file system's name limit), flushed to disk and renamed into place, so a reader
(or a crash, or Ctrl-C) never sees half a file and an existing file is replaced only by a
complete new one.  The new file keeps the old one's permission bits (and owner, where
allowed); a new file gets 0666 minus the umask, like any file a program creates.

Input: :func:`read_json` reads a JSON file with clear one-line errors (missing, not a file,
unreadable, too large, not UTF-8, invalid JSON with line and column, nested too deeply,
duplicate keys).  Nothing read is ever executed.  Python's ``json`` accepts the non-standard
literals ``NaN``, ``Infinity`` and ``-Infinity``; they are parsed to floats here so that the
validators can reject them *naming the field* (``x0[1]: must be a finite number, got NaN``).
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

MAX_PROBLEM_BYTES = 10 * 2 ** 20        # problem files: 10 MiB
MAX_RESULT_BYTES = 1024 * 2 ** 20       # result / Monte Carlo files: 1 GiB
MAX_JSON_DEPTH = 64                     # nesting of a result / report (the tool writes ≤ 6)
DEFAULT_NAME_MAX = 255
_TEMP_EXTRA = len(b"..") + 8 + len(b".tmp")   # "." NAME "." random(8) ".tmp"
# the directories of the installed package (output there is refused)
PACKAGE_PARTS = ("sqp_robust", "sqp_robust.models", "sqp_robust.codegen", "sqp_robust.examples",
                 "sqp_robust.problems")


class JSONInputError(ValueError):
    """A JSON input file cannot be read; the message is one line and names the file."""


class OutputPathError(ValueError):
    """An output path that must not be written; the message is one line naming the path."""


# ---------------------------------------------------------------------------------------
# output

def package_directories() -> tuple[Path, ...]:
    """The resolved directories of the installed package and its mapped sub-packages."""
    import importlib.util

    found = []
    for name in PACKAGE_PARTS:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        for location in (spec.submodule_search_locations or []) if spec else []:
            found.append(Path(os.path.realpath(location)))
    return tuple(dict.fromkeys(found))


def file_kind(mode: int) -> str:
    """What a file that is not a regular file is ("a FIFO (named pipe)", …), for messages."""
    return _kind_of(mode)


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link")):
        if test(mode):
            return name
    return "not a regular file"


def _os_reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _stat(path, error, missing: str, failed: str) -> os.stat_result:
    """``os.stat(path)``; a missing path or any other OSError as ``error`` (one line)."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        raise error(missing) from None
    except OSError as exc:
        raise error(f"{failed}: {_os_reason(exc)}") from None


def name_limit(directory) -> int:
    """The longest file name (in bytes) the file system of ``directory`` allows."""
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return DEFAULT_NAME_MAX


def _short(text: str, keep: int = 40) -> str:
    return text if len(text) <= keep else text[:keep] + "…"


def _long_name(path: str) -> str:
    """The message for a path with a component over the file system's name limit."""
    parent = os.path.dirname(path) or "."
    while parent and not os.path.isdir(parent):
        parent = os.path.dirname(parent) or "."
    limit = name_limit(parent)
    longest = max(path.split(os.sep), key=lambda part: len(os.fsencode(part)))
    return (f"the file name {_short(longest)!r} is {len(os.fsencode(longest))} bytes long; "
            f"this file system allows at most {limit}")


def _destination(path: str, follow_symlinks: bool) -> tuple[str, Optional[os.stat_result]]:
    """The file to replace (a symlink's target when following) and its lstat (None: new)."""
    seen = 0
    while True:
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return path, None
        except OSError as exc:
            if exc.errno == errno.ENOTDIR:
                raise OutputPathError(f"{path}: a part of the path is not a directory") from None
            if exc.errno == errno.ENAMETOOLONG:
                raise OutputPathError(_long_name(path)) from None
            raise OutputPathError(f"cannot use {path}: {_os_reason(exc)}") from None
        if not stat.S_ISLNK(st.st_mode):
            return path, st
        if not follow_symlinks:
            raise OutputPathError(f"{path} is a symbolic link (to {os.readlink(path)}); "
                                  "refusing to replace the link by a file (write to its target "
                                  "with --follow-symlinks, or choose another name)")
        seen += 1
        if seen > 40:
            raise OutputPathError(f"{path}: too many levels of symbolic links")
        target = os.readlink(path)
        path = os.path.join(os.path.dirname(path), target)


def _check_existing(path: str, st: os.stat_result) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise OutputPathError(f"{path} is a directory; give a file name")
    if not stat.S_ISREG(st.st_mode):
        raise OutputPathError(f"{path} is {_kind_of(st.st_mode)}, not a regular file; "
                              "refusing to replace it")
    if not st.st_mode & 0o222 or not os.access(path, os.W_OK):
        raise OutputPathError(f"{path} is read-only (mode {stat.S_IMODE(st.st_mode):04o}); "
                              "refusing to replace it (make it writable or remove it first)")


def _check_directory(path: str) -> None:
    parent = os.path.dirname(path) or "."
    st = _stat(parent, OutputPathError, f"directory {os.path.abspath(parent)} does not exist",
               f"cannot use the directory {parent}")
    if not stat.S_ISDIR(st.st_mode):
        raise OutputPathError(f"{parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"directory {os.path.abspath(parent)} is not writable")
    if len(os.fsencode(os.path.basename(path))) > name_limit(parent):
        raise OutputPathError(_long_name(path))


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def _writable_target(text: str, follow_symlinks: bool) -> str:
    """The regular file (or new name) that writing ``text`` replaces, checked."""
    if not text:
        raise OutputPathError("empty file name")
    if text.endswith(("/", os.sep)):
        raise OutputPathError(f"{text} ends with '/'; give a file name (a trailing slash "
                              "names a directory)")
    target, st = _destination(text, follow_symlinks)
    if st is not None:
        _check_existing(target, st)
    _check_directory(target)
    return target


def check_output_path(path, inputs: Iterable[tuple[str, Any]] = (),
                      follow_symlinks: bool = False) -> str:
    """Check, before any work, that ``path`` may be written; return the file to replace.

    Raises :class:`OutputPathError` (one line, naming the path) for an empty name, a trailing
    slash, a directory, a device, FIFO or socket, a symbolic link (unless ``follow_symlinks``),
    a read-only file, a missing or unwritable directory, a name over the file system's limit,
    a file of the installed package, or one of ``inputs`` (``(what, path)`` pairs).
    """
    text = os.fspath(path)
    target = _writable_target(text, follow_symlinks)
    for what, source in inputs:
        if source and _same_file(os.fspath(source), target):
            raise OutputPathError(f"{text} is also the input {what}; refusing to overwrite it "
                                  "(choose another output file)")
    _outside_package(text, target)
    return target


def _outside_package(text: str, target: str) -> None:
    real = Path(os.path.realpath(target))
    for directory in package_directories():
        if real == directory or directory in real.parents:
            raise OutputPathError(f"{text} is inside the installed sqp_robust package "
                                  f"({directory}); refusing to write there (choose a "
                                  f"{'directory' if text.endswith(os.sep) else 'file'} "
                                  "outside it)")


def check_output_directory(path, names: Iterable[str], inputs: Iterable[tuple[str, Any]] = (),
                           follow_symlinks: bool = False) -> str:
    """Check, before any work, a directory that will hold the outputs ``names``: an existing,
    writable directory whose ``names`` may each be written (:func:`check_output_path`, the
    ``inputs`` included), or a new name in a writable directory (the name within the file
    system's limit, not in the installed package).  Raises :class:`OutputPathError`."""
    text = os.fspath(path)
    if not text:
        raise OutputPathError("empty directory name")
    bare = text.rstrip(os.sep) or text
    try:
        st = os.stat(bare)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            raise OutputPathError(f"{text}: a part of the path is not a directory") from None
        if exc.errno == errno.ENAMETOOLONG:
            raise OutputPathError(_long_name(bare)) from None
        raise OutputPathError(f"cannot use {text}: {_os_reason(exc)}") from None
    if st is None:
        _check_directory(bare)
        _outside_package(text + os.sep, bare)
        return bare
    if not stat.S_ISDIR(st.st_mode):
        raise OutputPathError(f"{text} exists and is not a directory")
    if not os.access(bare, os.W_OK | os.X_OK):
        raise OutputPathError(f"directory {os.path.abspath(bare)} is not writable")
    for name in names:
        check_output_path(os.path.join(bare, name), inputs, follow_symlinks)
    return bare


def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)       # no way to read it without setting it (restored at once)
    os.umask(mask)
    return mask


def _temporary(target: str, suffix: bytes = b".tmp") -> tuple[int, str]:
    """A temporary file beside ``target`` whose name fits the file system's name limit."""
    directory = os.path.dirname(target) or "."
    name = os.fsencode(os.path.basename(target))
    keep = max(1, name_limit(directory) - _TEMP_EXTRA)
    fd, tmp = tempfile.mkstemp(prefix=b"." + name[:keep] + b".", suffix=suffix,
                               dir=os.fsencode(directory))
    return fd, os.fsdecode(tmp)


def temporary_name(target: str, suffix: bytes = b".old") -> str:
    """A fresh name beside ``target`` (created empty by mkstemp, then removed: a name for a
    hard link, which must not exist)."""
    fd, name = _temporary(target, suffix)
    os.close(fd)
    os.unlink(name)
    return name


def _adopt_metadata(fd: int, existing: Optional[os.stat_result]) -> None:
    """The new file keeps the old one's permission bits (and owner if allowed), or 0666 minus
    the umask if there is none (mkstemp creates 0600)."""
    if existing is None:
        os.fchmod(fd, 0o666 & ~_umask())
        return
    try:
        if (existing.st_uid, existing.st_gid) != (os.geteuid(), os.getegid()):
            os.fchown(fd, existing.st_uid, existing.st_gid)
    except OSError:
        pass
    os.fchmod(fd, stat.S_IMODE(existing.st_mode))


def sync_directory(directory: str) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path, data: bytes, follow_symlinks: bool = False,
                       on_staged: Optional[Callable[[tuple[int, int]], None]] = None) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync it and rename it into place.

    The destination is checked again just before (a regular file or a new name, see
    :func:`check_output_path`; inputs and the package are the caller's to check), so a FIFO
    or link put there meanwhile is not replaced.  ``on_staged`` gets the new file's
    ``(st_dev, st_ino)`` before the rename, so that a caller interrupted around the rename can
    tell whether the file is already in place.  On any failure (KeyboardInterrupt included)
    the temporary file is removed and an existing ``path`` is left untouched.
    """
    tmp, target, staged = stage_bytes(path, data, follow_symlinks)
    try:
        if on_staged is not None:
            on_staged((staged.st_dev, staged.st_ino))
        os.replace(tmp, target)
    except BaseException:
        remove_quietly(tmp)
        raise
    sync_directory(os.path.dirname(target) or ".")


def stage_bytes(path, data: bytes, follow_symlinks: bool = False
                ) -> tuple[str, str, os.stat_result]:
    """``data`` in a new temporary file beside the file that writing ``path`` replaces
    (checked as in :func:`write_bytes_atomic`), flushed and fsynced, with the old file's
    permission bits: (temporary, target, the temporary's stat).  Removed on any failure."""
    target = _writable_target(os.fspath(path), follow_symlinks)
    try:
        existing = os.stat(target)
    except FileNotFoundError:
        existing = None
    fd, tmp = _temporary(target)
    try:
        with os.fdopen(fd, "wb") as handle:
            _adopt_metadata(handle.fileno(), existing)
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
            staged = os.fstat(handle.fileno())
    except BaseException:
        remove_quietly(tmp)
        raise
    return tmp, target, staged


def remove_quietly(path: str) -> None:
    """Remove a temporary file if it is still there (a failure to do so is not reported)."""
    try:
        if os.path.lexists(path):
            os.unlink(path)
    except OSError:
        pass


def write_text_atomic(path, text: str, follow_symlinks: bool = False,
                      on_staged: Optional[Callable[[tuple[int, int]], None]] = None) -> None:
    write_bytes_atomic(path, text.encode("utf-8"), follow_symlinks, on_staged)


def _finite_or_null(obj):
    """JSON has no NaN/Infinity: non-finite floats become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v) for v in obj]
    return obj


def dumps_json(obj) -> str:
    """Plain, strict JSON text (non-finite numbers as null)."""
    return json.dumps(_finite_or_null(obj), indent=1, allow_nan=False) + "\n"


# ---------------------------------------------------------------------------------------
# input

class _DuplicateKey(ValueError):
    pass


def _no_duplicates(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def json_depth(obj, limit: int = MAX_JSON_DEPTH) -> int:
    """How deeply ``obj`` nests lists and objects (without recursion; stops past ``limit``)."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            depth += 1
            deepest = max(deepest, depth)
            if deepest > limit:
                return deepest
            stack.extend((v, depth) for v in (value.values() if isinstance(value, dict)
                                              else value))
    return deepest


def size_text(n: float) -> str:
    """A byte count for messages: ``11.0 MiB``."""
    for unit, scale in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20),
                        ("KiB", 2 ** 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n:.0f} bytes"


def parse_json_text(text: str, name: str) -> Any:
    """Parse JSON text; raises :class:`JSONInputError` with one line naming ``name``."""
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        hint = " (the file is empty)" if not text.strip() else ""
        raise JSONInputError(f"{name} is not valid JSON: {exc.msg} (line {exc.lineno}, "
                             f"column {exc.colno}){hint}") from None
    except _DuplicateKey as exc:
        key = str(exc.args[0])
        key = key if len(key) <= 40 else key[:40] + "…"
        raise JSONInputError(f"{name}: the key {key!r} appears twice in one object "
                             "(JSON objects must not repeat a key)") from None
    except RecursionError:
        raise JSONInputError(f"{name} is nested too deeply to be a valid input") from None
    except ValueError as exc:          # e.g. an integer literal with more than 4300 digits
        raise JSONInputError(f"{name} is not valid JSON: {str(exc).splitlines()[0]}") from None


def read_json(path, what: str = "", max_bytes: int = MAX_PROBLEM_BYTES) -> Any:
    """Read and parse a JSON file with one-line errors (:class:`JSONInputError`).

    ``what`` prefixes nothing; it is only used in messages (e.g. ``"problem file"``).
    """
    label = str(path)
    st = _stat(path, JSONInputError, f"file not found: {label}", f"cannot read {label}")
    if stat.S_ISDIR(st.st_mode):
        raise JSONInputError(f"{label} is a directory, not a JSON file")
    if not stat.S_ISREG(st.st_mode):
        raise JSONInputError(f"{label} is {_kind_of(st.st_mode)}, not a regular file")
    if st.st_size > max_bytes:
        raise JSONInputError(f"{label} is {size_text(st.st_size)}; {what or 'input'} files are "
                             f"limited to {size_text(max_bytes)}")
    try:
        with open(path, "rb") as handle:
            raw = handle.read(max_bytes + 1)
    except OSError as exc:
        raise JSONInputError(f"cannot read {label}: {_os_reason(exc)}") from None
    if len(raw) > max_bytes:
        raise JSONInputError(f"{label} is over {size_text(max_bytes)}; {what or 'input'} files "
                             "are limited to that")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise JSONInputError(f"{label} is not a UTF-8 text file (byte {exc.start} is "
                             f"0x{raw[exc.start]:02x})") from None
    return parse_json_text(text, label)
