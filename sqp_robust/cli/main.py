"""Command-line interface: ``sqp-robust list | codegen | solve | montecarlo | sensitivity | plot``.

Logs and progress go to stderr only, JSON to stdout (``--out -`` or none) or ``--out``:
written atomically (a temporary file beside it, renamed into place, so an existing file is
replaced only by a complete one), and only to a regular file or a new name that is none of
the command's inputs and no file of the package (:func:`sqp_robust.common.io.check_output_path`).
Exit codes (docs/hardening.md):

====  ==================================================================================
0     success
1     a solve that ended without converging (its result is still written, with its status)
2     bad input, or the environment (permissions, name too long, disk full, stdout closed):
      one line on stderr naming what is wrong, no traceback (``--debug`` shows it)
3     internal error (a bug): one line on stderr; ``--debug`` shows the traceback
130   interrupted (Ctrl-C): one line saying what was not written; existing outputs untouched
143   terminated (SIGTERM): the same (from the start of ``main``; a signal after the output
      is in place says it had already been written)
====  ==================================================================================
"""

from __future__ import annotations

import argparse
import errno
import io
import math
import os
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path

from sqp_robust.common.io import (
    MAX_JSON_DEPTH,
    MAX_RESULT_BYTES,
    JSONInputError,
    OutputPathError,
    check_output_path,
    dumps_json,
    json_depth,
    read_json,
    size_text,
    write_bytes_atomic,
)

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_BROKEN_PIPE = 130, 143, 141

# what each command writes (for the message when it is interrupted)
_PRODUCT = {"solve": "the result", "montecarlo": "the Monte Carlo report",
            "sensitivity": "the sensitivity report", "plot": "the figure",
            "codegen": "the generated code", "sweep": "the sweep table"}


class CLIError(Exception):
    """Bad input: printed as one line, exit 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (exit 143)."""


# ---------------------------------------------------------------------------------------
# helpers

def _one_line(text) -> str:
    return " ".join(str(text).split("\n")).strip()


def _log(text: str) -> None:
    """A log line: stderr only (never stdout, which may hold the JSON)."""
    print(text, file=sys.stderr)


def _silence_stdout() -> None:
    """After a failed write to stdout: point fd 1 at /dev/null so that the interpreter's final
    flush does not print a second error."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def _write_stdout(text: str) -> None:
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else _one_line(exc)
        _silence_stdout()
        raise CLIError(f"cannot write to stdout: {reason}") from None


def _write_file(args, path: str, data: bytes, option: str) -> None:
    """Write an output atomically (io.write_bytes_atomic); record the new file's identity
    first, so that an interrupt around the rename is reported truthfully."""
    def staged(identity):
        args.staged = identity

    try:
        write_bytes_atomic(path, data, getattr(args, "follow_symlinks", False), staged)
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None
    except OSError as exc:
        raise CLIError(f"{option}: cannot write {path}: {exc.strerror or exc}") from None
    args.written = True


def _emit(args, obj, out: str | None) -> None:
    """The JSON output: to ``--out`` (``-`` or none: stdout)."""
    text = dumps_json(obj)
    if out and out != "-":
        _write_file(args, out, text.encode("utf-8"), "--out")
    else:
        _write_stdout(text)
    args.written = True


def _check_out(args, out: str, option: str = "--out", inputs=()) -> None:
    """Before any work: the output may be written (io.check_output_path): a regular file or a
    new name, not a link (without --follow-symlinks), not in the package, none of the inputs
    (the ``--model-file`` included)."""
    if option == "--out" and out == "-":
        return
    inputs = list(inputs) + [("--model-file", getattr(args, "model_file", None))]
    try:
        check_output_path(out, inputs, getattr(args, "follow_symlinks", False))
    except OutputPathError as exc:
        raise CLIError(f"{option}: {exc}") from None


def _read_json(path: str, what: str) -> dict:
    try:
        data = read_json(path, what, MAX_RESULT_BYTES)
    except JSONInputError as exc:
        raise CLIError(f"{what}: {exc}") from None
    if not isinstance(data, dict):
        raise CLIError(f"{what}: {path} must hold a JSON object, not "
                       f"{'a list' if isinstance(data, list) else type(data).__name__}")
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise CLIError(f"{what}: {path} is nested more than {MAX_JSON_DEPTH} levels deep; the "
                       "files of sqp-robust are at most 8 deep (not one of its outputs?)")
    return data


def _parse_vector(text: str, n: int, what: str, names) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise CLIError(f"{what}: {text!r} is not a comma-separated list of numbers") from None
    if len(values) != n:
        raise CLIError(f"{what}: {len(values)} values given; expected {n} "
                       f"({', '.join(names)})")
    if not all(math.isfinite(v) for v in values):
        raise CLIError(f"{what}: values must be finite, got {text!r}")
    return values


def _user_model(args):
    """The compiled model of ``--model-file`` (None without it)."""
    path = getattr(args, "model_file", None)
    if not path:
        return None, "the given model"
    from sqp_robust.model.usermodel import load_model_file

    return load_model_file(path), f"--model-file {path}"


def _problem_of_result(data: dict, path: str, model, origin: str):
    """The validated problem of a solve result (its ``problem_definition``) and its plan."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.problem.schema import problem_from_dict
    from sqp_robust.results.solve_result import check_result, result_kind, upgrade_result_keys

    data = upgrade_result_keys(data)
    if "problem_definition" not in data or "modes" not in data:
        kind = result_kind(data)
        if kind != "not a solve result":
            hint = "; solve it first (sqp-robust solve PROBLEM --out RESULT)" \
                if kind == "a problem file" else ""
            raise CLIError(f"RESULT: {path} is {kind}, not a result of `sqp-robust solve`{hint}")
        raise CLIError(f"RESULT: {path} is not a result file of `sqp-robust solve` (no "
                       "problem_definition)")
    try:
        problem = problem_from_dict(data["problem_definition"], model=model, model_origin=origin)
    except ProblemError as exc:
        field = "" if exc.field in ("", "problem") else f".{exc.field}"
        raise CLIError(f"RESULT: {path}: problem_definition{field}: {exc.detail}") from None
    try:
        check_result(data, problem)
    except ProblemError as exc:
        raise CLIError(f"RESULT: {path}: {exc}") from None
    return problem


