"""Reading a command's inputs: JSON files, vectors, ``--model-file``, ``--init``, the replay
options and the worker backend; size and memory limits."""

from __future__ import annotations

import math
import os
import re
from contextlib import contextmanager
from typing import Optional

from sqp_robust.cli.errors import CLIError, log, one_line
from sqp_robust.common.io import (
    MAX_JSON_DEPTH,
    MAX_RESULT_BYTES,
    JSONInputError,
    json_depth,
    read_json,
    size_text,
)


def read_input(path: str, what: str) -> dict:
    try:
        data = read_json(path, what, MAX_RESULT_BYTES)
    except JSONInputError as exc:
        raise CLIError(f"{what}: {exc}") from None
    if not isinstance(data, dict):
        from sqp_robust.problem.fields import kind_of

        raise CLIError(f"{what}: {path} must hold a JSON object, not {kind_of(data)}")
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise CLIError(f"{what}: {path} is nested more than {MAX_JSON_DEPTH} levels deep; the "
                       "files of sqp-robust are at most 8 deep (not one of its outputs?)")
    return data


def parse_vector(text: str, n: int, what: str, names) -> list[float]:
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


def user_model(args):
    """The compiled model of ``--model-file`` (None without it)."""
    path = getattr(args, "model_file", None)
    if not path:
        return None, "the given model"
    from sqp_robust.compiled.usermodel import load_model_file

    return load_model_file(path), f"--model-file {path}"


def result_of_file(data: dict, path: str, model, origin: str):
    """The :class:`~sqp_robust.results.solve_result.SolveResult` of a result file, validated:
    its ``problem_definition`` first (errors name that field), then its plan against it."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.problem.schema import problem_from_dict
    from sqp_robust.results.compat import upgrade_result_keys
    from sqp_robust.results.result_json import result_kind
    from sqp_robust.results.solve_result import SolveResult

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
        return SolveResult.from_json(data, model=problem.model_override)
    except ProblemError as exc:
        raise CLIError(f"RESULT: {path}: {exc}") from None


def solved_result(args, command: str):
    """(the :class:`~sqp_robust.results.solve_result.SolveResult` of ``RESULT``, the compiled
    model of ``--model-file`` or None): a result solved with a model file needs it again, and
    a model file that differs from the one the plan was solved with is said once."""
    data = read_input(args.result, "RESULT")
    model, origin = user_model(args)
    if model is None and data.get("model_file"):
        raise CLIError(f"RESULT: {args.result} was solved with the model file "
                       f"{data['model_file']}; pass --model-file PATH")
    result = result_of_file(data, args.result, model, origin)
    if model is not None and result.model_code_sha1 not in (
            None, getattr(model.module, "SOURCE_SHA1", None)):
        log(f"sqp-robust {command}: warning: model {model.name} of {args.model_file} differs "
            "from the one the result was solved with (replaying the plan on it anyway)")
    return result, model


def within_limits(check, *what) -> None:
    """A size limit (sqp_robust.common.limits) as one line, exit 2; ``--force`` skips it."""
    from sqp_robust.common.limits import LimitError

    try:
        check(*what)
    except LimitError as exc:
        raise CLIError(str(exc)) from None


def physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def init_plan(args, problem) -> dict:
    """The result JSON of ``--init`` (a solve result whose plan fits the problem)."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.results.result_json import result_kind
    from sqp_robust.solver.globalisation import InitOutOfBounds, decision_from_init

    data = read_input(args.init, "--init")
    kind = result_kind(data)
    if kind != "a solve result":
        raise CLIError(f"--init: {args.init} is {kind}, not a result of `sqp-robust solve`")
    try:
        decision_from_init(problem, data)
    except InitOutOfBounds as exc:
        raise CLIError(f"--init: {args.init}: {exc.field.removeprefix('init.')}: "
                       f"{exc.detail} of problem {problem.name}") from None
    except ProblemError as exc:
        if re.fullmatch(r"init\.modes\[\d+\]\.(dt|u)(\[\d+\])*", exc.field):
            raise CLIError(f"--init: {args.init}: {exc.field.removeprefix('init.')}: "
                           f"{exc.detail}") from None
        raise CLIError(f"--init: {args.init} does not fit problem {problem.name}: "
                       f"{exc}") from None
    return data


