"""Exit codes and the errors the command reports as one line.

:data:`EXIT_CODES` is the table every command follows (docs/exit-codes.md is rendered from it
and checked against it by tests/interface/test_exit_codes.py); :data:`ERROR_CLASSES` says which code
each class of error gets.  In short: 0 success; 1 no converged answer (a solve that did not
converge, a numerical failure); 2 bad input or the environment; 3 a bug; 130 / 143
interrupted / terminated; 141 stdout closed early.
"""

from __future__ import annotations

import sys

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_BROKEN_PIPE = 130, 143, 141

# (code, name, meaning): the source of docs/exit-codes.md
EXIT_CODES = (
    (EXIT_OK, "success", "the command did what was asked; its output is in place"),
    (EXIT_NOT_CONVERGED, "no converged answer",
     "the work ran but gave no converged answer: a solve that ended `max_iterations`, "
     "`infeasible` or `failed`, a sweep with such a plan, a numerical failure (a non-finite "
     "state, a singular system) of the problem as given, `codegen --check` of stale code. "
     "An output that records the outcome (a solve result, a sweep table) is written with its "
     "status; one that cannot (a sensitivity or Monte Carlo report) is not. One line on "
     "stderr says which"),
    (EXIT_BAD_INPUT, "bad input or environment",
     "an input file, an option value, a model name or an output path that cannot be used, or "
     "the environment: permissions, a name too long, a full disk, stdout closed, a Dask "
     "scheduler that is malformed, unreachable, not a scheduler or lost mid-run. One line "
     "on stderr naming what is wrong, no traceback (`--debug` shows it); no output written"),
    (EXIT_INTERNAL, "internal error",
     "a bug: one line naming the exception (`--debug` shows the traceback); no output "
     "written"),
    (EXIT_INTERRUPTED, "interrupted",
     "Ctrl-C (SIGINT): one line saying what was not written (or that it had already been "
     "written); existing outputs untouched"),
    (EXIT_BROKEN_PIPE, "broken pipe", "stdout closed early (e.g. piped into `head`), silently"),
    (EXIT_TERMINATED, "terminated",
     "SIGTERM, from the very start of the process: the same as Ctrl-C"),
)

# (class of error, exit code, examples): what tests/interface/test_exit_codes.py runs every command
# through
ERROR_CLASSES = (
    ("bad input file", EXIT_BAD_INPUT,
     "PROBLEM, RESULT, `--init`, `--montecarlo` or `--model-file` missing, not JSON / "
     "Python, or holding an invalid value"),
    ("bad option value", EXIT_BAD_INPUT,
     "`--samples 0`, `--certify 1e-300`, `--scheduler localhost`, `--set` of one key twice"),
    ("unknown model", EXIT_BAD_INPUT, "a problem naming a model that is not built in"),
    ("output path problem", EXIT_BAD_INPUT,
     "`--out` that is an input, read-only, a directory, a name over 255 bytes, in the "
     "installed package"),
    ("numerical failure", EXIT_NOT_CONVERGED,
     "a zero nominal mass: non-finite states on the initial plan"),
    ("interrupted", EXIT_INTERRUPTED, "Ctrl-C during the work (SIGTERM: 143)"),
    ("internal error", EXIT_INTERNAL, "an unexpected exception inside the tool"),
)


class CLIError(Exception):
    """Bad input: printed as one line, exit 2."""


class NumericalFailure(Exception):
    """The problem as given fails numerically (no answer to write): one line, exit 1."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (exit 143)."""


def one_line(text) -> str:
    return " ".join(str(text).split("\n")).strip()


def log(text: str) -> None:
    """A log line: stderr only (never stdout, which may hold the JSON)."""
    print(text, file=sys.stderr)
