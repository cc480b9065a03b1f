"""``sqp-robust``: parse the arguments, run one command, report every outcome as one line.

Commands (one module each): ``list`` (:mod:`.listing`), ``codegen``, ``solve``,
``montecarlo``, ``sensitivity``, ``plot``, ``sweep``, ``verify``, ``mpc``.  Logs and progress go to stderr only,
JSON to stdout or ``--out`` (:mod:`.output`: written atomically, checked before any work).
The exit codes are :mod:`sqp_robust.cli.errors`'s table (docs/hardening.md).
"""

from __future__ import annotations

import signal
import sys
import warnings

from sqp_robust.cli.errors import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_INTERNAL,
    EXIT_NOT_CONVERGED,
    CLIError,
    NumericalFailure,
    Terminated,
    log,
    one_line,
)
from sqp_robust.cli.output import check_stdout, not_written, silence_stdout, standard_streams
from sqp_robust.cli.parser import build_parser
from sqp_robust.cli.signals import Interrupts, interrupted, signals
from sqp_robust.common.io import (
    JSONInputError,
)


def parse_arguments(argv):
    """The parsed arguments, or the exit code of --help or an argument error (printed)."""
    try:
        return build_parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT


def run_command(args, interrupts: Interrupts) -> int:
    """The command, with every outcome as one line and its exit code (docs/hardening.md)."""
    from sqp_robust.common.parallel import BackendError
    from sqp_robust.compiled.usermodel import ModelFileError
    from sqp_robust.models import UnknownModelError
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.simulation.trajectory import SimulationError
    from sqp_robust.solver.sanity import ModelSanityError

    bad_input = (CLIError, ProblemError, UnknownModelError, ModelFileError, JSONInputError,
                 ModelSanityError)
    numerical = (NumericalFailure, SimulationError)
    prefix = f"sqp-robust {args.command}"
    args.interrupts = interrupts        # for the sections no signal may split
    try:
        check_stdout(args)
        code = args.func(args)
        interrupts.armed = False
        return code
    except bad_input as exc:
        interrupts.armed = False
        if args.debug:
            raise
        log(f"{prefix}: error: {one_line(exc)}")
        return EXIT_BAD_INPUT
    except BackendError as exc:     # a cluster that cannot be used, went away, loses work
        interrupts.armed = False
        if args.debug:
            raise
        log(f"{prefix}: error: {one_line(exc)}; {not_written(args)}")
        return EXIT_BAD_INPUT
    except numerical as exc:        # the problem as given fails numerically
        interrupts.armed = False
        if args.debug:
            raise
        log(f"{prefix}: numerical failure: {one_line(exc)}; {not_written(args)}")
        return EXIT_NOT_CONVERGED
    except KeyboardInterrupt as exc:
        interrupts.armed = False
        if args.debug:
            raise
        return interrupted(args, exc)
    except BrokenPipeError:         # stdout closed early (e.g. piped into head)
        interrupts.armed = False
        silence_stdout()
        return EXIT_BROKEN_PIPE
    except MemoryError:
        interrupts.armed = False
        if args.debug:
            raise
        log(f"{prefix}: error: out of memory; {not_written(args)} (use fewer samples, "
            "intervals or substeps)")
        return EXIT_INTERNAL
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        interrupts.armed = False
        if args.debug:
            raise
        log(f"{prefix}: internal error: {type(exc).__name__}: {one_line(exc)}; "
            f"{not_written(args)}; this is a bug, please report it (rerun with --debug "
            "for the traceback)")
        return EXIT_INTERNAL


def one_line_warning(command: str):
    """``warnings.showwarning`` for the command: a warning is one line on stderr,
    ``sqp-robust CMD: warning: …`` (``--debug`` keeps Python's two-line form)."""
    def show(message, category, filename, lineno, file=None, line=None):
        log(f"sqp-robust {command}: warning: {one_line(message)}")
    return show


def main(argv=None) -> int:
    """The ``sqp-robust`` command.  The signal handler is installed first thing, so that a
    SIGTERM even during start-up is one line (exit 143)."""
    with signals() as interrupts:
        args, code = start_and_run(argv, interrupts)
    if interrupts.late is not None:     # a signal after the work: said so, truthfully
        return interrupted(args, Terminated() if interrupts.late == signal.SIGTERM
                           else KeyboardInterrupt())
    return code


def start_and_run(argv, interrupts: Interrupts):
    """(args, exit code); a signal during start-up or while reporting is one line too."""
    args = None
    try:
        standard_streams()
        args = parse_arguments(argv)
        if isinstance(args, int):
            interrupts.armed = False
            return None, args
        with warnings.catch_warnings():
            if not args.debug:          # numerical trouble is reported by status, not warnings
                warnings.simplefilter("ignore", RuntimeWarning)
                warnings.showwarning = one_line_warning(args.command)
            return args, run_command(args, interrupts)
    except KeyboardInterrupt as exc:    # during start-up, or while reporting the outcome
        interrupts.armed = False
        if args is not None and args.debug:
            raise
        return args, interrupted(args, exc)


if __name__ == "__main__":
    sys.exit(main())
