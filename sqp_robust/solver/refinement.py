"""Scenario refinement (issue 23): solve; search the uncertainty set for the plan's worst case
on the true hybrid system; make each failing worst case a scenario row
(:mod:`sqp_robust.tubes.scenarios`); re-solve warm-started; repeat until the search finds no
violation (or ``rounds`` re-solves).

The search is injected: ``verifier(result, scenarios) -> ScenarioRound`` — in practice
:func:`sqp_robust.analysis.refinement.scenario_verifier` (the worst-case search of
``sqp-robust verify``), so that the solver does not depend on the analysis layer.  The
second-order back-off β of the first solve (if any) stays imposed, frozen.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Optional

from sqp_robust.solver.records import announce
from sqp_robust.tubes.scenarios import ScenarioRound

ROUNDS = 5


def solve_with_scenarios(problem, formulation: str, first, verifier: Callable[..., ScenarioRound],
                         rounds: int = ROUNDS, callback: Optional[Callable] = None):
    """Refine the solved plan ``first`` (a :class:`~sqp_robust.results.SolveResult`) with
    scenario rows until ``verifier`` finds no violation.  The result carries the scenarios
    (``scenarios``) and one log entry per verification (``scenario_rounds``); its solve time
    and iterations are the totals, the searches included."""
    from sqp_robust.solver.iteration import SQPIteration

    start = time.perf_counter()
    result, scenarios, log, iterations = first, [], [], first.iterations
    for r in range(rounds + 1):
        if result.status != "solved":
            log.append({"round": r, "status": result.status, "skipped": "plan not solved"})
            break
        outcome = verifier(result, tuple(scenarios))
        log.append({"round": r, "cost": result.cost, "scenarios": len(scenarios),
                    "falsified": outcome.falsified, "added": len(outcome.new), **outcome.entry})
        if not outcome.falsified or not outcome.new or r == rounds:
            break
        scenarios += outcome.new
        announce(callback, f"scenario refinement round {r + 1}",
                 f"verify found {len(outcome.new)} violating parameter vector(s); "
                 f"{len(scenarios)} scenario rows now")
        result = SQPIteration(problem, formulation, backoff=first.backoff,
                              scenarios=scenarios).iterate(result.z, callback)
        iterations += result.iterations
    return dataclasses.replace(result, solve_time_s=first.solve_time_s + time.perf_counter()
                               - start, iterations=iterations, backoff=first.backoff,
                               backoff_upper=first.backoff_upper,
                               backoff_rounds=first.backoff_rounds, scenarios=tuple(scenarios),
                               scenario_rounds=tuple(log))
