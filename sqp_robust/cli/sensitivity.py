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
    emit(args, report.to_json(), args.out, lambda: [])
    for line in guard_warnings(report):
        log(line)
    for line in summary_lines(report):
        log(line)
    return EXIT_OK


def guard_warnings(report) -> list[str]:
    """One line per planned switch of the initial guess that is not on its guard: the
    sensitivity of a switch the trajectory does not make is not eq. 13's."""
    return [f"sqp-robust sensitivity: warning: the initial guess of {report['problem']} does "
            f"not reach the guard of switch {j + 1} ({g['transition']}): g = {g['guard']:.4g} "
            f"at the planned switch, t = {g['t']:.4g} s; its jump of Π (eq. 13) and the "
            "switch-time prediction (eq. 15) are of a switch the plan does not make (give an "
            "initial_guess that ends on the guard, e.g. a solved plan's)"
            for j, g in enumerate(report.to_json().get("guards", [])) if not g["reached"]]


def _switch_text(j: int, tau: float, predicted, true) -> str:
    import math

    planned = f"planned {tau:.4f} s"
    if true is None or not math.isfinite(true):
        return f"switch {j + 1} not made by the perturbed system ({planned})"
    return f"switch {j + 1} at {true:.4f} s (predicted {predicted:.4f} s by eq. 15, {planned})"


def summary_lines(report) -> list[str]:
    """Per perturbation: the parameters by name, the switch times, and the max error per state
    away from the switch, near it on the truth's side of the predicted switch, and between the
    predicted and the true switch (where the extended prediction is in the other mode and
    differs by the reset's jump: analysis.prediction.switch_windows)."""
    data = report.to_json()
    names = data["parameters"]["names"]
    lines = []
    for pert in report.perturbations:
        params = ", ".join(f"{n} {v:g}" for n, v in zip(names, pert["p"]))
        switches = "; ".join(
            _switch_text(j, tau, pred, true) for j, (tau, pred, true) in enumerate(zip(
                data["switch_times"], pert["switch_times_predicted"],
                pert["switch_times_true"])))
        lines.append(f"p = ({params}): {switches or 'no switch'}; max error first-order / "
                     "extended prediction:")
        lines.append("  away from the switch: "
                     + _per_state(pert["max_error_away_from_switch_by_state"]))
        if pert.get("switch_mismatch"):
            gap = ", ".join(f"{1e3 * (hi - lo):.2g} ms" for lo, hi in pert["switch_mismatch"])
            lines.append("  near it, before the predicted or after the true switch (the "
                         "extended prediction on the truth's branch, eqs. 18–20): "
                         + _per_state(pert["max_error_near_switch_by_state"]))
            lines.append(f"  between the predicted and the true switch ({gap}: one side "
                         "switched, the other not — the error is the reset's jump): "
                         + _per_state(pert["max_error_switch_mismatch_by_state"]))
    return lines


def _per_state(errors: dict) -> str:
    return ", ".join(f"{name} {e['first_order']:.3g} / {e['extended']:.3g}"
                     for name, e in errors.items())