def _within_limits(check, *what) -> None:
    """A size limit (sqp_robust.common.limits) as one line, exit 2; ``--force`` skips it."""
    from sqp_robust.common.limits import LimitError

    try:
        check(*what)
    except LimitError as exc:
        raise CLIError(str(exc)) from None


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


# ---------------------------------------------------------------------------------------
def cmd_list(args) -> int:
    from sqp_robust.models import BUILTIN_MODELS
    from sqp_robust.problem.loading import builtin_problems

    lines = [f"model   {name:20s} {desc}" for name, desc in sorted(BUILTIN_MODELS.items())]
    lines += [f"problem {name}" for name in builtin_problems()]
    _write_stdout("".join(f"{line}\n" for line in lines))
    return EXIT_OK


def _codegen_model_file(args) -> int:
    from sqp_robust.model.usermodel import generated_source_of_file

    if args.models:
        raise CLIError("give MODEL names or --model-file, not both")
    source_path = Path(args.model_file)
    out = args.out or str(source_path.with_name(f"{source_path.stem}_generated.py"))
    if not args.check:
        _check_out(args, out)
    model, source = generated_source_of_file(args.model_file)
    if out == "-" and not args.check:
        _write_stdout(source)
        args.written = True
        return EXIT_OK
    try:
        current = Path(out).is_file() and Path(out).read_text(errors="replace") == source
    except OSError as exc:
        raise CLIError(f"--out: cannot read {out}: {exc.strerror or exc}") from None
    if args.check:
        _log(f"{model.name}: {'current' if current else 'STALE'} ({out})")
        return EXIT_OK if current else EXIT_NOT_CONVERGED
    if not current:
        _write_file(args, out, source.encode("utf-8"), "--out")
    args.written = True
    _log(f"{model.name}: {'unchanged' if current else 'written'} {out}")
    return EXIT_OK


