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
    if changes:
        problem = problem.with_solver(**changes)
    if args.refine:
        problem = replace(problem, tube_options=replace(problem.tube_options, scenarios=True))
    verifier = None
    if problem.tube_options.scenarios:
        from sqp_robust.analysis.refinement import scenario_verifier

        verifier = scenario_verifier(log=None if args.quiet else log)
    from sqp_robust.solver.progress import IterationLog, progress_line

    init = init_plan(args, problem) if args.init else None
    callback = None if args.quiet else (IterationLog() if args.verbose else
                                        progress_line(f"{problem.name} [{args.formulation}]"))
    result = solve(problem, args.formulation, callback=callback,
                   init=init, strategy=args.strategy, verifier=verifier)
    if model is not None:             # so that a replay can insist on the same model file
        result = replace(result, model_file=str(Path(args.model_file).resolve()),
                         model_code_sha1=getattr(model.module, "SOURCE_SHA1", None))
    emit(args, result.to_json(), args.out)
    log(f"{problem.name} [{args.formulation}]: {result.status} — {result.message}; cost "
        f"{result.cost:.6g}, {result.iterations} iterations, {result.solve_time_s:.3f} s")
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED
