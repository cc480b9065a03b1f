"""``sqp-robust verify RESULT``: the worst case of a plan over its uncertainty set.

    sqp-robust verify RESULT [--budget N] [--seed S] [--rtol R] [--atol A]
        [--workers N | --scheduler ADDRESS] [--model-file PATH] [--out FILE] [--quiet]

Reads a solve result, runs :func:`sqp_robust.analysis.verify.verify`, writes the report JSON
(:mod:`sqp_robust.analysis.verify_report`) to stdout or ``--out`` (atomically, as every
command does) and prints one summary line on stderr.  Exit 0 for both verdicts (a falsified
plan is an answer, not an error); 2 with one line for bad input; 1 when the plan fails
numerically (docs/exit-codes.md).
"""

from __future__ import annotations

from pathlib import Path

from sqp_robust.cli.errors import EXIT_OK, CLIError, NumericalFailure, log, one_line
from sqp_robust.cli.inputs import backend, check_backend, check_tolerances, solved_result
from sqp_robust.cli.output import check_out, emit

DEFAULT_BUDGET = 2000          # sqp_robust.analysis.verify.DEFAULT_BUDGET (not imported here:
                               # the parser is built before any command runs)


def add_verify_arguments(p) -> None:
    """``verify``'s own options (the shared output, backend and model-file options are added
    by the parser)."""
    p.add_argument("result", metavar="RESULT", help="a result JSON of `sqp-robust solve`")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help=f"accurate replays the search may use (default {DEFAULT_BUDGET})")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the space-filling starts (default 0)")
    p.add_argument("--rtol", type=float, help="relative tolerance of the accurate replay "
                                              "(default 1e-8)")
    p.add_argument("--atol", type=float, help="absolute tolerance (default rtol/10)")
    p.add_argument("--out", metavar="FILE", help="the report JSON (default or -: stdout)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def cmd_verify(args) -> int:
    """Argument checks → :func:`~sqp_robust.analysis.verify.verify` → the report and its
    line."""
    from sqp_robust.analysis.verify import PlanNotSimulated, check_verifiable, verify
    from sqp_robust.replays.options import IntegratorOptions

    if args.budget < 1:
        raise CLIError(f"--budget must be at least 1, got {args.budget}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    rtol = 1e-8 if args.rtol is None else args.rtol
    atol = rtol / 10 if args.atol is None else args.atol
    check_tolerances(rtol, atol)
    if args.out:
        check_out(args, args.out, inputs=(("RESULT", args.result),))
    check_backend(args)
    result, _ = solved_result(args, "verify")
    try:
        check_verifiable(result)
    except ValueError as exc:
        raise CLIError(f"RESULT: {args.result}: {exc}") from None
    with backend(args) as workers:
        try:
            report = verify(result.problem, result, budget=args.budget, workers=workers,
                            options=IntegratorOptions(rtol=rtol, atol=atol), seed=args.seed,
                            progress=not args.quiet,
                            model_file=str(Path(args.model_file).resolve())
                            if args.model_file else None)
        except PlanNotSimulated as exc:    # a numerical failure (exit 1, as every command)
            raise NumericalFailure(one_line(exc)) from None
        except ValueError as exc:          # an empty set
            raise CLIError(one_line(exc)) from None
    emit(args, report.to_json(), args.out)
    log(report.summary())
    return EXIT_OK