def cmd_codegen(args) -> int:
    import time

    if args.model_file:
        return _codegen_model_file(args)
    if args.out:
        raise CLIError("--out is only for --model-file (built-in models are written to "
                       "models/generated/)")
    from sqp_robust.codegen import regenerate
    from sqp_robust.models import BUILTIN_MODELS

    names = args.models or sorted(BUILTIN_MODELS)
    for name in names:
        if name not in BUILTIN_MODELS:
            raise CLIError(f"unknown model {name!r} (built-in models: "
                           f"{', '.join(sorted(BUILTIN_MODELS))}; a model file of your own: "
                           "--model-file PATH)")
    stale = []
    args.pending = list(names)
    for name in names:
        start = time.perf_counter()
        current = regenerate(name, check=args.check)
        args.pending.remove(name)
        took = time.perf_counter() - start
        if args.check:
            _log(f"{name}: {'current' if current else 'STALE'}")
            if not current:
                stale.append(name)
        else:
            _log(f"{name}: {'unchanged' if current else 'written'} ({took:.2f} s)")
    if stale:
        _log(f"stale generated code: {', '.join(stale)}; run `sqp-robust codegen`")
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def cmd_solve(args) -> int:
    from sqp_robust.common.limits import check_solve_size
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.problem.schema import check_qp_solver
    from sqp_robust.solver.sqp import solve

    if args.max_iterations is not None and args.max_iterations < 1:
        raise CLIError(f"--max-iterations must be at least 1, got {args.max_iterations}")
    if args.out:
        _check_out(args, args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = _user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    if not args.force:
        _within_limits(check_solve_size, problem, args.mode)
    changes = {}
    if args.max_iterations is not None:
        changes["max_iterations"] = args.max_iterations
    if args.qp_solver:
        changes["qp_solver"] = check_qp_solver(args.qp_solver, "--qp-solver")
    if changes:
        problem = problem.with_solver(**changes)
    from sqp_robust.solver.sqp import IterationLog, progress_line

    init = _init_plan(args, problem) if args.init else None
    callback = None if args.quiet else (IterationLog() if args.verbose else
                                        progress_line(f"{problem.name} [{args.mode}]"))
    result = solve(problem, args.mode, callback=callback,    # --mode is the formulation
                   init=init, strategy=args.strategy)
    data = result.to_json()
    if model is not None:             # so that a replay can insist on the same model file
        data["model_file"] = str(Path(args.model_file).resolve())
        data["model_code_sha1"] = getattr(model.module, "SOURCE_SHA1", None)
    _emit(args, data, args.out)
    _log(f"{problem.name} [{args.mode}]: {result.status} — {result.message}; cost "
         f"{result.cost:.6g}, {result.iterations} iterations, {result.solve_time_s:.3f} s")
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED


def _init_plan(args, problem) -> dict:
    """The result JSON of ``--init`` (a solve result whose plan fits the problem)."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.results.solve_result import result_kind
    from sqp_robust.solver.globalisation import decision_from_init

    data = _read_json(args.init, "--init")
    kind = result_kind(data)
    if kind != "a solve result":
        raise CLIError(f"--init: {args.init} is {kind}, not a result of `sqp-robust solve`")
    try:
        decision_from_init(problem, data)
    except ProblemError as exc:
        raise CLIError(f"--init: {args.init} does not fit problem {problem.name}: "
                       f"{exc}") from None
    return data


@contextmanager
def _backend(args):
    """The ``workers`` argument of --workers N / --scheduler ADDRESS (closed on exit)."""
    from sqp_robust.common.parallel import BackendError, DaskMap, worker_count

    if getattr(args, "chunk_size", None) is not None and args.chunk_size < 1:
        raise CLIError(f"--chunk-size must be at least 1, got {args.chunk_size}")
    if args.scheduler is not None:
        if args.workers != 1:
            raise CLIError("--workers and --scheduler exclude each other (the cluster's "
                           "workers run the chunks)")
        try:
            mapper = DaskMap(args.scheduler)
        except BackendError as exc:
            raise CLIError(_one_line(exc)) from None
        with mapper:
            yield mapper
        return
    try:
        worker_count(args.workers)
    except ValueError:
        raise CLIError(f"--workers must be a positive integer or -1 (every core), got "
                       f"{args.workers}") from None
    yield args.workers


def cmd_montecarlo(args) -> int:
    from sqp_robust.analysis.montecarlo import CHUNK_SIZE, certification_samples, monte_carlo

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.out:
        _check_out(args, args.out, inputs=(("RESULT", args.result),))
    result = _read_json(args.result, "RESULT")
    model, origin = _user_model(args)
    if model is None and result.get("model_file"):
        raise CLIError(f"RESULT: {args.result} was solved with the model file "
                       f"{result['model_file']}; pass --model-file PATH")
    if model is not None and result.get("model_code_sha1") not in (
            None, getattr(model.module, "SOURCE_SHA1", None)):
        _log(f"sqp-robust montecarlo: warning: model {model.name} of {args.model_file} differs "
             "from the one the result was solved with (replaying the plan on it anyway)")
    problem = _problem_of_result(result, args.result, model, origin)
    options = _integrator_options(args)
    samples = args.samples
    if args.certify is not None:
        if not 0.0 < args.certify < 1.0:
            raise CLIError(f"--certify must lie in (0, 1), got {args.certify}")
        samples = certification_samples(args.certify)
    _check_memory(problem, samples, args.chunk_size or CHUNK_SIZE)
    with _backend(args) as workers:
        try:
            report = monte_carlo(problem, result, samples=samples, sampling=args.sampling,
                                 seed=args.seed, progress=not args.quiet,
                                 max_traces=args.traces, options=options,
                                 chunk_size=args.chunk_size, certify=args.certify,
                                 self_check=not args.no_self_check,
                                 model_file=str(Path(args.model_file).resolve())
                                 if args.model_file else None, workers=workers)
        except ValueError as exc:       # sampling (grid size), plan/problem mismatch
            raise CLIError(_one_line(exc)) from None
    coverage = report.coverage
    lo, hi = report["failure_probability"]["ci95"]
    _emit(args, report.to_json(), args.out)
    if report.certify is not None:
        c = report.certify
        _log(f"{problem.name}: p_fail ≤ {c['target']:g} at 95 % confidence "
             f"{'shown' if c['shown'] else 'NOT shown'} (upper bound {c['upper_bound']:.3g} "
             f"from {c['samples']} samples)")
    _log(f"{problem.name}: {report.failed}/{report.samples} failed "
         f"({100 * report.failure_rate:.1f} %, 95 % CI {100 * lo:.2f}–{100 * hi:.2f} %), tube "
         f"coverage {'n/a' if coverage is None else f'{coverage:.3f}'}")
    return EXIT_OK


def _integrator_options(args):
    from sqp_robust.replay.engine import IntegratorOptions

    rtol = args.rtol if args.rtol is not None else (args.tolerance or 1e-8)
    atol = args.atol if args.atol is not None else rtol / 10
    for name, value in (("--rtol", rtol), ("--atol", atol)):
        if not value > 0:
            raise CLIError(f"{name} must be positive, got {value}")
    if args.traces < 0:
        raise CLIError(f"--traces must be non-negative, got {args.traces}")
    return IntegratorOptions(args.integrator, rtol, atol)


def _check_memory(problem, samples: int, chunk_size: int) -> None:
    """Refuse a run whose chunk replay plus failure list would not fit in memory."""
    compiled = problem.compiled_model()
    steps = sum(m.intervals for m in problem.modes) * problem.substeps
    checks = sum(1 for c in problem.constraints if c.failure)
    per_chunk = 8.0 * min(samples, chunk_size) * (steps + 1) * (2 * compiled.n_x + 2 + checks)
    failures = 8.0 * samples * (compiled.n_p + compiled.n_x + 6)
    estimate = 1.5 * (per_chunk + failures)
    memory = _physical_memory()
    if estimate > 0.8 * memory:
        raise CLIError(f"--samples {samples}: the replay would need about "
                       f"{size_text(estimate)} of memory and this machine has "
                       f"{size_text(memory)}; use fewer samples")


def cmd_sensitivity(args) -> int:
    import numpy as np

    from sqp_robust.analysis.prediction import sensitivity_report
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.simulation.planned import SimulationError

    if args.out:
        _check_out(args, args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = _user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    compiled = problem.compiled_model()
    perturbations = [_parse_vector(text, compiled.n_p, "--perturb", compiled.parameter_names)
                     for text in (args.perturb or [])]
    from sqp_robust.solver.sanity import check_start

    check_start(problem, "nominal")          # a wrong-sign guard: one line, exit 2
    try:
        report = sensitivity_report(problem, perturbations)
    except (SimulationError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise CLIError(f"numerical failure on the initial-guess plan of {problem.name}: "
                       f"{_one_line(exc)}") from None
    _emit(args, report.to_json(), args.out)
    for pert in report.perturbations:
        per_state = ", ".join(f"{name} {e['first_order']:.3g} / {e['extended']:.3g}"
                              for name, e in pert["max_error_by_state"].items())
        _log(f"p = {pert['p']}: max error per state (first-order / extended): {per_state}")
    return EXIT_OK


def _plot_input(path: str, data: dict, option: str) -> dict:
    """A plot input validated before any work (results.check_*), nulls as NaN for drawing."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.results.solve_result import (
        check_montecarlo_json,
        check_result_arrays,
        check_sensitivity_json,
        result_kind,
        upgrade_result_keys,
    )

    if option == "--montecarlo":
        if "trials" not in data or "failure_rate" not in data:
            raise CLIError(f"--montecarlo: {path} is not a Monte Carlo report of "
                           "`sqp-robust montecarlo`")
        check = check_montecarlo_json
    elif data.get("kind") == "sensitivity":
        check = check_sensitivity_json
    elif "status" in data and isinstance(data.get("modes"), list):
        data, check = upgrade_result_keys(data), check_result_arrays
    else:
        kind = result_kind(data)
        hint = "; solve it first (sqp-robust solve PROBLEM --out RESULT)" \
            if kind == "a problem file" else ""
        raise CLIError(f"RESULT: {path} is neither a solve result nor a sensitivity report"
                       f" ({kind}){hint}")
    try:
        check(data)
    except ProblemError as exc:
        raise CLIError(f"{option}: {path}: {exc}") from None
    if check is check_result_arrays:
        data = dict(data, cost=math.nan if data.get("cost") is None else data["cost"],
                    constraints=[_nulls_as_nan(c) for c in data.get("constraints", [])],
                    input_tubes=[_nulls_as_nan(c) for c in data.get("input_tubes") or []])
    return data