def check_backend(args) -> None:
    """Before any work: --chunk-size, --workers and the form of --scheduler's address
    (whether a scheduler answers there is found out by :func:`backend`)."""
    from sqp_robust.common.parallel import worker_count
    from sqp_robust.common.scheduler import SchedulerError, scheduler_address

    if getattr(args, "chunk_size", None) is not None and args.chunk_size < 1:
        raise CLIError(f"--chunk-size must be at least 1, got {args.chunk_size}")
    if args.scheduler is not None:
        if args.workers != 1:
            raise CLIError("--workers and --scheduler exclude each other (the cluster's "
                           "workers run the chunks)")
        try:
            scheduler_address(args.scheduler)
        except SchedulerError as exc:
            raise CLIError(str(exc)) from None
        return
    try:
        worker_count(args.workers)
    except ValueError:
        raise CLIError(f"--workers must be a positive integer or -1 (every core), got "
                       f"{args.workers}") from None


@contextmanager
def backend(args, tasks: Optional[int] = None):
    """The ``workers`` argument of --workers N / --scheduler ADDRESS (closed on exit).  A
    pool is never larger than this machine's CPUs, nor than the ``tasks`` if known (said
    once on stderr); a cluster's own log records are silenced (the outcome is one line)."""
    from sqp_robust.common.parallel import BackendError, DaskMap, usable_cpus, worker_count
    from sqp_robust.common.scheduler import silence_dask_logs

    check_backend(args)
    if args.scheduler is not None:
        if not args.debug:
            silence_dask_logs()
        try:
            mapper = DaskMap(args.scheduler)
        except BackendError as exc:
            raise CLIError(one_line(exc)) from None
        with mapper:
            yield mapper
        return
    requested = worker_count(args.workers)
    cpus = usable_cpus()
    pool = max(1, min(requested, cpus, tasks if tasks else requested))
    if pool < requested and args.workers != -1:
        unit = "points" if args.command == "sweep" else "chunks"
        limits = f"{cpus} CPUs here" + (f", {tasks} {unit} to run" if tasks else "")
        log(f"sqp-robust {args.command}: note: --workers {args.workers}: using {pool} worker "
            f"process{'es' if pool > 1 else ''} ({limits})")
    yield pool


def check_tolerances(rtol: float, atol: float, rtol_option: str = "--rtol") -> None:
    """--rtol and --atol (given or derived): positive finite numbers, named as the options
    (not as IntegratorOptions' fields)."""
    for name, value in ((rtol_option, rtol), ("--atol", atol)):
        if not (value > 0 and math.isfinite(value)):
            raise CLIError(f"{name} must be positive and finite, got {value:g}")


def integrator_options(args):
    from sqp_robust.replays.options import IntegratorOptions

    rtol = args.rtol if args.rtol is not None else (args.tolerance or 1e-8)
    atol = args.atol if args.atol is not None else rtol / 10
    check_tolerances(rtol, atol, "--tolerance" if args.rtol is None and args.tolerance
                     else "--rtol")
    if args.traces < 0:
        raise CLIError(f"--traces must be non-negative, got {args.traces}")
    return IntegratorOptions(args.integrator, rtol, atol)


def check_memory(problem, samples: int, chunk_size: int, option: str = "") -> None:
    """Refuse a run whose chunk replay plus failure list would not fit in memory."""
    compiled = problem.compiled_model()
    steps = sum(m.intervals for m in problem.modes) * problem.substeps
    checks = sum(1 for c in problem.constraints if c.failure)
    per_chunk = 8.0 * min(samples, chunk_size) * (steps + 1) * (2 * compiled.n_x + 2 + checks)
    failures = 8.0 * samples * (compiled.n_p + compiled.n_x + 6)
    estimate = 1.5 * (per_chunk + failures)
    memory = physical_memory()
    if estimate > 0.8 * memory:
        raise CLIError(f"{option or f'--samples {samples}'}: the replay would need about "
                       f"{size_text(estimate)} of memory and this machine has "
                       f"{size_text(memory)}; use fewer samples")
