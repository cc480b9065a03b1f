"""The one ``progress`` convention of the library's long calls (``monte_carlo``, ``verify``,
``mpc``, ``sweep``): ``False`` (or None) — silent; ``True`` — lines on stderr; a callable —
called with each progress line (a ``str`` without its newline), for a GUI, a logger or a
notebook.  The command line passes ``True`` unless ``-q``."""

from __future__ import annotations

import sys
from typing import Callable, Optional, Union

ProgressArg = Union[bool, None, Callable[[str], None]]


class LineSink:
    """A write-only text stream that hands each completed line to ``emit`` (what a callable
    ``progress`` receives); never a TTY, so progress bars print whole lines."""

    def __init__(self, emit: Callable[[str], None]):
        self.emit, self.pending = emit, ""

    def write(self, text: str) -> int:
        self.pending += text.replace("\r", "\n")
        *lines, self.pending = self.pending.split("\n")
        for line in lines:
            if line:
                self.emit(line)
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def progress_stream(progress: ProgressArg):
    """The stream progress lines go to (sys.stderr, a :class:`LineSink`), or None: silent."""
    if progress is None or progress is False:
        return None
    if progress is True:
        return sys.stderr
    if callable(progress):
        return LineSink(progress)
    raise TypeError(f"progress must be True, False or a callable taking a line of text, "
                    f"got {type(progress).__name__}")


def progress_lines(progress: ProgressArg) -> Optional[Callable[[str], None]]:
    """A ``line -> None`` function for ``progress`` (None: silent)."""
    stream = progress_stream(progress)
    if stream is None:
        return None
    if isinstance(stream, LineSink):
        return stream.emit
    return lambda line: print(line, file=stream, flush=True)


def per_item_callback(progress, name: str, replacement: str):
    """The 0.3-development form ``progress(item, …)`` (a callable of two positional
    arguments) of a per-item callback, now ``replacement``: returned, with a warning;
    otherwise None (``progress`` is the text convention)."""
    import inspect
    import warnings

    if not callable(progress) or isinstance(progress, bool):
        return None
    try:
        params = [p for p in inspect.signature(progress).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return None
    if len(params) < 2:
        return None
    warnings.warn(f"{name}(progress=f(item, …)) is deprecated; progress takes a line of text "
                  f"(or True/False), the per-item callback is {replacement}=",
                  DeprecationWarning, stacklevel=3)
    return progress
