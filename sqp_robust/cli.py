"""Command-line interface: ``sqp-robust list | codegen | solve | montecarlo | sensitivity | plot``.

Logs and progress go to stderr, JSON to stdout or ``--out`` (written atomically: a temporary
file beside it, renamed into place, so an existing file is replaced only by a complete one).
Exit codes (docs/hardening.md):

====  ==================================================================================
0     success
1     a solve that ended without converging (its result is still written, with its status)
2     bad input: one line on stderr naming what is wrong, no traceback (``--debug`` shows it)
3     internal error (a bug): one line on stderr; ``--debug`` shows the traceback
130   interrupted (Ctrl-C): one line saying what was not written; existing outputs untouched
143   terminated (SIGTERM): the same
====  ==================================================================================
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path

from sqp_robust.io import (MAX_RESULT_BYTES, JSONInputError, dumps_json, read_json, size_text,
                           write_bytes_atomic, write_text_atomic)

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


def _emit(args, obj, out: str | None) -> None:
    text = dumps_json(obj)
    if out:
        _check_out(out)
        try:
            write_text_atomic(out, text)
        except OSError as exc:
            raise CLIError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    else:
        sys.stdout.write(text)
        sys.stdout.flush()
    args.written = True


def _check_out(out: str, option: str = "--out", inputs=()) -> None:
    """The output path is writable (checked before any work) and is none of the inputs."""
    if not out:
        raise CLIError(f"{option}: empty file name")
    path = Path(out)
    if path.is_dir():
        raise CLIError(f"{option}: {out} is a directory; give a file name")
    parent = path.resolve().parent
    if not parent.exists():
        raise CLIError(f"{option}: directory {parent} does not exist")
    if not parent.is_dir():
        raise CLIError(f"{option}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CLIError(f"{option}: directory {parent} is not writable")
    for what, source in inputs:
        try:
            same = source and Path(source).exists() and path.exists() and \
                os.path.samefile(source, path)
        except OSError:
            same = False
        if same:
            raise CLIError(f"{option}: {out} is also the input {what}; refusing to overwrite it "
                           "(choose another output file)")


def _read_json(path: str, what: str) -> dict:
    try:
        data = read_json(path, what, MAX_RESULT_BYTES)
    except JSONInputError as exc:
        raise CLIError(f"{what}: {exc}") from None
    if not isinstance(data, dict):
        raise CLIError(f"{what}: {path} must hold a JSON object, not "
                       f"{'a list' if isinstance(data, list) else type(data).__name__}")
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
    from sqp_robust.usermodel import load_model_file

    return load_model_file(path), f"--model-file {path}"


def _problem_of_result(data: dict, path: str, model, origin: str):
    """The validated problem of a solve result (its ``problem_definition``) and its plan."""
    from sqp_robust.problem import ProblemError
    from sqp_robust.problem_schema import problem_from_dict
    from sqp_robust.results import check_result, result_kind, upgrade_result_keys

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


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


# ---------------------------------------------------------------------------------------
def cmd_list(args) -> int:
    from sqp_robust.models import BUILTIN_MODELS
    from sqp_robust.problem import builtin_problems

    for name, desc in sorted(BUILTIN_MODELS.items()):
        print(f"model   {name:20s} {desc}")
    for name in builtin_problems():
        print(f"problem {name}")
    return EXIT_OK


def _codegen_model_file(args) -> int:
    from sqp_robust.usermodel import generated_source_of_file

    if args.models:
        raise CLIError("give MODEL names or --model-file, not both")
    source_path = Path(args.model_file)
    out = args.out or str(source_path.with_name(f"{source_path.stem}_generated.py"))
    if not args.check:
        _check_out(out, inputs=(("model file", args.model_file),))
    model, source = generated_source_of_file(args.model_file)
    current = Path(out).is_file() and Path(out).read_text(errors="replace") == source
    if args.check:
        print(f"{model.name}: {'current' if current else 'STALE'} ({out})", file=sys.stderr)
        return EXIT_OK if current else EXIT_NOT_CONVERGED
    if not current:
        try:
            write_text_atomic(out, source)
        except OSError as exc:
            raise CLIError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    args.written = True
    print(f"{model.name}: {'unchanged' if current else 'written'} {out}", file=sys.stderr)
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
            print(f"{name}: {'current' if current else 'STALE'}", file=sys.stderr)
            if not current:
                stale.append(name)
        else:
            print(f"{name}: {'unchanged' if current else 'written'} ({took:.2f} s)",
                  file=sys.stderr)
    if stale:
        print(f"stale generated code: {', '.join(stale)}; run `sqp-robust codegen`",
              file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def cmd_solve(args) -> int:
    from sqp_robust.problem import load_problem
    from sqp_robust.problem_schema import check_qp_solver
    from sqp_robust.sqp import solve

    if args.max_iterations is not None and args.max_iterations < 1:
        raise CLIError(f"--max-iterations must be at least 1, got {args.max_iterations}")
    if args.out:
        _check_out(args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = _user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    changes = {}
    if args.max_iterations is not None:
        changes["max_iterations"] = args.max_iterations
    if args.qp_solver:
        changes["qp_solver"] = check_qp_solver(args.qp_solver, "--qp-solver")
    if changes:
        problem = problem.with_solver(**changes)
    result = solve(problem, args.mode, verbose=args.verbose or None)   # --mode: formulation
    print(f"{problem.name} [{args.mode}]: {result.status} — {result.message}; cost "
          f"{result.cost:.6g}, {result.iterations} iterations, {result.solve_time_s:.3f} s",
          file=sys.stderr)
    data = result.to_json()
    if model is not None:             # so that a replay can insist on the same model file
        data["model_file"] = str(Path(args.model_file).resolve())
        data["model_code_sha1"] = getattr(model.module, "SOURCE_SHA1", None)
    _emit(args, data, args.out)
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED


@contextmanager
def _backend(args):
    """The ``workers`` argument of --workers N / --scheduler ADDRESS (closed on exit)."""
    from sqp_robust.parallel import BackendError, DaskMap, worker_count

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
    from sqp_robust.montecarlo import CHUNK_SIZE, certification_samples, monte_carlo

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.out:
        _check_out(args.out, inputs=(("RESULT", args.result),))
    result = _read_json(args.result, "RESULT")
    model, origin = _user_model(args)
    if model is None and result.get("model_file"):
        raise CLIError(f"RESULT: {args.result} was solved with the model file "
                       f"{result['model_file']}; pass --model-file PATH")
    if model is not None and result.get("model_code_sha1") not in (
            None, getattr(model.module, "SOURCE_SHA1", None)):
        print(f"sqp-robust montecarlo: warning: model {model.name} of {args.model_file} differs "
              "from the one the result was solved with (replaying the plan on it anyway)",
              file=sys.stderr)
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
                                 model_file=result.get("model_file"), workers=workers)
        except ValueError as exc:       # sampling (grid size), plan/problem mismatch
            raise CLIError(_one_line(exc)) from None
    coverage = report.coverage
    lo, hi = report["failure_probability"]["ci95"]
    print(f"{problem.name}: {report.failed}/{report.samples} failed "
          f"({100 * report.failure_rate:.1f} %, 95 % CI {100 * lo:.2f}–{100 * hi:.2f} %), tube "
          f"coverage {'n/a' if coverage is None else f'{coverage:.3f}'}", file=sys.stderr)
    if report.certify is not None:
        c = report.certify
        print(f"{problem.name}: p_fail ≤ {c['target']:g} at 95 % confidence "
              f"{'shown' if c['shown'] else 'NOT shown'} (upper bound {c['upper_bound']:.3g} "
              f"from {c['samples']} samples)", file=sys.stderr)
    _emit(args, report.to_json(), args.out)
    return EXIT_OK


def _integrator_options(args):
    from sqp_robust.hybrid_sim import IntegratorOptions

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

    from sqp_robust.prediction import sensitivity_report
    from sqp_robust.problem import load_problem
    from sqp_robust.simulate import TransversalityError

    if args.out:
        _check_out(args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = _user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    compiled = problem.compiled_model()
    perturbations = [_parse_vector(text, compiled.n_p, "--perturb", compiled.parameter_names)
                     for text in (args.perturb or [])]
    try:
        report = sensitivity_report(problem, perturbations)
    except (TransversalityError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise CLIError(f"numerical failure on the initial-guess plan of {problem.name}: "
                       f"{_one_line(exc)}") from None
    _emit(args, report.to_json(), args.out)
    for pert in report.perturbations:
        print(f"p = {pert['p']}: max error first-order {pert['max_error_first_order']:.4g}, "
              f"extended {pert['max_error_extended']:.4g}", file=sys.stderr)
    return EXIT_OK


def cmd_plot(args) -> int:
    from sqp_robust import plotting

    if not args.output.lower().endswith(".png"):
        raise CLIError(f"-o: the figure must be a .png file, got {args.output!r}")
    _check_out(args.output, "-o", inputs=[("RESULT", r) for r in args.result]
               + [("--montecarlo", m) for m in (args.montecarlo or [])])
    data = [_read_json(path, "RESULT") for path in args.result]
    for path, d in zip(args.result, data):
        solve_result = "status" in d and isinstance(d.get("modes"), list) and \
            isinstance(d.get("constraints"), list)
        if d.get("kind") != "sensitivity" and not solve_result:
            from sqp_robust.results import result_kind

            kind = result_kind(d)
            hint = "; solve it first (sqp-robust solve PROBLEM --out RESULT)" \
                if kind == "a problem file" else ""
            raise CLIError(f"RESULT: {path} is neither a solve result nor a sensitivity report"
                           f" ({kind}){hint}")
    mc = [_read_json(path, "--montecarlo") for path in (args.montecarlo or [])]
    for path, d in zip(args.montecarlo or [], mc):
        if "trials" not in d or "failure_rate" not in d:
            raise CLIError(f"--montecarlo: {path} is not a Monte Carlo report of "
                           "`sqp-robust montecarlo`")
    if len(mc) > len(data):
        raise CLIError(f"--montecarlo: {len(mc)} reports for {len(data)} RESULT files")
    try:
        png = plotting.render(data[0] if len(data) == 1 else data, mc)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        if args.debug:
            raise
        raise CLIError(f"cannot plot {', '.join(args.result)}: a file is malformed "
                       f"({type(exc).__name__}: {_one_line(exc)})") from None
    try:
        write_bytes_atomic(args.output, png)
    except OSError as exc:
        raise CLIError(f"-o: cannot write {args.output}: {exc.strerror or exc}") from None
    args.written = True
    print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


def _sweep_out(out: str) -> Path:
    """The sweep's output directory: created if missing (its parent must exist)."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise CLIError(f"--out: {out} exists and is not a directory")
    _check_out(str(path / "sweep.json") if path.is_dir() else out)
    return path


