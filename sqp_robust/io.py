"""File input and output that never loses anything.

Output: every file is written to a temporary file beside its destination, flushed to disk and
renamed into place, so a reader (or a crash, or Ctrl-C) never sees half a file and an existing
file is replaced only by a complete new one.

Input: :func:`read_json` reads a JSON file with clear one-line errors (missing, not a file,
too large, not UTF-8, invalid JSON with line and column, nested too deeply, duplicate keys).
Nothing read is ever executed.  Python's ``json`` accepts the non-standard literals ``NaN``,
``Infinity`` and ``-Infinity``; they are parsed to floats here so that the validators can reject
them *naming the field* (``x0[1]: must be a finite number, got NaN``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

MAX_PROBLEM_BYTES = 10 * 2 ** 20        # problem files: 10 MiB
MAX_RESULT_BYTES = 1024 * 2 ** 20       # result / Monte Carlo files: 1 GiB


class JSONInputError(ValueError):
    """A JSON input file cannot be read; the message is one line and names the file."""


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync it and rename it into place.

    On any failure (including KeyboardInterrupt) the temporary file is removed and an existing
    ``path`` is left untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)   # mkstemp creates 0600; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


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
    p = Path(path)
    label = str(path)
    if not p.exists():
        raise JSONInputError(f"file not found: {label}")
    if p.is_dir():
        raise JSONInputError(f"{label} is a directory, not a JSON file")
    if not p.is_file():
        raise JSONInputError(f"{label} is not a regular file")
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise JSONInputError(f"{label} is {size_text(size)}; {what or 'input'} files are "
                                 f"limited to {size_text(max_bytes)}")
        raw = p.read_bytes()
    except OSError as exc:
        raise JSONInputError(f"cannot read {label}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise JSONInputError(f"{label} is not a UTF-8 text file (byte {exc.start} is "
                             f"0x{raw[exc.start]:02x})") from None
    return parse_json_text(text, label)
