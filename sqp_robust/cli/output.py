"""Where a command's output goes: stdout or ``--out`` (atomic: a temporary file renamed into
place), checked before any work; what an interrupted command did not write."""

from __future__ import annotations

import errno
import io
import os
import sys
from pathlib import Path

from sqp_robust.cli.errors import CLIError, one_line
from sqp_robust.common.io import (
    OutputPathError,
    check_output_directory,
    check_output_path,
    dumps_json,
    write_bytes_atomic,
)

# what each command writes (for the message when it is interrupted)
PRODUCT = {"solve": "the result", "montecarlo": "the Monte Carlo report",
           "verify": "the verify report",
            "sensitivity": "the sensitivity report", "plot": "the figure",
            "codegen": "the generated code", "sweep": "the sweep table and figure"}


def silence_stdout() -> None:
    """After a failed write to stdout: point fd 1 at /dev/null so that the interpreter's final
    flush does not print a second error."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def write_stdout(text: str) -> None:
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else one_line(exc)
        silence_stdout()
        raise CLIError(f"cannot write to stdout: {reason}") from None


def write_file(args, path: str, data: bytes, option: str) -> None:
    """Write an output atomically (io.write_bytes_atomic); record the new file's identity
    first, so that an interrupt around the rename is reported truthfully."""
    def staged(identity):
        args.staged = identity

    try:
        write_bytes_atomic(path, data, getattr(args, "follow_symlinks", False), staged)
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None
    except OSError as exc:
        raise CLIError(f"{option}: cannot write {path}: {exc.strerror or exc}") from None
    args.written = True


def write_files(args, files, option: str) -> None:
    """Write a group of outputs together or not at all (common.file_group), the renames
    in a section no signal splits; ``args.written`` is set inside it, so that a signal that
    waited for the end is reported truthfully."""
    from contextlib import contextmanager, nullcontext

    from sqp_robust.common.file_group import write_files_together

    interrupts = getattr(args, "interrupts", None)        # cli.signals.Interrupts

    @contextmanager
    def critical():
        with nullcontext() if interrupts is None else interrupts.deferred():
            yield
            args.written = True

    try:
        write_files_together(files, getattr(args, "follow_symlinks", False), critical)
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None
    except OSError as exc:
        names = " and ".join(path for path, _ in files)
        raise CLIError(f"{option}: cannot write {names}: {exc.strerror or exc}; none of them "
                       "was replaced") from None


def model_inputs(args) -> list:
    """The ``--model-file`` and the data files its ``DATA_FILES`` names (its URDF, say): an
    output is none of them."""
    path = getattr(args, "model_file", None)
    if not path:
        return []
    from sqp_robust.compiled.codecache import data_file_paths

    return [("--model-file", path)] + [
        (f"--model-file's DATA_FILES entry {name.name}", name) for name in data_file_paths(path)]


def check_out_directory(args, out: str, names, inputs=(), option: str = "--out") -> None:
    """Before any work (and again before writing): a directory for the outputs ``names``
    (io.check_output_directory), none of them an input (the ``--model-file`` included)."""
    inputs = list(inputs) + model_inputs(args)
    try:
        check_output_directory(out, names, inputs, getattr(args, "follow_symlinks", False))
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None


def stdout_is_terminal() -> bool:
    """Whether stdout is a terminal (where a JSON document of thousands of lines helps nobody)."""
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError, OSError):
        return False


def emit(args, obj, out: str | None, summary=None) -> None:
    """The JSON output: to ``--out`` (``-``: stdout; none: stdout, unless stdout is a terminal
    and the command gives a ``summary`` — a callable returning lines of text — which is
    printed instead, with how to get the JSON)."""
    text = dumps_json(obj)
    if out and out != "-":
        write_file(args, out, text.encode("utf-8"), "--out")
    elif out is None and summary is not None and stdout_is_terminal():
        lines = list(summary())
        lines.append(f"({PRODUCT.get(args.command, 'the output')}, {text.count(chr(10))} "
                     "lines of JSON, is not printed on a terminal: --out FILE writes it, "
                     f"--out - prints it here, a pipe gets it: sqp-robust {args.command} … | "
                     "python -m json.tool)")
        write_stdout("".join(f"{line}\n" for line in lines))
    else:
        write_stdout(text)
    args.written = True


def check_out(args, out: str, option: str = "--out", inputs=()) -> None:
    """Before any work: the output may be written (io.check_output_path): a regular file or a
    new name, not a link (without --follow-symlinks), not in the package, none of the inputs
    (the ``--model-file`` included)."""
    if option == "--out" and out == "-":
        return
    inputs = list(inputs) + model_inputs(args)
    try:
        check_output_path(out, inputs, getattr(args, "follow_symlinks", False))
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None


def output_of(args):
    """The output file of the command (None: stdout or nothing)."""
    out = getattr(args, "out", None) or getattr(args, "output", None)
    if args.command == "codegen" and not out and getattr(args, "model_file", None):
        stem = Path(args.model_file)
        out = str(stem.with_name(f"{stem.stem}_generated.py"))
    return None if out == "-" else out


def written(args, out) -> bool:
    """Whether the output is in place: the command said so, or the file at ``out`` is the one
    this run staged (an interrupt can land between the rename and the next statement)."""
    if getattr(args, "written", False):
        return True
    staged = getattr(args, "staged", None)
    if staged is None or not out:
        return False
    try:
        st = os.stat(out)
    except (OSError, ValueError):
        return False
    return (st.st_dev, st.st_ino) == staged


def not_written(args) -> str:
    """What an interrupted command did not write (and that existing files are untouched)."""
    if args is None:
        return "nothing was written (it was still starting)"
    if args.command == "codegen" and not getattr(args, "model_file", None):
        pending = getattr(args, "pending", None)
        if pending:
            return f"not regenerated: {', '.join(pending)} (files already written are complete)"
        return "no generated file was left half-written"
    what = PRODUCT.get(args.command, "the output")
    out = output_of(args)
    if written(args, out):
        return f"{what} had already been written to {out or 'stdout'}"
    if args.command == "list":
        return "nothing to write"
    was = "were" if args.command == "sweep" else "was"
    if not out:
        return f"{what} {was} not written (stdout)"
    existing = "its existing files are unchanged" if args.command == "sweep" else \
        "the existing file is unchanged"
    try:
        state = existing if os.path.lexists(out) else "it was not created"
    except (OSError, ValueError):
        state = "any existing file is unchanged"
    return f"{what} {was} not written to {out} ({state})"


class ClosedStream(io.TextIOBase):
    """Stands for a standard stream that was closed when the process started."""

    def write(self, text):
        raise OSError(errno.EBADF, "it was closed when sqp-robust started (use --out FILE)")


def standard_streams() -> None:
    """Closed standard streams (``2>&-``) are reopened on /dev/null, so that no file this run
    opens becomes fd 1 or 2 and a log line can never land in stdout or an output; writing to a
    closed stdout is an error (exit 2); a stream that cannot encode a character (an ASCII
    locale, PYTHONIOENCODING=ascii) escapes it instead of failing."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                null = os.open(os.devnull, os.O_RDWR)
            except OSError:
                continue
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w", encoding="utf-8")
    if sys.stdout is None:
        sys.stdout = ClosedStream()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
            pass


def check_stdout(args) -> None:
    """Before any work: an output option is not empty (``--out ""`` is no file: it would
    have meant stdout); a command whose output goes to stdout needs an open stdout."""
    for attr, option in (("out", "--out"), ("output", "-o")):
        if getattr(args, attr, None) == "":
            stdout = " (or - for stdout)" if attr == "out" and args.command not in (
                "sweep", "plot") else ""
            raise CLIError(f"{option}: is an empty name; give a file name{stdout}")
    to_stdout = args.command in ("list", "solve", "montecarlo", "verify", "sensitivity") or \
        (args.command == "codegen" and getattr(args, "out", None) == "-")
    if to_stdout and not output_of(args) and isinstance(sys.stdout, ClosedStream):
        raise CLIError("stdout was closed when sqp-robust started; nothing to write "
                       f"{PRODUCT.get(args.command, 'the list')} to (use --out FILE)")
