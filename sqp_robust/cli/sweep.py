"""``sqp-robust sweep``: plans solved and replayed over uncertainty scales and problem fields.

Its two outputs, ``sweep.json`` and ``sweep.png`` in ``--out DIR``, change together or not at
all (:mod:`sqp_robust.common.file_group`).  Exit 1 if a plan did not converge (the table is
written, each plan with its status), as ``solve`` does.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from sqp_robust.cli.errors import EXIT_NOT_CONVERGED, EXIT_OK, CLIError, one_line
from sqp_robust.cli.inputs import backend, check_backend, user_model
from sqp_robust.cli.output import check_out_directory, write_files

SWEEP_FILES = ("sweep.json", "sweep.png")


def sweep_out(args) -> Path:
    """The sweep's output directory, checked: an existing directory whose two files may be
    replaced (neither an input), or a new name in a writable directory."""
    check_out_directory(args, args.out, SWEEP_FILES, (("PROBLEM", args.problem),))
    return Path(args.out)


def make_out_directory(args, out: Path) -> bool:
    """The directory checked again after the work, created if missing (True if created)."""
    sweep_out(args)
    if out.is_dir():
        return False
    try:
        out.mkdir()
    except OSError as exc:
        raise CLIError(f"--out: cannot create the directory {out}: "
                       f"{exc.strerror or exc}") from None
    return True


def plan_text(name: str, plan: dict) -> str:
    """One plan of a point for the progress line; a plan that did not converge says so."""
    if plan.get("status") == "error":
        return f"{name} FAILED ({one_line(plan.get('message', ''))[:100]})"
    text = f"{name} cost {plan.get('cost', float('nan')):.4g} failed {plan.get('failed', '-')}"
    return text if plan.get("status") == "solved" else \
        f"{text} (NOT CONVERGED: {plan.get('status')})"


def not_converged(table: dict) -> int:
    return sum(1 for point in table["points"] for f in table["formulations"]
               if point[f].get("status") != "solved")


def parse_numbers(text: str, option: str) -> tuple[float, ...]:
    """``0.5,1,2`` → (0.5, 1.0, 2.0): finite numbers only (``SweepError`` naming ``option``)."""
    from sqp_robust.analysis.sweep import SweepError

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise SweepError(f"{option}: {text!r} is not a comma-separated list of numbers") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise SweepError(f"{option}: values must be finite numbers, got {text!r}")
    twice = next((v for i, v in enumerate(values) if v in values[:i]), None)
    if twice is not None:
        raise SweepError(f"{option}: {twice:g} is given twice (the point would be solved "
                         "twice); give each value once")
    return values


def parse_setting(text: str) -> tuple[str, tuple[float, ...]]:
    """``KEY=V1,V2`` → (KEY, values); KEY is a path like ``x0[1]`` or ``solver.max_iterations``."""
    from sqp_robust.analysis.sweep import SweepError, field_path

    key, sep, values = text.partition("=")
    if not sep or not key.strip():
        raise SweepError(f"--set: expected KEY=V1,V2,… (e.g. x0[1]=0.2,0.25), got {text!r}")
    key = key.strip()
    field_path(key)
    return key, parse_numbers(values, f"--set {key}")


def cmd_sweep(args) -> int:
    import time

    from sqp_robust import plotting
    from sqp_robust.analysis.model_ref import ModelRef
    from sqp_robust.analysis.sweep import (
        SweepError,
        run_sweep,
        sweep_table,
        sweep_tasks,
    )
    from sqp_robust.common.io import dumps_json
    from sqp_robust.problem.description import FORMULATIONS
    from sqp_robust.problem.loading import load_problem

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    out = sweep_out(args)
    check_backend(args)
    unknown = [f for f in args.formulations.split(",") if f not in FORMULATIONS]
    if unknown:
        raise CLIError(f"--formulations: unknown {', '.join(map(repr, unknown))}; expected "
                       f"some of {', '.join(FORMULATIONS)}")
    model, origin = user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    try:
        scales = parse_numbers(args.scale, "--scale")
        settings = [parse_setting(text) for text in (args.set or [])]
        formulations = parse_formulations(args.formulations)
        tasks = sweep_tasks(problem.to_json(), scales, settings, args.samples, args.sampling,
                            args.seed, None if model is None else ModelRef.of(model),
                            formulations)
    except SweepError as exc:
        raise CLIError(one_line(exc)) from None

    def progress(row, total):
        print(f"sweep: point {row['index'] + 1}/{total} (scale {row['scale']:g}"
              f"{''.join(f', {k}={v:g}' for k, v in row['set'].items())}): "
              f"{'; '.join(plan_text(f, row[f]) for f in formulations)}", file=sys.stderr)

    start = time.perf_counter()
    with backend(args, len(tasks)) as workers:
        print(f"sweep: {problem.name}, {len(tasks)} points × {args.formulations}, "
              f"{args.samples} samples each", file=sys.stderr)
        rows = run_sweep(tasks, workers, on_row=None if args.quiet else progress)
    table = sweep_table(problem.name, tasks, rows, time.perf_counter() - start)
    files = [(str(out / SWEEP_FILES[0]), dumps_json(table).encode("utf-8")),
             (str(out / SWEEP_FILES[1]), plotting.sweep_figure(table))]
    created = make_out_directory(args, out)
    try:
        write_files(args, files, "--out")
    except BaseException:
        if created:                 # leave no empty directory behind
            try:
                out.rmdir()
            except OSError:
                pass
        raise
    failed = not_converged(table)
    plans = len(table["points"]) * len(formulations)
    print(f"sweep: wrote {files[0][0]} and {files[1][0]} ({table['time_s']:.1f} s)"
          + (f"; {failed} of {plans} plans did not converge (see their status)" if failed
             else ""), file=sys.stderr)
    return EXIT_NOT_CONVERGED if failed else EXIT_OK


def parse_formulations(text: str) -> tuple[str, ...]:
    from sqp_robust.analysis.sweep import SweepError

    names = tuple(text.split(","))
    twice = next((f for i, f in enumerate(names) if f in names[:i]), None)
    if twice is not None:
        raise SweepError(f"--formulations: {twice} is given twice; give each once")
    return names
