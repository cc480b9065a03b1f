"""``sqp-robust mpc PROBLEM``: model-predictive control on the true hybrid system.

    sqp-robust mpc PROBLEM [--samples N] [--period T] [--rti] [--seed S] [--formulation F]
        [--scale K] [--model-file PATH] [--out FILE] [--quiet]

Solves the initial plan at the nominal parameters, then runs the closed loop of
:func:`sqp_robust.control.mpc` for N parameter samples of the uncertainty set (× K): the plant
is the accurate replay at each sample's parameters, the controller re-solves every T seconds
(``--rti``: one SQP iteration per period).  The result JSON (``schema_version``, per sample the
executed trajectory and failure, per period the re-solve's time, iterations and status) goes to
stdout or ``--out`` (atomically), one line per sample and a summary line on stderr.  Exit 0
when the closed loop ran (failing samples are an answer); 1 when the initial plan is not
solved (nothing written); 2 with one line for bad input (docs/exit-codes.md).
"""

from __future__ import annotations

from dataclasses import replace

from sqp_robust.cli.errors import EXIT_OK, CLIError, NumericalFailure, log, one_line
from sqp_robust.cli.inputs import user_model
from sqp_robust.cli.output import check_out, emit


def add_mpc_arguments(p) -> None:
    """``mpc``'s own options (the output and model-file options are added by the parser)."""
    p.add_argument("problem", metavar="PROBLEM",
                   help="a problem JSON file or a built-in problem's name (sqp-robust list)")
    p.add_argument("--samples", type=int, default=20,
                   help="parameter samples, each its own closed loop (default 20)")
    p.add_argument("--period", type=float, default=0.02,
                   help="re-solve period T in seconds (default 0.02)")
    p.add_argument("--rti", action="store_true",
                   help="real-time iteration: one linearisation, one QP and its full step "
                        "per period (a step whose violation explodes falls back to the line "
                        "search, said in the period's record)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    p.add_argument("--formulation", choices=["nominal", "robust", "zero_order"],
                   default="robust", help="the controller's formulation (default robust)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="multiply Δp_max by this: the samples' set and the tube (default 1)")
    p.add_argument("--out", metavar="FILE", help="the result JSON (default or -: stdout)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no per-sample lines (the summary and errors remain)")


def cmd_mpc(args) -> int:
    """Argument checks → initial plan → closed loop → the result and its line."""
    import math

    from sqp_robust.control.closed_loop import initial_plan, mpc
    from sqp_robust.problem.loading import load_problem

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if not (math.isfinite(args.period) and args.period > 0):
        raise CLIError(f"--period must be a positive number of seconds, got {args.period}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if not (math.isfinite(args.scale) and args.scale >= 0):
        raise CLIError(f"--scale must be a non-negative number, got {args.scale}")
    if args.out:
        check_out(args, args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    if problem.feedback is not None:
        raise CLIError("PROBLEM: feedback: mpc re-plans open-loop plans; remove the feedback law")
    problem = replace(problem, delta_max=problem.delta_max * args.scale)
    initial = initial_plan(problem, args.formulation)
    if not initial.success:
        raise NumericalFailure(f"{problem.name} [{args.formulation}]: the initial plan is "
                               f"{initial.status} ({one_line(initial.message)}); no closed loop")

    def progress(b, run):
        if not args.quiet:
            outcome = run.failure[0] if run.failed else "ok"
            log(f"sample {b + 1}/{args.samples}: {outcome}, {len(run.periods)} re-solves"
                + (f", {run.kept} kept the previous plan" if run.kept else ""))

    result = mpc(problem, samples=args.samples, period=args.period, rti=args.rti,
                 seed=args.seed, initial=initial, progress=False if args.quiet else log,
                 on_sample=progress)
    emit(args, result.to_json(), args.out)
    s = result.summary()
    lo, hi = s["failure_probability"]["ci95"]
    timing = s["timing"]
    rate = "" if not timing else (f"; re-solve median {1e3 * timing['median_s']:.1f} ms, p99 "
                                  f"{1e3 * timing['p99_s']:.1f} ms, {timing['kept']} kept")
    log(f"{problem.name} [{args.formulation}{', RTI' if args.rti else ''}, T={args.period:g} s]"
        f": {s['failures']}/{s['samples']} failed, 95 % CI {100 * lo:.1f}–{100 * hi:.1f} %"
        + rate)
    return EXIT_OK