def _nulls_as_nan(curve: dict) -> dict:
    """A constraint curve with null (a non-finite value, as written) as NaN (not drawn)."""
    return dict(curve, **{key: [math.nan if v is None else v for v in curve[key]]
                          for key in ("value", "radius")})


def cmd_plot(args) -> int:
    from sqp_robust import plotting
    from sqp_robust.common.limits import check_plot_size

    if not args.output.lower().endswith(".png"):
        raise CLIError(f"-o: the figure must be a .png file, got {args.output!r}")
    _check_out(args, args.output, "-o", inputs=[("RESULT", r) for r in args.result]
               + [("--montecarlo", m) for m in (args.montecarlo or [])])
    data = [_read_json(path, "RESULT") for path in args.result]
    mc = [_read_json(path, "--montecarlo") for path in (args.montecarlo or [])]
    if len(mc) > len(data):
        raise CLIError(f"--montecarlo: {len(mc)} reports for {len(data)} RESULT files")
    reports = [path for path, d in zip(args.result, data) if d.get("kind") == "sensitivity"]
    if reports and len(data) > 1:
        raise CLIError(f"RESULT: {reports[0]} is a sensitivity report; it is plotted alone "
                       "(give it as the only RESULT)")
    if reports and mc:
        raise CLIError("--montecarlo: a sensitivity report has no Monte Carlo replay")
    data = [_plot_input(path, d, "RESULT") for path, d in zip(args.result, data)]
    mc = [_plot_input(path, d, "--montecarlo") for path, d in zip(args.montecarlo or [], mc)]
    if not args.force:
        _within_limits(check_plot_size, data, mc)
    try:
        png = plotting.render(data[0] if len(data) == 1 else data, mc)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        if args.debug:
            raise
        raise CLIError(f"cannot plot {', '.join(args.result)}: a file is malformed "
                       f"({type(exc).__name__}: {_one_line(exc)})") from None
    _write_file(args, args.output, png, "-o")
    _log(f"wrote {args.output}")
    return EXIT_OK


