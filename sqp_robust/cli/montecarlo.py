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
    if getattr(args, "engine", "accurate") == "mujoco":
        return _mujoco_montecarlo(args)
    for option in ("mujoco_timestep", "mujoco_contact", "mujoco_check_every"):
        if getattr(args, option, None) is not None:
            raise CLIError(f"--{option.replace('_', '-')} applies to --engine mujoco only")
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


MUJOCO_MAX_TIMESTEP = 1e-4     # s: half the contact's time constant (2e-4 s)


def _mujoco_options(args) -> tuple:
    """(contact, time step, check period) of ``--engine mujoco``, checked (one line each)."""
    from sqp_robust.analysis.mujoco_montecarlo import (
        DEFAULT_CHECK_EVERY,
        DEFAULT_TIMESTEP,
    )

    if args.integrator != "accurate" or any(getattr(args, o) is not None for o in
                                            ("rtol", "atol", "tolerance")):
        raise CLIError("--integrator, --rtol, --atol and --tolerance apply to the accurate "
                       "engine, not --engine mujoco (its step: --mujoco-timestep)")
    if args.workers != 1 or args.scheduler:
        raise CLIError("--engine mujoco runs in this process (no --workers or --scheduler)")
    step = DEFAULT_TIMESTEP if args.mujoco_timestep is None else args.mujoco_timestep
    if not (math.isfinite(step) and 0.0 < step <= MUJOCO_MAX_TIMESTEP):
        raise CLIError(f"--mujoco-timestep must lie in (0, {MUJOCO_MAX_TIMESTEP:g}] s (half "
                       f"the contact's time constant), got {step:g}")
    every = DEFAULT_CHECK_EVERY if args.mujoco_check_every is None else args.mujoco_check_every
    if every < 1:
        raise CLIError(f"--mujoco-check-every must be at least 1, got {every}")
    return args.mujoco_contact or "coulomb", step, every


def _mujoco_montecarlo(args) -> int:
    """``--engine mujoco``: the samples replayed in MuJoCo (docs/montecarlo.md)."""
    import sys

    contact, step, every = _mujoco_options(args)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        raise CLIError("--engine mujoco needs the mujoco package: pip install "
                       "'sqp-robust[validate]'") from None
    from sqp_robust.analysis.mujoco_montecarlo import mjcf_support, mujoco_monte_carlo

    result, _ = solved_result(args, "montecarlo")
    problem = result.problem
    why = mjcf_support(problem.compiled_model(), args.model_file or result.model_file)
    if why is not None:
        raise CLIError(f"--engine mujoco: {why}")
    samples = certify_samples(args.certify) if args.certify is not None else args.samples
    try:
        report = mujoco_monte_carlo(problem, result, samples=samples, sampling=args.sampling,
                                    seed=args.seed, contact=contact, timestep=step,
                                    check_every=every, certify=args.certify,
                                    progress=None if args.quiet else sys.stderr)
    except ValueError as exc:       # sampling (grid size), a closed-loop plan
        raise CLIError(f"--engine mujoco: {one_line(exc)}") from None
    lo, hi = report["failure_probability"]["ci95"]
    emit(args, report.to_json(), args.out, lambda: [])
    log(f"{problem.name} in MuJoCo ({contact} impacts): {report.failure_text()}; "
        f"{100 * report.failure_rate:.1f} %, 95 % CI {100 * lo:.2f}–{100 * hi:.2f} %")
    return EXIT_OK
