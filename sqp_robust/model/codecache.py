"""On-disk cache of the generated code of users' model files, across runs.

Generating the NumPy code of a model (SymPy derivatives up to second order) takes seconds to
tens of seconds for a multi-body Lagrangian model, and every CLI call would otherwise repeat
it.  The cache keeps one generated module per *key*:

* the bytes of the model file and of the ``.py`` files beside it (helpers it may import),
* the bytes of the data files it names in a module-level ``DATA_FILES = ("path", ...)``
  (paths relative to the model file, e.g. the URDF a model is built from; read with
  ``ast.literal_eval``, the file is not executed),
* the source of the code generator (:mod:`sqp_robust.codegen`) and of the URDF reader
  (:mod:`sqp_robust.model.urdf`, ``urdf_*``), so that a new printer or reader never reuses old
  code.

Location: ``$SQP_ROBUST_CACHE_DIR``, else ``$XDG_CACHE_HOME/sqp-robust``, else
``~/.cache/sqp-robust``; ``SQP_ROBUST_CACHE_DIR=off`` disables it.  Entries are written
atomically (temporary file + rename) and carry the SHA-1 of their own body, checked on read:
a corrupt or truncated entry is ignored (and replaced), never executed half-written.  A cache
that cannot be written (read-only home) is silently skipped.
"""

from __future__ import annotations

import ast
import hashlib
import os
from pathlib import Path
from typing import Optional

from sqp_robust.common.io import write_text_atomic

_HEADER = "# sqp-robust code cache entry, body sha1 "


def cache_dir() -> Optional[Path]:
    """The cache directory (None when disabled)."""
    explicit = os.environ.get("SQP_ROBUST_CACHE_DIR")
    if explicit:
        return None if explicit.lower() == "off" else Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sqp-robust"


def _generator_digest() -> str:
    import sqp_robust.codegen as codegen

    digest = hashlib.sha256()
    for path in sorted(Path(codegen.__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    for path in sorted(Path(__file__).parent.glob("urdf*.py")):    # the URDF → SymPy reader
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def model_file_key(path: Path) -> str:
    """The cache key of a model file (see the module docstring)."""
    digest = hashlib.sha256(_generator_digest().encode())
    digest.update(b"\0model\0" + path.read_bytes())
    for sibling in sorted(path.parent.glob("*.py")):
        if sibling != path and sibling.is_file():
            digest.update(sibling.name.encode() + b"\0" + sibling.read_bytes())
    for name in data_files(path):
        data = path.parent / name
        digest.update(b"\0data\0" + name.encode() + b"\0")
        digest.update(data.read_bytes() if data.is_file() else b"\0missing")
    return digest.hexdigest()[:32]


def data_files(path: Path) -> tuple[str, ...]:
    """The paths of a model file's module-level ``DATA_FILES`` literal (() without one, or
    when it is not a literal tuple or list of strings)."""
    try:
        tree = ast.parse(path.read_bytes())
    except (SyntaxError, ValueError):
        return ()
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "DATA_FILES"
                                                for t in node.targets):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                return ()
            if isinstance(value, (tuple, list)) and all(isinstance(v, str) for v in value):
                return tuple(value)
    return ()


def _entry(key: str) -> Optional[Path]:
    directory = cache_dir()
    return None if directory is None else directory / f"model-{key}.py"


def read_cached(key: str) -> Optional[str]:
    """The cached generated source of ``key``, or None (missing, unreadable or corrupt)."""
    entry = _entry(key)
    if entry is None:
        return None
    try:
        text = entry.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    head, _, body = text.partition("\n")
    if not head.startswith(_HEADER) or \
            head[len(_HEADER):] != hashlib.sha1(body.encode("utf-8")).hexdigest():
        return None
    return body


def write_cached(key: str, source: str) -> None:
    """Store ``source`` under ``key`` (atomically; failures to write are ignored)."""
    entry = _entry(key)
    if entry is None:
        return
    text = f"{_HEADER}{hashlib.sha1(source.encode('utf-8')).hexdigest()}\n{source}"
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(entry, text)
    except OSError:
        pass


def forget(key: str) -> None:
    """Remove the entry of ``key`` (e.g. one whose code no longer loads)."""
    entry = _entry(key)
    if entry is not None:
        try:
            entry.unlink()
        except OSError:
            pass