def _sweep_out(args, out: str) -> Path:
    """The sweep's output directory: created if missing (its parent must exist); the two
    files it will hold are checked like any output."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise CLIError(f"--out: {out} exists and is not a directory")
    for target in ((path / "sweep.json", path / "sweep.png") if path.is_dir() else (path,)):
        _check_out(args, str(target))
    return path


def cmd_sweep(args) -> int:
    import time

    from sqp_robust import plotting
    from sqp_robust.analysis.montecarlo import ModelRef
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
    out = _sweep_out(args, args.out)
    unknown = [f for f in args.formulations.split(",") if f not in SOLVE_MODES]
    if unknown:
        raise CLIError(f"--formulations: unknown {', '.join(map(repr, unknown))}; expected "
                       f"some of {', '.join(SOLVE_MODES)}")
    model, origin = _user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    try:
        scales = parse_numbers(args.scale, "--scale")
        settings = [parse_setting(text) for text in (args.set or [])]
        tasks = sweep_tasks(problem.to_json(), scales, settings, args.samples, args.sampling,
                            args.seed, None if model is None else ModelRef.of(model),
                            tuple(args.formulations.split(",")))
    except SweepError as exc:
        raise CLIError(_one_line(exc)) from None
    def progress(row, total):
        parts = [f"{f} cost {row[f].get('cost', float('nan')):.4g} failed "
                 f"{row[f].get('failed', '-')}" for f in args.formulations.split(",")]
        print(f"sweep: point {row['index'] + 1}/{total} (scale {row['scale']:g}"
              f"{''.join(f', {k}={v:g}' for k, v in row['set'].items())}): "
              f"{'; '.join(parts)}", file=sys.stderr)

    start = time.perf_counter()
    with _backend(args) as workers:
        print(f"sweep: {problem.name}, {len(tasks)} points × {args.formulations}, "
              f"{args.samples} samples each", file=sys.stderr)
        rows = run_sweep(tasks, workers, progress=None if args.quiet else progress)
    table = sweep_table(problem.name, tasks, rows, time.perf_counter() - start)
    out.mkdir(exist_ok=True)
    _emit(args, table, str(out / "sweep.json"))
    _write_file(args, str(out / "sweep.png"), plotting.sweep_figure(table), "--out")
    print(f"sweep: wrote {out / 'sweep.json'} and {out / 'sweep.png'} "
          f"({table['time_s']:.1f} s)", file=sys.stderr)
    return EXIT_OK


# ---------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): ``sqp-robust solve: error: …``."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {_one_line(message)} "
                                  f"(see {self.prog} --help)\n")


def _add_output_options(p, force: str = "") -> None:
    p.add_argument("--follow-symlinks", action="store_true",
                   help="if the output is a symbolic link, replace its target (by default a "
                        "link is refused)")
    if force:
        p.add_argument("--force", action="store_true", help=force)


def _add_model_file(p) -> None:
    p.add_argument("--model-file", metavar="PATH",
                   help="a Python file defining build_model() (or MODEL): a model of your own. "
                        "It is executed; problem JSON never is")


def _add_backend(p) -> None:
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes on this machine (default 1: this process; -1: "
                        "every core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask distributed cluster at ADDRESS (tcp://host:8786; "
                        "needs the distributed extra, see docs/scale-out.md)")


def _add_replay_options(p) -> None:
    """The montecarlo options beyond METHOD.md's contract (integrator, statistics, output)."""
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--integrator", choices=["accurate", "plan"], default="accurate",
                   help="accurate: error-controlled DOPRI5 with constraints monitored between "
                        "steps (default); plan: RK4 on the plan's own grid (diagnosis)")
    p.add_argument("--rtol", type=float, help="relative tolerance of the accurate replay "
                                              "(default 1e-8)")
    p.add_argument("--atol", type=float, help="absolute tolerance (default rtol/10)")
    p.add_argument("--tolerance", type=float, help="shorthand for --rtol")
    p.add_argument("--certify", type=float, metavar="P",
                   help="replay as many samples as needed to show p_fail <= P at 95 %% "
                        "confidence if none fail (overrides --samples)")
    p.add_argument("--traces", type=int, default=100,
                   help="samples whose trajectories are kept for plots (default 100)")
    p.add_argument("--chunk-size", type=int, metavar="N",
                   help="samples replayed at once (memory is O(chunk); default 4096, or fewer "
                        "so that every worker gets at least 4 chunks); the result does not "
                        "depend on it")
    p.add_argument("--no-self-check", action="store_true",
                   help="skip the re-run of a subset at 10x tighter tolerance")


