"""The tube check of a solved robust plan: is its back-off what the true system needs there?

The contact-robust plan imposes c − ρ_c − β ≥ 0 (eqs. 6–7 with the second-order back-off β
of :mod:`~sqp_robust.solver.backoff`).  β is computed inside the iteration from a stencil
of replays at half the set's size (a secant curvature), and checked at the plan itself only
when the iteration converges; a run that ends otherwise (a stationary point, a failed line
search accepted as solved) keeps the β of an earlier iterate.  And a quadratic model of the
constraint in p is not conservative when the higher-order terms matter (a spring's phase
under ±10 % stiffness and mass over a 0.4 s stance: issue 33's ``spring_leg_hopper_wide``).

So a solved plan is checked once more, independently of the iteration's record: one
accurate replay (error-controlled, on the stencil's fine grid, not the plan's) of the
stencil *and* of the stencil's directions on the boundary of the set
(:func:`~sqp_robust.solver.backoff.boundary_samples`), giving per check point the required

    β_req = max(c₀ − ρ̃ − min_k c(s_k),  c₀ − ρ̃ − min_{‖s‖≤1} (c₀ + g·s + ½ sᵀĤs))

(ρ̃ = ‖g‖, g and Ĥ from the stencil's central differences): a boundary sample below the
first-order tube, and the quadratic model's exact minimum over the set.  Where a boundary
sample of the true system violates a checked constraint, c(s_k) < 0 by more than
``TOLERANCE`` of the tube ρ + β_req at a row's point (on the fine grid, mapped onto the row
kinds' points as β is), the tube is measurably non-conservative — evidence from the true
system, not from a model of it: the plan is re-solved, warm-started, its β schedule starting from β_req and
taking the boundary samples into every update as the plan moves (β only grows), and checked
again, at most ``ROUNDS`` times.  A plan that passes is returned unchanged, its result
exactly as before (the built-in problems: their costs, iteration counts and JSON are those
without the check).  Otherwise every check is logged in the result's ``second_order``
(``"check": "tube"``, with the shortfall ``excess`` and where it is) and the message says
what was done.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.solver.backoff import tube_check_bounds
from sqp_robust.solver.records import announce, with_check_seconds
from sqp_robust.tubes.kinds import row_kind

ROUNDS = 3
TOLERANCE = 0.05          # of the row's tube ρ + β: what "measurably" means
CHECK_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class TubeCheck:
    """One check: ``required`` β_req per row block, the largest violation ``excess`` of a
    boundary sample relative to the row's tube ρ + β_req, and where it is."""

    required: dict
    excess: float
    where: str
    missed: tuple = ()       # scaled offsets s of samples that miss a planned switch

    @property
    def passed(self) -> bool:
        return self.excess <= TOLERANCE


def check_tube(structure, constraints, imposed: Optional[dict], problem, z,
               replays=None) -> TubeCheck:
    """The check of the plan z (its ``constraints`` evaluated at z) against the row
    ``structure`` of its NLP (:func:`sqp_robust.solver.nlp.row_structure`); ``replays``:
    the solver's :class:`~.backoff.StencilReplays` (the replay of z, when it has it)."""
    required, violation, missed = tube_check_bounds(problem, z, structure.blocks,
                                                    structure.context, replays=replays)
    by_key = {(c.mode_index, c.name, c.kind): c for c in constraints}
    scale = problem.tube_options.radius_scale
    excess, where = 0.0, ""
    for block in structure.blocks:
        if not block.tightened or block.key not in violation or block.key not in by_key:
            continue
        c = by_key[block.key]
        s = scale if row_kind(block.kind).scales_radius else 1.0
        tube = s * c.radius + required[block.key]
        # a tube of ~0 (a row where Δp does not act) is measured against the replay's
        # accuracy, not against 0
        floor = 1e-6 * (1.0 + float(np.max(np.abs(c.value))))
        shortfall = float(np.max(violation[block.key] / np.maximum(tube, floor)))
        if shortfall > excess:
            excess = shortfall
            where = f"{problem.mode_names[block.mode_index]}.{block.name} ({block.kind})"
    return TubeCheck(required, excess, where, missed)


def applies(solver, result) -> bool:
    """Whether a solved plan of ``solver`` gets the tube check: a robust formulation with the
    second-order back-off updated by the iteration (not fixed by the caller), checked
    constraints, and a solved plan."""
    problem = solver.problem
    checked = any(c.tightened and c.failure for c in problem.constraints)
    return (problem.tube_options.second_order and solver.formulation != "nominal"
            and bool(np.any(problem.delta_max > 0))
            and not solver.fixed_backoff and checked and result.success
            and result.trajectory is not None)