def cmd_sweep(args) -> int:
    import time

    from sqp_robust import plotting
    from sqp_robust.montecarlo import ModelRef
    from sqp_robust.problem import SOLVE_MODES, load_problem
    from sqp_robust.sweep import (SweepError, parse_numbers, parse_setting, run_sweep,
                                  sweep_table, sweep_tasks)

    if args.samples < 1:
        raise CLIError(f"--samples must be at least 1, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    out = _sweep_out(args.out)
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
    try:
        write_bytes_atomic(out / "sweep.png", plotting.sweep_figure(table))
    except OSError as exc:
        raise CLIError(f"--out: cannot write {out / 'sweep.png'}: {exc.strerror or exc}") from None
    print(f"sweep: wrote {out / 'sweep.json'} and {out / 'sweep.png'} "
          f"({table['time_s']:.1f} s)", file=sys.stderr)
    return EXIT_OK


# ---------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): ``sqp-robust solve: error: …``."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {_one_line(message)} "
                                  f"(see {self.prog} --help)\n")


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
                        "(default <stem>_generated.py beside the model file)")
    p.set_defaults(func=cmd_codegen)

    p = command("solve", help="solve a planning problem (JSON path or built-in name)")
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--mode", choices=["nominal", "robust", "zero_order"], default="robust")
    p.add_argument("--out", metavar="FILE")
    p.add_argument("--verbose", action="store_true", help="iteration log on stderr")
    p.add_argument("--max-iterations", type=int)
    p.add_argument("--qp-solver", help="osqp (default) or any installed qpsolvers backend")
    _add_model_file(p)
    p.set_defaults(func=cmd_solve)

    p = command("montecarlo", help="replay a solve result under perturbed parameters")
    p.add_argument("result", metavar="RESULT")
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--sampling", choices=["ellipsoid", "box", "grid"], default="ellipsoid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="FILE")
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
    _add_backend(p)
    _add_model_file(p)
    p.set_defaults(func=cmd_montecarlo)

    p = command("sweep", help="solve and replay nominal and robust plans over uncertainty "
                               "scales and problem fields (points run in parallel)")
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
    _add_backend(p)
    _add_model_file(p)
    p.set_defaults(func=cmd_sweep)

    p = command("sensitivity",
                help="nominal simulation with Π, first-order and extended predictions "
                     "(eqs. 12, 20) against the perturbed truth")
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--perturb", action="append", metavar="v1,v2,...",
                   help="perturbed parameter vector (repeatable)")
    p.add_argument("--out", metavar="FILE")
    _add_model_file(p)
    p.set_defaults(func=cmd_sensitivity)

    p = command("plot", help="plot results (solve or sensitivity JSON) to PNG")
    p.add_argument("result", metavar="RESULT", nargs="+",
                   help="one sensitivity report, or one or more solve results to overlay")
    p.add_argument("--montecarlo", action="append", metavar="MC",
                   help="Monte Carlo JSON of the n-th RESULT (repeatable, in order)")
    p.add_argument("-o", "--output", required=True, metavar="FIG.png")
    p.set_defaults(func=cmd_plot)
    return parser