def _add_sweep_arguments(p) -> None:
    """``sqp-robust sweep``'s options (docs/scale-out.md, "Sweeps")."""
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--scale", default="1", metavar="S1,S2,...",
                   help="multiply Δp_max (and x0 half-widths) by each (default 1)")
    p.add_argument("--set", action="append", metavar="KEY=V1,V2,...",
                   help="vary a numeric problem field, e.g. x0[1]=0.2,0.25 (repeatable; the "
                        "points are the product of all axes)")
    p.add_argument("--formulations", default="nominal,robust",
                   help="comma-separated formulations to solve at each point")
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--sampling", choices=["ellipsoid", "box", "grid"], default="ellipsoid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for sweep.json and sweep.png (created if missing)")
    p.add_argument("--quiet", action="store_true", help="no per-point log")
    _add_output_options(p)
    _add_backend(p)
    _add_model_file(p)
    p.set_defaults(func=cmd_sweep)


def _add_solve_arguments(p) -> None:
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--mode", choices=["nominal", "robust", "zero_order"], default="robust")
    p.add_argument("--out", metavar="FILE", help="the result JSON (default or -: stdout)")
    _add_output_options(p, "solve a plan above the size limit (sqp_robust.common.limits)")
    p.add_argument("--verbose", action="store_true",
                   help="a full iteration table on stderr (default: one line per iteration)")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-iteration progress")
    p.add_argument("--init", metavar="RESULT",
                   help="warm start from an earlier solve result of the same problem (e.g. "
                        "the nominal plan)")
    p.add_argument("--strategy", choices=["auto", "continuation", "direct"], default="auto",
                   help="auto (default): if the robust solve fails, continue from the nominal "
                        "plan in the uncertainty scale; continuation: always; direct: never")
    p.add_argument("--max-iterations", type=int)
    p.add_argument("--qp-solver", help="auto (default: DAQP up to 400 step variables, OSQP "
                   "above), daqp, osqp, or any installed qpsolvers backend")
    _add_model_file(p)
    p.set_defaults(func=cmd_solve)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sqp-robust",
        description="Contact-robust trajectory optimisation of hybrid systems via parametric "
                    "sensitivity tubes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name, **kwargs):
        p = sub.add_parser(name, **kwargs)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks")
        return p

    p = command("list", help="built-in models and problems")
    p.set_defaults(func=cmd_list)

    p = command("codegen", help="regenerate model code from the SymPy definitions")
    p.add_argument("models", nargs="*", metavar="MODEL")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if the committed generated code is stale (writes nothing)")
    _add_model_file(p)
    p.add_argument("--out", metavar="FILE",
                   help="with --model-file: where to write the generated module "
                        "(default <stem>_generated.py beside the model file; - for stdout)")
    _add_output_options(p)
    p.set_defaults(func=cmd_codegen)

    _add_solve_arguments(command("solve", help="solve a planning problem (JSON path or "
                                               "built-in name)"))

    p = command("montecarlo", help="replay a solve result under perturbed parameters")
    p.add_argument("result", metavar="RESULT")
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--sampling", choices=["ellipsoid", "box", "grid"], default="ellipsoid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="FILE", help="the report JSON (default or -: stdout)")
    _add_output_options(p)
    _add_replay_options(p)
    _add_backend(p)
    _add_model_file(p)
    p.set_defaults(func=cmd_montecarlo)

    _add_sweep_arguments(command("sweep", help="solve and replay nominal and robust plans over "
                                              "uncertainty scales and problem fields (points run "
                                              "in parallel)"))

    p = command("sensitivity",
                help="nominal simulation with Π, first-order and extended predictions "
                     "(eqs. 12, 20) against the perturbed truth")
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--perturb", action="append", metavar="v1,v2,...",
                   help="perturbed parameter vector (repeatable)")
    p.add_argument("--out", metavar="FILE", help="the report JSON (default or -: stdout)")
    _add_output_options(p)
    _add_model_file(p)
    p.set_defaults(func=cmd_sensitivity)

    p = command("plot", help="plot results (solve or sensitivity JSON) to PNG")
    p.add_argument("result", metavar="RESULT", nargs="+",
                   help="one sensitivity report, or one or more solve results to overlay")
    p.add_argument("--montecarlo", action="append", metavar="MC",
                   help="Monte Carlo JSON of the n-th RESULT (repeatable, in order)")
    p.add_argument("-o", "--output", required=True, metavar="FIG.png")
    _add_output_options(p, "draw a figure above the size limit (40 panels, 2e6 points)")
    p.set_defaults(func=cmd_plot)
    return parser


