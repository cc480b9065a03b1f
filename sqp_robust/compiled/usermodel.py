"""Models from users: a Python model file → a :class:`~sqp_robust.compiled.model.CompiledModel`.

A *model file* is ordinary Python that defines either a function ``build_model()`` returning a
:class:`~sqp_robust.model.HybridModel` (built with :func:`~sqp_robust.model.make_model`), or a
module-level ``MODEL`` holding one.  **It is executed** — load only model files you trust, as
you would any Python script.  Problem files (JSON) are never executed; they only name the model.

Loading (:func:`load_model_file`):

1. the file is imported from its path (``importlib.util.spec_from_file_location``) under a
   private module name, with its own directory on ``sys.path`` for the duration of the import
   and of ``build_model()`` (so it may import helper modules that sit next to it);
2. the model is validated (the :class:`~sqp_robust.model.HybridModel` constructor does that)
   and its NumPy code generated with :func:`sqp_robust.codegen.generate_source`;
3. the generated source is executed from its own file in the code cache
   (:mod:`sqp_robust.compiled.modulefile`, so that numba caches the model's compiled kernels
   and its solves run on them) — **in memory**, on the NumPy reference, where the cache is
   off or cannot be used, and always for :func:`compile_model` — and wrapped as a
   :class:`CompiledModel`.  Nothing is written next to the model file; ``sqp-robust codegen
   --model-file FILE`` writes the generated module (to ``<stem>_generated.py`` or ``--out``)
   for reading.  Across runs the generated code is cached on disk, keyed on the file and
   valid while what its build read is unchanged (:mod:`sqp_robust.compiled.codecache`,
   :mod:`sqp_robust.compiled.build_record`, ``~/.cache/sqp-robust``), so only the first run of
   a model file pays for code generation (and a cached run does not execute the file);
   within one process a model is compiled once while its file and dependencies are
   unchanged.  While the file runs (import and ``build_model()``), what it writes to stdout
   — ``print`` or file descriptor 1 — goes to stderr, so JSON on stdout stays clean.

Every failure raises :class:`ModelFileError` with one line that names the file and says what
is wrong (missing file, syntax error with its line, no model defined, ``build_model()``
raising, a return value that is not a HybridModel, an invalid model).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import sys
import traceback
from pathlib import Path
from types import ModuleType
from typing import Any

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.model.definition import HybridModel, ModelError

__all__ = ["ModelFileError", "load_model_file", "build_model_from_file", "compile_model",
           "module_from_source"]

_CACHE: dict[tuple, tuple] = {}     # (path, size, mtime, cached) -> (model, manifest)


class ModelFileError(ValueError):
    """A model file cannot be loaded; the message is one line naming the file."""


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit] + "…"


def _where_in(exc: BaseException, path: Path) -> str:
    """`` (line N)`` of the innermost traceback frame inside the model file, if any."""
    line = None
    for frame in traceback.extract_tb(exc.__traceback__):
        try:
            same = Path(frame.filename).resolve() == path
        except (OSError, ValueError):
            same = False
        if same:
            line = frame.lineno
    return f" (line {line})" if line else ""


def _describe(exc: BaseException) -> str:
    message = _one_line(exc)
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def module_from_source(source: str, name: str, filename: str = "") -> ModuleType:
    """Compile Python ``source`` into a fresh module object (not added to ``sys.modules``)."""
    module = ModuleType(name)
    module.__file__ = filename or f"<{name}>"
    code = compile(source, module.__file__, "exec")
    exec(code, module.__dict__)  # noqa: S102 - generated code, made by codegen from the model
    module.SOURCE_SHA1 = hashlib.sha1(source.encode("utf-8")).hexdigest()
    module.GENERATED_SOURCE = source     # so that the model can travel to worker processes
    return module


def compile_model(model: HybridModel, origin: str = "") -> CompiledModel:
    """Generate the NumPy code of ``model`` and load it in memory as a CompiledModel."""
    from sqp_robust.codegen import generate_source

    if not isinstance(model, HybridModel):
        raise TypeError(f"expected a HybridModel, got {type(model).__name__}")
    where = f"{origin}: " if origin else ""
    try:
        source = generate_source(model)
    except Exception as exc:  # noqa: BLE001 - reported in one line
        raise ModelFileError(f"{where}code generation for model {model.name} failed: "
                             f"{_describe(exc)}") from None
    digest = hashlib.sha1(source.encode("utf-8")).hexdigest()[:12]
    try:
        module = module_from_source(source, f"sqp_robust_generated_{model.name}_{digest}",
                                    f"<generated code of model {model.name}>")
        return CompiledModel(module)
    except Exception as exc:  # noqa: BLE001 - a codegen bug, but say which model
        raise ModelFileError(f"{where}the generated code of model {model.name} does not load: "
                             f"{_describe(exc)}") from None


def _import_file(path: Path, label: str) -> ModuleType:
    digest = hashlib.sha1(str(path).encode("utf-8")).hexdigest()[:10]
    stem = "".join(c if c.isalnum() else "_" for c in path.stem)
    name = f"sqp_robust_user_model_{stem}_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ModelFileError(f"{label}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # dataclasses and pickling look modules up here
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        sys.modules.pop(name, None)
        line = f" line {exc.lineno}" if exc.lineno else ""
        raise ModelFileError(f"{label}{line}: syntax error: {_one_line(exc.msg)} — a model file "
                             "must be Python source") from None
    except BaseException as exc:
        sys.modules.pop(name, None)
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise ModelFileError(f"{label}: importing it raised {_describe(exc)}"
                             f"{_where_in(exc, path)}") from None
    return module


def _model_of(module: ModuleType, path: Path, label: str) -> HybridModel:
    build = getattr(module, "build_model", None)
    if build is not None:
        if not callable(build):
            raise ModelFileError(f"{label}: build_model is {type(build).__name__}, not a function")
        try:
            model = build()
        except ModelError as exc:
            raise ModelFileError(f"{label}: invalid model: {_one_line(exc)}") from None
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise ModelFileError(f"{label}: build_model() raised {_describe(exc)}"
                                 f"{_where_in(exc, path)}") from None
        what = "build_model() returned"
    elif hasattr(module, "MODEL"):
        model, what = module.MODEL, "MODEL is"
    else:
        raise ModelFileError(f"{label} defines no model: expected a function build_model() "
                             "returning a HybridModel (sqp_robust.model.make_model), or a "
                             "module-level MODEL")
    if not isinstance(model, HybridModel):
        raise ModelFileError(f"{label}: {what} {_kind(model)}, not a sqp_robust.model."
                             "HybridModel (build it with sqp_robust.model.make_model)")
    return model


def _kind(value: Any) -> str:
    if value is None:
        return "None"
    name = type(value).__name__
    return f"an {name}" if name[:1].lower() in "aeiou" else f"a {name}"


def _check_path(path) -> tuple[Path, str]:
    import stat

    from sqp_robust.common.io import file_kind

    label = f"model file {path}"
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise ModelFileError(f"{label}: file not found") from None
    except OSError as exc:          # e.g. in a directory one cannot enter
        raise ModelFileError(f"{label}: cannot read it: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise ModelFileError(f"{label}: is a directory, not a Python file")
    if not stat.S_ISREG(mode):      # a FIFO would block the read below (and the import)
        raise ModelFileError(f"{label}: is {file_kind(mode)}, not a regular file")
    if p.suffix != ".py":
        raise ModelFileError(f"{label}: not a Python file (expected a .py file defining "
                             "build_model())")
    try:
        p.read_bytes()[:1]
    except OSError as exc:
        raise ModelFileError(f"{label}: cannot read it: {exc.strerror or exc}") from None
    return p.resolve(), label


def build_model_from_file(path) -> HybridModel:
    """Execute the model file ``path`` and return its HybridModel (see the module docstring)."""
    return _build(*_check_path(path))


def _build(resolved: Path, label: str) -> HybridModel:
    """Import the model file and call ``build_model()``, its directory on ``sys.path`` and
    its output (Python's and file descriptor 1's) on stderr."""
    directory = str(resolved.parent)
    added = directory not in sys.path
    if added:
        sys.path.insert(0, directory)
    try:
        with stdout_to_stderr():
            module = _import_file(resolved, label)
            return _model_of(module, resolved, label)
    finally:
        if added:
            try:
                sys.path.remove(directory)
            except ValueError:
                pass


@contextlib.contextmanager
def stdout_to_stderr():
    """What runs inside writes to stderr, not stdout (which may hold the JSON output): both
    ``sys.stdout`` and file descriptor 1 (``os.write(1, …)``, C code's ``printf``)."""
    import os

    saved = None
    try:
        sys.stdout.flush()
    except (OSError, ValueError, AttributeError):
        pass
    try:
        os.fstat(2)
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:                  # fd 1 or 2 closed: Python's level only
        if saved is not None:
            os.close(saved)
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            try:
                sys.stderr.flush()
            except (OSError, ValueError, AttributeError):
                pass
            os.dup2(saved, 1)
            os.close(saved)


def load_model_file(path, use_cache: bool = True) -> CompiledModel:
    """The compiled model defined by the Python model file ``path``.

    The generated code is cached on disk across runs, keyed on the file and valid while what
    its build read is unchanged (:mod:`sqp_robust.compiled.codecache`); a cache hit does not
    execute the model file.  Within a process a model is compiled once while its file and
    dependencies are unchanged.  Raises :class:`ModelFileError` (one line, naming the file)
    on any problem.
    """
    from sqp_robust.compiled.codecache import unchanged

    resolved, label = _check_path(path)
    stat = resolved.stat()
    key = (str(resolved), stat.st_size, stat.st_mtime_ns, use_cache)
    held = _CACHE.get(key)
    if held is not None and unchanged(held[1]):
        return held[0]
    compiled, manifest = _cached_compile(resolved, label) if use_cache else \
        _recorded_compile(resolved, label)
    if manifest is not None:
        _CACHE[key] = (compiled, manifest)
    return compiled


def _recorded_compile(resolved: Path, label: str):
    """(compiled model, manifest of what its build read — None if unknowable)."""
    from sqp_robust.compiled.build_record import recording

    with recording(resolved) as record:
        model = _build(resolved, label)
    manifest = record.manifest()
    return compile_model(model, label), (None if manifest["unknowable"] else manifest)


def _cached_compile(resolved: Path, label: str):
    """(compiled model, manifest) from the on-disk cache, or generated (and stored there)."""
    from sqp_robust.codegen import generate_source
    from sqp_robust.compiled import codecache
    from sqp_robust.compiled.build_record import recording

    try:
        key = codecache.model_file_key(resolved)
    except OSError as exc:
        raise ModelFileError(f"{label}: cannot read it: {exc.strerror or exc}") from None
    except codecache.DataFilesError as exc:
        raise ModelFileError(f"{label}: {exc}") from None
    cache = codecache.CodeCache(label)
    hit = cache.lookup(key)
    if hit is not None:
        source, manifest = hit
        try:
            return _compiled_from_source(source, key, cache), manifest
        except Exception:  # noqa: BLE001 - a stale or damaged entry: regenerate it
            cache.forget(key)
    with recording(resolved) as record:
        model = _build(resolved, label)
    manifest = record.manifest()
    try:
        source = generate_source(model)
    except Exception as exc:  # noqa: BLE001 - reported in one line
        raise ModelFileError(f"{label}: code generation for model {model.name} failed: "
                             f"{_describe(exc)}") from None
    if manifest["unknowable"]:
        cache.warn(f"{label}: the code cache is not used for this model: its build "
                   f"{'; '.join(manifest['unknowable'])}, so a cached copy could be stale "
                   "(the code is generated in every run)")
        manifest = None
    else:
        cache.store(key, source, manifest)
    try:
        compiled = _compiled_from_source(source, key, cache)
    except Exception as exc:  # noqa: BLE001 - a codegen bug, but say which model
        cache.forget(key)
        raise ModelFileError(f"{label}: the generated code of model {model.name} does not "
                             f"load: {_describe(exc)}") from None
    return compiled, manifest


def _compiled_from_source(source: str, key: str, cache) -> CompiledModel:
    """The model of the generated ``source``, its module executed from its file in the code
    cache (:mod:`sqp_robust.compiled.modulefile`: the compiled kernels can then be cached by
    numba and are used); built in memory — the NumPy reference — when the cache is off or
    skipped, or the module file cannot be used (said once, when numba is installed)."""
    from sqp_robust.compiled.modulefile import ModuleFileUnavailable, module_from_file

    if not cache.skipped:
        try:
            return CompiledModel(module_from_file(source, cache.directory))
        except ModuleFileUnavailable as exc:
            if _numba_installed():
                cache.warn(f"{cache.label}: the compiled kernels are not used for this model "
                           f"({exc}); it runs on the NumPy reference")
    module = module_from_source(source, f"sqp_robust_generated_user_{key[:12]}",
                                "<generated code of a model file>")
    return CompiledModel(module)


def _numba_installed() -> bool:
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):       # a None in sys.modules: blocked
        return False


def generated_source_of_file(path) -> tuple[HybridModel, str]:
    """(model, generated NumPy source) of a model file, for ``sqp-robust codegen``."""
    from sqp_robust.codegen import generate_source

    resolved, label = _check_path(path)
    model = _build(resolved, label)
    try:
        source = generate_source(model)
    except Exception as exc:  # noqa: BLE001
        raise ModelFileError(f"{label}: code generation for model {model.name} failed: "
                             f"{_describe(exc)}") from None
    # the header names the built-in source and command; say where this one comes from
    source = source.replace(
        f"Source: models/{model.name}.py (sqp_robust.models.{model.name}).\n"
        f"Regenerate with: sqp-robust codegen {model.name}\n",
        f"Source: the model file {resolved.name} (executed Python).\n"
        f"Regenerate with: sqp-robust codegen --model-file {resolved.name}\n", 1)
    return model, source
