"""``sqp-robust solve``: solve a planning problem; the result JSON to stdout or ``--out``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from sqp_robust.cli.errors import EXIT_NOT_CONVERGED, EXIT_OK, CLIError, log
from sqp_robust.cli.inputs import init_plan, user_model, within_limits
from sqp_robust.cli.output import check_out, emit


def cmd_solve(args) -> int:
    from sqp_robust.common.limits import check_solve_size
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.problem.schema import check_qp_solver
    from sqp_robust.solver.api import solve

    if args.max_iterations is not None and args.max_iterations < 1:
        raise CLIError(f"--max-iterations must be at least 1, got {args.max_iterations}")
    if args.out:
        check_out(args, args.out, inputs=(("PROBLEM", args.problem), ("--init", args.init)))
    model, origin = user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    if not args.force:
        within_limits(check_solve_size, problem, args.formulation)
    changes = {}
    if args.max_iterations is not None:
        changes["max_iterations"] = args.max_iterations
    if args.qp_solver:
        changes["qp_solver"] = check_qp_solver(args.qp_solver, "--qp-solver")
    if args.globalisation:
        changes["globalisation"] = args.globalisation
    if changes:
        problem = problem.with_solver(**changes)
    if args.refine:
        problem = replace(problem, tube_options=replace(problem.tube_options, scenarios=True))
    verifier = None
    if problem.tube_options.scenarios and not _uncertain(problem):
        log(f"sqp-robust solve: note: {'--refine' if args.refine else 'tube.scenarios'}: "
            f"problem {problem.name} has no uncertainty (every half-width is 0), so no "
            "scenario can fail; solving without scenario refinement")
        problem = replace(problem, tube_options=replace(problem.tube_options, scenarios=False))
    if problem.tube_options.scenarios:
        from sqp_robust.analysis.refinement import scenario_verifier

        verifier = scenario_verifier(log=None if args.quiet else log)
    from sqp_robust.solver.progress import IterationLog, progress_line

    init = init_plan(args, problem) if args.init else None
    callbacks = [] if args.quiet else [IterationLog() if args.verbose else
                                       progress_line(f"{problem.name} [{args.formulation}]")]
    result = solve(problem, args.formulation, callbacks=callbacks,
                   init=init, strategy=args.strategy, verifier=verifier)
    if model is not None:             # so that a replay can insist on the same model file
        result = replace(result, model_file=str(Path(args.model_file).resolve()),
                         model_code_sha1=getattr(model.module, "SOURCE_SHA1", None))
    emit(args, result.to_json(), args.out, lambda: plan_summary(result))
    log(f"{problem.name} [{args.formulation}]: {result.status} — {result.message}; cost "
        f"{result.cost:.6g}, {result.iterations} iterations, {result.solve_time_s:.3f} s")
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED


def _uncertain(problem) -> bool:
    """Whether the problem's uncertainty set (Δp_max and x₀'s half-widths) is more than a
    point: what scenario refinement searches."""
    import numpy as np

    widths = [problem.delta_max] + ([problem.x0_delta] if problem.x0_delta is not None else [])
    return bool(any(np.any(np.asarray(w, dtype=float) > 0) for w in widths))


def plan_summary(result) -> list[str]:
    """What a terminal shows instead of the result JSON: each mode's duration and steps, and
    the smallest value of every constraint (and of c − ρ_c where the solve tightened it),
    with its unit from the model."""
    from sqp_robust.models import units_of

    problem = result.problem
    units = units_of(problem.compiled_model())
    inputs, dts = result.inputs_and_dts()
    modes = ", ".join(f"{m.name} {len(u)} × {1e3 * dt:.3g} ms = {len(u) * dt:.4g} s"
                      for m, u, dt in zip(problem.modes, inputs, dts))
    horizon = sum(len(u) * dt for u, dt in zip(inputs, dts))
    tightened = {(c.mode, c.name) for c in problem.constraints if c.tightened and result.robust}
    values = []
    for c in result.constraints:
        if c.kind != "constraint":
            continue
        unit = f" {units[c.name]}" if c.name in units else ""
        text = f"{c.mode} {c.name} {float(c.value.min()):.4g}{unit}"
        if (c.mode, c.name) in tightened:
            text += f" (c − ρ_c {float((c.value - c.radius).min()):.4g}{unit})"
        values.append(text)
    lines = [f"plan: {modes} (horizon {horizon:.4g} s)"]
    if values:
        lines.append("smallest constraint value: " + ", ".join(values))
    return lines