def _not_written(args) -> str:
    """What an interrupted command did not write (and that existing files are untouched)."""
    if args.command == "codegen" and not getattr(args, "model_file", None):
        pending = getattr(args, "pending", None)
        if pending:
            return f"not regenerated: {', '.join(pending)} (files already written are complete)"
        return "no generated file was left half-written"
    what = _PRODUCT.get(args.command, "the output")
    out = getattr(args, "out", None) or getattr(args, "output", None)
    if args.command == "codegen" and not out:
        stem = Path(args.model_file)
        out = str(stem.with_name(f"{stem.stem}_generated.py"))
    if getattr(args, "written", False):
        return f"{what} had already been written to {out or 'stdout'}"
    if args.command == "list":
        return "nothing to write"
    if not out:
        return f"{what} was not written (stdout)"
    state = "the existing file is unchanged" if Path(out).exists() else "it was not created"
    return f"{what} was not written to {out} ({state})"


@contextmanager
def _signals():
    """SIGTERM behaves like Ctrl-C (main thread only); the previous handler is restored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum, frame):
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, terminate)
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:       # --help, or a one-line argument error (printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    from sqp_robust.io import JSONInputError as _JSONInputError
    from sqp_robust.models import UnknownModelError
    from sqp_robust.parallel import BackendError
    from sqp_robust.problem import ProblemError
    from sqp_robust.usermodel import ModelFileError

    bad_input = (CLIError, ProblemError, UnknownModelError, ModelFileError, _JSONInputError)
    prefix = f"sqp-robust {args.command}"
    with _signals(), warnings.catch_warnings():
        if not args.debug:          # numerical trouble is reported by status, not warnings
            warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return args.func(args)
        except bad_input as exc:
            if args.debug:
                raise
            print(f"{prefix}: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BackendError as exc:     # a cluster that cannot be used or keeps losing work
            if args.debug:
                raise
            print(f"{prefix}: error: {_one_line(exc)}; {_not_written(args)}", file=sys.stderr)
            return EXIT_INTERNAL
        except KeyboardInterrupt as exc:
            if args.debug:
                raise
            how = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(f"{prefix}: {how}; {_not_written(args)}", file=sys.stderr)
            return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
        except BrokenPipeError:
            try:                    # stdout closed early (e.g. piped into head)
                sys.stdout = open(os.devnull, "w")
            except OSError:
                pass
            return EXIT_BROKEN_PIPE
        except MemoryError:
            if args.debug:
                raise
            print(f"{prefix}: error: out of memory; {_not_written(args)} (use fewer samples, "
                  "intervals or substeps)", file=sys.stderr)
            return EXIT_INTERNAL
        except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
            if args.debug:
                raise
            print(f"{prefix}: internal error: {type(exc).__name__}: {_one_line(exc)}; "
                  f"{_not_written(args)}; this is a bug, please report it (rerun with --debug "
                  "for the traceback)", file=sys.stderr)
            return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
