"""Command-line interface: ``sqp-robust list | codegen | solve | montecarlo | sensitivity | plot``.

Logs and progress go to stderr, JSON to stdout or ``--out`` (written atomically).  Bad input
exits 2 with one line on stderr and no traceback (``--debug`` shows it); a solve that ends
without converging still writes its result and exits 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from sqp_robust.io import dumps_json, write_bytes_atomic, write_text_atomic

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class CLIError(Exception):
    """Bad input: printed as one line, exit 2."""


def _emit(obj, out: str | None) -> None:
    text = dumps_json(obj)
    if out:
        _check_writable(out)
        write_text_atomic(out, text)
    else:
        sys.stdout.write(text)


def _check_writable(out: str) -> None:
    parent = Path(out).resolve().parent
    if not parent.is_dir():
        raise CLIError(f"--out: directory {parent} does not exist")


def _read_json(path: str, what: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise CLIError(f"{what}: file not found: {path}")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise CLIError(f"{what}: {path} is not valid JSON: {exc.msg} at line {exc.lineno} "
                       f"column {exc.colno}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CLIError(f"{what}: cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise CLIError(f"{what}: {path} must hold a JSON object")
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


# ---------------------------------------------------------------------------------------
def cmd_list(args) -> int:
    from sqp_robust.models import BUILTIN_MODELS
    from sqp_robust.problem import builtin_problems

    for name, desc in sorted(BUILTIN_MODELS.items()):
        print(f"model   {name:20s} {desc}")
    for name in builtin_problems():
        print(f"problem {name}")
    return EXIT_OK


def cmd_codegen(args) -> int:
    import time

    from sqp_robust.codegen import regenerate
    from sqp_robust.models import BUILTIN_MODELS

    names = args.models or sorted(BUILTIN_MODELS)
    for name in names:
        if name not in BUILTIN_MODELS:
            raise CLIError(f"unknown model {name!r} (built-in models: "
                           f"{', '.join(sorted(BUILTIN_MODELS))})")
    stale = []
    for name in names:
        start = time.perf_counter()
        current = regenerate(name, check=args.check)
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
    from sqp_robust.sqp import solve

    if args.out:
        _check_writable(args.out)
    problem = load_problem(args.problem)
    changes = {}
    if args.max_iterations is not None:
        if args.max_iterations < 1:
            raise CLIError("--max-iterations must be at least 1")
        changes["max_iterations"] = args.max_iterations
    if args.qp_solver:
        changes["qp_solver"] = args.qp_solver
    if changes:
        problem = problem.with_solver(**changes)
    result = solve(problem, args.mode, verbose=args.verbose or None)
    print(f"{problem.name} [{args.mode}]: {result.status} — {result.message}; cost "
          f"{result.cost:.6g}, {result.iterations} iterations, {result.solve_time_s:.3f} s",
          file=sys.stderr)
    _emit(result.to_json(), args.out)
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED


def cmd_montecarlo(args) -> int:
    from sqp_robust.montecarlo import monte_carlo
    from sqp_robust.problem import problem_from_dict

    if args.out:
        _check_writable(args.out)
    if args.samples < 1:
        raise CLIError("--samples must be at least 1")
    result = _read_json(args.result, "RESULT")
    if "problem_definition" not in result or "modes" not in result:
        raise CLIError("RESULT: not a result file of `sqp-robust solve` (no problem_definition)")
    problem = problem_from_dict(result["problem_definition"])
    try:
        report = monte_carlo(problem, result, samples=args.samples, sampling=args.sampling,
                             seed=args.seed, progress=not args.quiet)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    coverage = report["coverage"]
    print(f"{problem.name}: {report['failed']}/{report['samples']} failed "
          f"({100 * report['failure_rate']:.1f} %), tube coverage "
          f"{'n/a' if coverage is None else f'{coverage:.3f}'}", file=sys.stderr)
    _emit(report, args.out)
    return EXIT_OK


def cmd_sensitivity(args) -> int:
    from sqp_robust.prediction import sensitivity_report
    from sqp_robust.problem import load_problem

    if args.out:
        _check_writable(args.out)
    problem = load_problem(args.problem)
    model = problem.compiled_model()
    perturbations = [_parse_vector(text, model.n_p, "--perturb", model.parameter_names)
                     for text in (args.perturb or [])]
    report = sensitivity_report(problem, perturbations)
    _emit(report, args.out)
    for pert in report["perturbations"]:
        print(f"p = {pert['p']}: max error first-order {pert['max_error_first_order']:.4g}, "
              f"extended {pert['max_error_extended']:.4g}", file=sys.stderr)
    return EXIT_OK


def cmd_plot(args) -> int:
    from sqp_robust import plotting

    if not args.output.lower().endswith(".png"):
        raise CLIError("-o: the figure must be a .png file")
    _check_writable(args.output)
    data = [_read_json(path, "RESULT") for path in args.result]
    for path, d in zip(args.result, data):
        if d.get("kind") != "sensitivity" and "constraints" not in d:
            raise CLIError(f"RESULT: {path} is neither a solve result nor a sensitivity report")
    mc = [_read_json(path, "--montecarlo") for path in (args.montecarlo or [])]
    png = plotting.render(data[0] if len(data) == 1 else data, mc)
    write_bytes_atomic(args.output, png)
    print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


# ---------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sqp-robust",
        description="Contact-robust trajectory optimisation of hybrid systems via parametric "
                    "sensitivity tubes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="built-in models and problems")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("codegen", help="regenerate model code from the SymPy definitions")
    p.add_argument("models", nargs="*", metavar="MODEL")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if the committed generated code is stale (writes nothing)")
    p.set_defaults(func=cmd_codegen)

    p = sub.add_parser("solve", help="solve a planning problem (JSON path or built-in name)")
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--mode", choices=["nominal", "robust", "zero_order"], default="robust")
    p.add_argument("--out", metavar="FILE")
    p.add_argument("--verbose", action="store_true", help="iteration log on stderr")
    p.add_argument("--max-iterations", type=int)
    p.add_argument("--qp-solver", help="osqp (default) or any installed qpsolvers backend")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("montecarlo", help="replay a solve result under perturbed parameters")
    p.add_argument("result", metavar="RESULT")
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--sampling", choices=["ellipsoid", "box", "grid"], default="ellipsoid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="FILE")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_montecarlo)

    p = sub.add_parser("sensitivity",
                       help="nominal simulation with Π, first-order and extended predictions "
                            "(eqs. 12, 20) against the perturbed truth")
    p.add_argument("problem", metavar="PROBLEM")
    p.add_argument("--perturb", action="append", metavar="v1,v2,...",
                   help="perturbed parameter vector (repeatable)")
    p.add_argument("--out", metavar="FILE")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("plot", help="plot results (solve or sensitivity JSON) to PNG")
    p.add_argument("result", metavar="RESULT", nargs="+",
                   help="one sensitivity report, or one or more solve results to overlay")
    p.add_argument("--montecarlo", action="append", metavar="MC",
                   help="Monte Carlo JSON of the n-th RESULT (repeatable, in order)")
    p.add_argument("-o", "--output", required=True, metavar="FIG.png")
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from sqp_robust.models import UnknownModelError
    from sqp_robust.problem import ProblemError

    try:
        return args.func(args)
    except (CLIError, ProblemError, UnknownModelError) as exc:
        if args.debug:
            raise
        print(f"sqp-robust {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"sqp-robust {args.command}: interrupted; no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
