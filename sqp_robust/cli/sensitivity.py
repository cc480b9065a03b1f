"""``sqp-robust sensitivity``: Π and the first-order and extended predictions (eqs. 12, 20)
against the perturbed truth."""

from __future__ import annotations

from sqp_robust.cli.errors import EXIT_OK, NumericalFailure, log, one_line
from sqp_robust.cli.inputs import parse_vector, user_model
from sqp_robust.cli.output import check_out, emit


def cmd_sensitivity(args) -> int:
    import numpy as np

    from sqp_robust.analysis.prediction import sensitivity_report
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.simulation.trajectory import SimulationError

    if args.out:
        check_out(args, args.out, inputs=(("PROBLEM", args.problem),))
    model, origin = user_model(args)
    problem = load_problem(args.problem, model=model, model_origin=origin)
    compiled = problem.compiled_model()
    perturbations = [parse_vector(text, compiled.n_p, "--perturb", compiled.parameter_names)
                     for text in (args.perturb or [])]
    from sqp_robust.solver.sanity import check_start

    check_start(problem, "nominal")          # a wrong-sign guard: one line, exit 2
    try:
        report = sensitivity_report(problem, perturbations)
    except (SimulationError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise NumericalFailure(f"the initial-guess plan of {problem.name}: "
                               f"{one_line(exc)}") from None
    emit(args, report.to_json(), args.out)
    for pert in report.perturbations:
        per_state = ", ".join(f"{name} {e['first_order']:.3g} / {e['extended']:.3g}"
                              for name, e in pert["max_error_by_state"].items())
        log(f"p = {pert['p']}: max error per state (first-order / extended): {per_state}")
    return EXIT_OK