def _output_of(args):
    """The output file of the command (None: stdout or nothing)."""
    out = getattr(args, "out", None) or getattr(args, "output", None)
    if args.command == "codegen" and not out and getattr(args, "model_file", None):
        stem = Path(args.model_file)
        out = str(stem.with_name(f"{stem.stem}_generated.py"))
    return None if out == "-" else out


def _written(args, out) -> bool:
    """Whether the output is in place: the command said so, or the file at ``out`` is the one
    this run staged (an interrupt can land between the rename and the next statement)."""
    if getattr(args, "written", False):
        return True
    staged = getattr(args, "staged", None)
    if staged is None or not out:
        return False
    try:
        st = os.stat(out)
    except (OSError, ValueError):
        return False
    return (st.st_dev, st.st_ino) == staged


def _not_written(args) -> str:
    """What an interrupted command did not write (and that existing files are untouched)."""
    if args is None:
        return "nothing was written (it was still starting)"
    if args.command == "codegen" and not getattr(args, "model_file", None):
        pending = getattr(args, "pending", None)
        if pending:
            return f"not regenerated: {', '.join(pending)} (files already written are complete)"
        return "no generated file was left half-written"
    what = _PRODUCT.get(args.command, "the output")
    out = _output_of(args)
    if _written(args, out):
        return f"{what} had already been written to {out or 'stdout'}"
    if args.command == "list":
        return "nothing to write"
    if not out:
        return f"{what} was not written (stdout)"
    try:
        state = "the existing file is unchanged" if os.path.lexists(out) else \
            "it was not created"
    except (OSError, ValueError):
        state = "any existing file is unchanged"
    return f"{what} was not written to {out} ({state})"


class _Interrupts:
    """The signals of one run.  While ``armed`` (the command's work) SIGINT / SIGTERM raise
    KeyboardInterrupt / :class:`Terminated`; the first one disarms, and while the outcome is
    being reported a signal is only remembered in ``late`` (reported after, never a
    traceback)."""

    def __init__(self):
        self.armed = True
        self.late = None

    def handler(self, signum, frame):
        if not self.armed:
            self.late = self.late or signum
            return
        self.armed = False
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


@contextmanager
def _signals():
    """Install the SIGINT / SIGTERM handler of :class:`_Interrupts` (main thread only; an
    ignored signal stays ignored, e.g. SIGINT of a background job); restored afterwards."""
    interrupts = _Interrupts()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    previous[sig] = signal.signal(sig, interrupts.handler)
            except (ValueError, OSError):
                pass
    try:
        yield interrupts
    finally:
        interrupts.armed = False
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


class _ClosedStream(io.TextIOBase):
    """Stands for a standard stream that was closed when the process started."""

    def write(self, text):
        raise OSError(errno.EBADF, "it was closed when sqp-robust started (use --out FILE)")