def checked_tube(solver, result, callback=None):
    """``result`` after the tube check (module docstring): unchanged when the check passes,
    else re-solved with the required β until it passes (at most ``ROUNDS`` re-solves).  The
    result's iterations and solve time are the totals, its history every run's records (each
    check's seconds, with the set-up of the re-solve it starts, in ``check_time_s`` of the
    last record before it); its ``second_order`` log has one entry per check; its message
    says what was done."""
    if not applies(solver, result):
        return result
    start = time.perf_counter()
    problem, structure = solver.problem, solver.nlp.structure
    first, log, iterations, current = result, list(result.backoff_rounds), result.iterations, result
    # every record of every run, the checks' seconds on the last record of the run they
    # check (issue 33, lever 5: every second of the solve in its records)
    history = list(result.history)
    for r in range(ROUNDS + 1):
        checking = time.perf_counter()
        try:
            check = check_tube(structure, current.constraints, current.backoff, problem,
                               current.z, getattr(solver, "stencil_replays", None))
        except CHECK_ERRORS as exc:
            log.append({"check": "tube", "round": len(log), "iteration": iterations,
                        "skipped": f"replay: {exc}"})
            break
        finally:
            history = list(with_check_seconds(history, time.perf_counter() - checking))
        if check.missed and (r == ROUNDS or not _crossing_rows(structure)):
            return dataclasses.replace(_missed_switch(current, check, iterations, log),
                                       history=tuple(history), solve_time_s=_total(first, start))
        if check.passed and not check.missed and r == 0:
            # nothing to do: the plan as the solve left it (its check's seconds recorded)
            return dataclasses.replace(result, history=tuple(history),
                                       solve_time_s=_total(first, start))
        imposed = current.backoff or {}
        redo = (not check.passed or bool(check.missed)) and r < ROUNDS
        log.append({"check": "tube", "round": len(log), "iteration": iterations,
                    "cost": current.cost, "excess": check.excess, "where": check.where,
                    "max_backoff": max((float(np.max(v)) for v in check.required.values()),
                                       default=0.0),
                    "change": max((float(np.max(v - imposed.get(k, 0.0)))
                                   for k, v in check.required.items()), default=0.0),
                    "applied": redo,
                    **({"missed_switch": [list(s) for s in check.missed]} if check.missed
                       else {})})
        if not redo:
            break
        announce(callback, f"tube check round {r + 1}",
                 f"{len(check.missed)} sample(s) of the set miss a planned switch; re-solving "
                 f"with the guard-crossing back-off the samples ask for" if check.missed else
                 f"a boundary sample violates {check.where} by {check.excess:.0%} of its "
                 f"tube; re-solving with the back-off the samples ask for")
        building = time.perf_counter()
        checked = _checked_iteration(problem, solver.formulation, check.required,
                                     solver.nlp.scenarios)
        history = list(with_check_seconds(history, time.perf_counter() - building))
        nxt = checked.iterate(current.z, callback)
        iterations += nxt.iterations
        history.extend(nxt.history)
        current = nxt
        if not nxt.success:
            break
    return _re_solved(first, current, log, iterations, tuple(history), _total(first, start))


def _re_solved(first, current, log: list, iterations: int, history: tuple, total: float):
    """The result of a tube check that re-solved (or was skipped): the last run's plan with
    the totals, every run's records and a message saying what was done."""
    rounds = sum(1 for e in log[len(first.backoff_rounds):] if e.get("applied"))
    if not rounds:
        return dataclasses.replace(first, backoff_rounds=tuple(log), history=history,
                                   solve_time_s=total)
    last, entry = log[-1], log[len(first.backoff_rounds)]
    if entry.get("missed_switch"):
        found = (f"{len(entry['missed_switch'])} sample(s) of the uncertainty set missed a "
                 f"planned switch at the solved plan")
    else:
        found = (f"a boundary sample of the uncertainty set violated {entry['where']} at the "
                 f"solved plan by {entry['excess']:.0%} of its tube")
    note = (f"; tube check: {found}, re-solved with the back-off the boundary samples ask "
            f"for {rounds} time(s)")
    if last.get("excess", 0.0) > TOLERANCE:
        note += f"; still violated by {last['excess']:.0%} of the tube at {last['where']}"
    return dataclasses.replace(current, message=current.message + note,
                               iterations=iterations, history=history,
                               solve_time_s=total,
                               backoff_rounds=tuple(log), backoff_upper=first.backoff_upper)


def _total(first, start: float) -> float:
    """The solve's seconds: the first run's and everything since the check began."""
    return first.solve_time_s + time.perf_counter() - start


def _crossing_rows(structure) -> bool:
    """Whether the NLP has guard-crossing rows (:mod:`sqp_robust.tubes.guard_crossing`),
    whose back-off from the samples can make a missed switch happen."""
    return any(b.kind == "crossing" for b in structure.blocks)


def _missed_switch(result, check: TubeCheck, iterations: int, log: list):
    """A plan whose replay at a sample of the set never makes its planned switches is not
    robust to the set, whatever its tubes say: ``failed``, and the message says where."""
    log.append({"check": "tube", "round": len(log), "iteration": iterations,
                "missed_switch": [list(s) for s in check.missed]})
    s = ", ".join(f"{v:+.2f}" for v in check.missed[0])
    return dataclasses.replace(
        result, status="failed", iterations=iterations, backoff_rounds=tuple(log),
        message=(f"{result.message}; tube check: {len(check.missed)} sample(s) of the "
                 f"uncertainty set (e.g. s = ({s}), p = p_n + s·Δp) never make the planned "
                 "switches in the accurate replay (a missed contact, which no back-off "
                 "mends): the plan is not robust to its set"))


def _checked_iteration(problem, formulation: str, seed: dict, scenarios):
    """An SQP run whose β schedule starts from ``seed`` (imposed from the first iterate) and
    takes the boundary samples into every update, so that β follows the plan as it moves."""
    from sqp_robust.solver.iteration import SQPIteration

    class Checked(SQPIteration):
        def begin(self, data=None):
            state = super().begin(data)
            if state.schedule is not None:
                state.schedule.boundary = True
                state.schedule.beta = dict(seed)
                state.data = state.data.with_backoff(seed)
            return state

    return Checked(problem, formulation, None, scenarios)
