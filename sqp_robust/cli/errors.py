"""Exit codes and the errors the command reports as one line (docs/hardening.md).

====  ==================================================================================
0     success
1     a solve that ended without converging (its result is still written, with its status)
2     bad input, or the environment (permissions, name too long, disk full, stdout closed):
      one line on stderr naming what is wrong, no traceback (``--debug`` shows it)
3     internal error (a bug): one line on stderr; ``--debug`` shows the traceback
130   interrupted (Ctrl-C): one line saying what was not written; existing outputs untouched
141   stdout closed early (a broken pipe, e.g. piped into ``head``)
143   terminated (SIGTERM): the same (from the start of ``main``; a signal after the output
      is in place says it had already been written)
====  ==================================================================================
"""

from __future__ import annotations

import sys

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_BROKEN_PIPE = 130, 143, 141


class CLIError(Exception):
    """Bad input: printed as one line, exit 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (exit 143)."""


def one_line(text) -> str:
    return " ".join(str(text).split("\n")).strip()


def log(text: str) -> None:
    """A log line: stderr only (never stdout, which may hold the JSON)."""
    print(text, file=sys.stderr)