def _standard_streams() -> None:
    """Closed standard streams (``2>&-``) are reopened on /dev/null, so that no file this run
    opens becomes fd 1 or 2 and a log line can never land in stdout or an output; writing to a
    closed stdout is an error (exit 2); a stream that cannot encode a character (an ASCII
    locale, PYTHONIOENCODING=ascii) escapes it instead of failing."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                null = os.open(os.devnull, os.O_RDWR)
            except OSError:
                continue
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w", encoding="utf-8")
    if sys.stdout is None:
        sys.stdout = _ClosedStream()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
            pass


def _check_stdout(args) -> None:
    """Before any work: a command whose output goes to stdout needs an open stdout."""
    to_stdout = args.command in ("list", "solve", "montecarlo", "sensitivity") or \
        (args.command == "codegen" and getattr(args, "out", None) == "-")
    if to_stdout and not _output_of(args) and isinstance(sys.stdout, _ClosedStream):
        raise CLIError("stdout was closed when sqp-robust started; nothing to write "
                       f"{_PRODUCT.get(args.command, 'the list')} to (use --out FILE)")


def _interrupted(args, exc: KeyboardInterrupt) -> int:
    terminated = isinstance(exc, Terminated)
    prefix = f"sqp-robust {args.command}" if args is not None else "sqp-robust"
    _log(f"{prefix}: {'terminated' if terminated else 'interrupted'}; {_not_written(args)}")
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


def _parse(argv):
    """The parsed arguments, or the exit code of --help or an argument error (printed)."""
    try:
        return build_parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT


def _run(args, interrupts: _Interrupts) -> int:
    """The command, with every outcome as one line and its exit code (docs/hardening.md)."""
    from sqp_robust.common.parallel import BackendError
    from sqp_robust.model.usermodel import ModelFileError
    from sqp_robust.models import UnknownModelError
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.solver.sanity import ModelSanityError

    bad_input = (CLIError, ProblemError, UnknownModelError, ModelFileError, JSONInputError,
                 ModelSanityError)
    prefix = f"sqp-robust {args.command}"
    try:
        _check_stdout(args)
        code = args.func(args)
        interrupts.armed = False
        return code
    except bad_input as exc:
        interrupts.armed = False
        if args.debug:
            raise
        _log(f"{prefix}: error: {_one_line(exc)}")
        return EXIT_BAD_INPUT
    except BackendError as exc:     # a cluster that cannot be used or keeps losing work
        interrupts.armed = False
        if args.debug:
            raise
        _log(f"{prefix}: error: {_one_line(exc)}; {_not_written(args)}")
        return EXIT_INTERNAL
    except KeyboardInterrupt as exc:
        interrupts.armed = False
        if args.debug:
            raise
        return _interrupted(args, exc)
    except BrokenPipeError:         # stdout closed early (e.g. piped into head)
        interrupts.armed = False
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except MemoryError:
        interrupts.armed = False
        if args.debug:
            raise
        _log(f"{prefix}: error: out of memory; {_not_written(args)} (use fewer samples, "
             "intervals or substeps)")
        return EXIT_INTERNAL
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        interrupts.armed = False
        if args.debug:
            raise
        _log(f"{prefix}: internal error: {type(exc).__name__}: {_one_line(exc)}; "
             f"{_not_written(args)}; this is a bug, please report it (rerun with --debug "
             "for the traceback)")
        return EXIT_INTERNAL


def main(argv=None) -> int:
    """The ``sqp-robust`` command.  The signal handler is installed first thing, so that a
    SIGTERM even during start-up is one line (exit 143)."""
    with _signals() as interrupts:
        args, code = _start_and_run(argv, interrupts)
    if interrupts.late is not None:     # a signal after the work: said so, truthfully
        return _interrupted(args, Terminated() if interrupts.late == signal.SIGTERM
                            else KeyboardInterrupt())
    return code


def _start_and_run(argv, interrupts: _Interrupts):
    """(args, exit code); a signal during start-up or while reporting is one line too."""
    args = None
    try:
        _standard_streams()
        args = _parse(argv)
        if isinstance(args, int):
            interrupts.armed = False
            return None, args
        with warnings.catch_warnings():
            if not args.debug:          # numerical trouble is reported by status, not warnings
                warnings.simplefilter("ignore", RuntimeWarning)
            return args, _run(args, interrupts)
    except KeyboardInterrupt as exc:    # during start-up, or while reporting the outcome
        interrupts.armed = False
        if args is not None and args.debug:
            raise
        return args, _interrupted(args, exc)


if __name__ == "__main__":
    sys.exit(main())
