"""``sqp-robust montecarlo``: replay a result on the true hybrid system under sampled parameters."""

from __future__ import annotations

import math
from pathlib import Path

from sqp_robust.cli.errors import EXIT_OK, CLIError, log, one_line
from sqp_robust.cli.inputs import (
    backend,
    check_backend,
    check_memory,
    integrator_options,
    solved_result,
)
from sqp_robust.cli.output import check_out, emit


def certify_samples(target: float) -> int:
    """The samples of ``--certify P`` (zero failures in n show p_fail ≤ P at 95 %), or one
    line saying why P is out of reach."""
    from sqp_robust.analysis.statistics import (
        CONFIDENCE,
        MIN_CERTIFY,
        certification_samples,
    )

    if not 0.0 < target < 1.0:
        raise CLIError(f"--certify must lie in (0, 1), got {target:g}")
    if target < MIN_CERTIFY:
        needed = -math.log(1.0 - CONFIDENCE) / target
        count = f"about {needed:.2g}" if math.isfinite(needed) else "more than 1e308"
        raise CLIError(f"--certify {target:g}: showing p_fail <= {target:g} at "
                       f"{100 * CONFIDENCE:g} % confidence needs {count} samples; the smallest "
                       f"target accepted is {MIN_CERTIFY:g} "
                       f"({certification_samples(MIN_CERTIFY)} samples)")
    return certification_samples(target)


def cmd_montecarlo(args) -> int:
    from sqp_robust.analysis.chunks import CHUNK_SIZE
    from sqp_robust.analysis.montecarlo import monte_carlo

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.out:
        check_out(args, args.out, inputs=(("RESULT", args.result),))
    check_backend(args)
    result, _ = solved_result(args, "montecarlo")
    problem = result.problem
    options = integrator_options(args)
    samples = args.samples
    if args.certify is not None:
        samples = certify_samples(args.certify)
    check_memory(problem, samples, args.chunk_size or CHUNK_SIZE,
                 "" if args.certify is None else f"--certify {args.certify:g} ({samples} "
                                                 "samples)")
    chunks = math.ceil(samples / args.chunk_size) if args.chunk_size else None
    with backend(args, chunks) as workers:
        try:
            report = monte_carlo(problem, result, samples=samples, sampling=args.sampling,
                                 seed=args.seed, progress=not args.quiet,
                                 max_traces=args.traces, options=options,
                                 chunk_size=args.chunk_size, certify=args.certify,
                                 self_check=not args.no_self_check,
                                 model_file=str(Path(args.model_file).resolve())
                                 if args.model_file else None, workers=workers)
        except ValueError as exc:       # sampling (grid size), plan/problem mismatch
            raise CLIError(one_line(exc)) from None
    coverage = report.coverage
    lo, hi = report["failure_probability"]["ci95"]
    emit(args, report.to_json(), args.out, lambda: [])
    if report.certify is not None:
        c = report.certify
        log(f"{problem.name}: p_fail ≤ {c['target']:g} at 95 % confidence "
            f"{'shown' if c['shown'] else 'NOT shown'} (one-sided upper bound "
            f"{c['upper_bound']:.3g} from {c['samples']} samples)")
    interval = "95 % CI" if report.certify is None else "two-sided 95 % CI"
    log(f"{problem.name}: {report.failure_text()}; {100 * report.failure_rate:.1f} %, "
        f"{interval} {100 * lo:.2f}–{100 * hi:.2f} %; tube coverage "
        f"{'n/a' if coverage is None else f'{coverage:.3f}'}")
    return EXIT_OK
