"""``sqp-robust sweep``: plans solved and replayed over uncertainty scales and problem fields."""

from __future__ import annotations

import sys
from pathlib import Path

from sqp_robust.cli.errors import EXIT_OK, CLIError, one_line
from sqp_robust.cli.inputs import backend, user_model
from sqp_robust.cli.output import check_out, emit, write_file


def sweep_out(args, out: str) -> Path:
    """The sweep's output directory: created if missing (its parent must exist); the two
    files it will hold are checked like any output."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise CLIError(f"--out: {out} exists and is not a directory")
    for target in ((path / "sweep.json", path / "sweep.png") if path.is_dir() else (path,)):
        check_out(args, str(target))
    return path


def cmd_sweep(args) -> int:
    import time

    from sqp_robust import plotting
    from sqp_robust.analysis.model_ref import ModelRef
    from sqp_robust.analysis.sweep import (
        SweepError,
        parse_numbers,
        parse_setting,
        run_sweep,
        sweep_table,
        sweep_tasks,
    )
    from sqp_robust.problem.description import SOLVE_MODES
    from sqp_robust.problem.loading import load_problem

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    out = sweep_out(args, args.out)
    unknown = [f for f in args.formulations.split(",") if f not in SOLVE_MODES]
    if unknown:
        raise CLIError(f"--formulations: unknown {', '.join(map(repr, unknown))}; expected "
                       f"some of {', '.join(SOLVE_MODES)}")
    model, origin = user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    try:
        scales = parse_numbers(args.scale, "--scale")
        settings = [parse_setting(text) for text in (args.set or [])]
        tasks = sweep_tasks(problem.to_json(), scales, settings, args.samples, args.sampling,
                            args.seed, None if model is None else ModelRef.of(model),
                            tuple(args.formulations.split(",")))
    except SweepError as exc:
        raise CLIError(one_line(exc)) from None
    def progress(row, total):
        parts = [f"{f} cost {row[f].get('cost', float('nan')):.4g} failed "
                 f"{row[f].get('failed', '-')}" for f in args.formulations.split(",")]
        print(f"sweep: point {row['index'] + 1}/{total} (scale {row['scale']:g}"
              f"{''.join(f', {k}={v:g}' for k, v in row['set'].items())}): "
              f"{'; '.join(parts)}", file=sys.stderr)

    start = time.perf_counter()
    with backend(args) as workers:
        print(f"sweep: {problem.name}, {len(tasks)} points × {args.formulations}, "
              f"{args.samples} samples each", file=sys.stderr)
        rows = run_sweep(tasks, workers, progress=None if args.quiet else progress)
    table = sweep_table(problem.name, tasks, rows, time.perf_counter() - start)
    out.mkdir(exist_ok=True)
    emit(args, table, str(out / "sweep.json"))
    write_file(args, str(out / "sweep.png"), plotting.sweep_figure(table), "--out")
    print(f"sweep: wrote {out / 'sweep.json'} and {out / 'sweep.png'} "
          f"({table['time_s']:.1f} s)", file=sys.stderr)
    return EXIT_OK
