"""Scenario refinement driven by the worst-case search (``"tube": {"scenarios": true}``,
``sqp-robust solve --refine``; issue 23).

:func:`scenario_verifier` is the verifier of :func:`sqp_robust.solver.refinement.
solve_with_scenarios`: :func:`~sqp_robust.analysis.verify.verify` on the plan, and each
failing constraint's worst θ as a new :class:`~sqp_robust.tubes.scenarios.Scenario`
(:func:`new_scenarios`).  :func:`solve_refined` is :func:`sqp_robust.solver.api.solve` with
scenario refinement on.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

from sqp_robust.analysis.verify import DEFAULT_BUDGET, verify
from sqp_robust.analysis.verify_report import VerifyResult
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.solver.api import solve
from sqp_robust.tubes.scenarios import Scenario, ScenarioRound, evaluate_scenarios

SCENARIO_TARGET = 0.01         # tube radii: the true margin a scenario row asks for at θ_s


def new_scenarios(result, report: VerifyResult, target: float = SCENARIO_TARGET
                  ) -> list[Scenario]:
    """A scenario for every checked constraint that fails in ``report``, at its worst θ, with
    offset b_s = max(0, planned − true) + target·scale: how far the planned schedule at θ_s
    (the scenario row's model) overestimates the true margin there, so that the row asks for
    the true margin the plan lacks and ``target`` tube radii more (without that margin the
    refined plan's rows are active at θ_s and a search finds its neighbours a hair below
    zero, round after round).  A missed contact has no constraint row and gives none."""
    problem = result.problem
    model = problem.compiled_model()
    layout, (_, uncertainty) = plan_layout(problem), uncertainty_of(problem, model)
    out = []
    for w in report.constraints[:-1]:                       # the last column: the contact
        if not w.failed:
            continue
        s = Scenario(w.theta, w.mode, w.constraint)
        rows = evaluate_scenarios(model, layout, problem.x0, [s], result.z, uncertainty,
                                  result.gains)
        planned = min(float(r.value.min()) for r in rows)
        out.append(dataclasses.replace(s, offset=max(0.0, planned - w.margin)
                                       + target * w.scale))
    return out


def scenario_verifier(budget: int = DEFAULT_BUDGET, workers=1, seed: Optional[int] = 0,
                      options: Optional[IntegratorOptions] = None,
                      target: float = SCENARIO_TARGET, log=None):
    """The verifier of scenario refinement (:func:`sqp_robust.solver.refinement.
    solve_with_scenarios`): :func:`~sqp_robust.analysis.verify.verify` on the plan, its
    failing worst cases as new scenarios (:func:`new_scenarios`), and a log entry; ``log``
    gets the summary line."""
    def check(result, scenarios) -> ScenarioRound:
        report = verify(None, result, budget=budget, workers=workers, seed=seed,
                        options=options)
        if log is not None:
            log(report.summary())
        w = report.worst
        entry = {"verdict": report.verdict, "worst_margin": w.margin,
                 "worst_constraint": f"{w.mode}.{w.constraint}", "theta_worst": w.theta.tolist(),
                 "replays": report.replays, "replays_to_failure": report.replays_to_failure,
                 "verify_time_s": report.time_s}
        return ScenarioRound(report.falsified, tuple(new_scenarios(result, report, target)),
                             entry)
    return check


def solve_refined(problem, formulation: str = "robust", budget: int = DEFAULT_BUDGET,
                  workers=1, log=None, **solve_options):
    """:func:`~sqp_robust.solver.api.solve` with scenario refinement (``tube.scenarios``
    switched on), each round verified by :func:`scenario_verifier` with ``budget`` replays."""
    problem = load_problem(problem)
    problem = dataclasses.replace(problem, tube_options=dataclasses.replace(
        problem.tube_options, scenarios=True))
    return solve(problem, formulation, verifier=scenario_verifier(budget, workers, log=log),
                 **solve_options)
