"""Robust solves that do not need a hand-made initial guess: warm starts and continuation.

A robust solve from a cold start (a problem's own initial guess, far from any robust plan) may
fail or stall where the same solve warm-started from the nominal plan succeeds in a few
iterations.  :func:`solve_globalised` therefore runs

* ``strategy="auto"`` (default): the robust solve from the starting point; if it does not
  end ``solved`` — ``failed``, ``max_iterations`` or ``infeasible``: local infeasibility
  detected at the penalty cap from a starting point far from any robust plan says little
  about the problem (a user model, ``wheel_box_corner``, ended ``infeasible`` from its guess
  where the first-order plan meets every contact-robust row) — first, where the problem's
  tube is not the paper's first-order one, the first-order plan from the same starting
  point and the robust solve at s = 1 warm-started from it (:func:`from_first_order`); when
  that is not solved either, the
  *continuation*: the nominal problem first, then the uncertainty set scaled
  by s (Δp_max·s, and the initial-state set alike) for s → 1, each step warm-started from the
  last solution; a step that fails is halved (s between the last solved scale and the failed
  one), a step solved with effort is followed by one half-way to s = 1 (:func:`next_scale`),
  at most :data:`MAX_STAGES` stages in all.  A stage with a fallback after it (the direct
  solve, every stage but the last) ends as soon as it crawls — short steps that do not
  reduce the violation (:func:`~sqp_robust.solver.termination.stagnated`), not at the
  iteration limit;
* ``strategy="continuation"``: the continuation always (nominal, then s = 1, backing off);
* ``strategy="direct"``: the single solve.

A robust problem whose *nominal* problem is already infeasible ends ``infeasible`` at once;
one whose continuation stalls below s = 1 ends with the status of the failed step and says at
which scale.  Warm starts (:func:`decision_from_init`) accept any earlier result of the same
problem: a :class:`~sqp_robust.results.solve_result.SolveResult` or a result JSON dict.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional

import numpy as np

from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.results.solve_result import SolveResult, as_solve_result
from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES
from sqp_robust.solver.nlp import evaluate_plan
from sqp_robust.solver.records import announce, with_check_seconds
from sqp_robust.tubes.transversality import grazes, transversality_margins

STRATEGIES = ("auto", "continuation", "direct")
MAX_STAGES = 6             # solves of one continuation (nominal and every scale)


def with_uncertainty_scale(problem: Problem, scale: float) -> Problem:
    """The problem with its uncertainty sets scaled by ``scale`` (Δp_max·s, Δx₀·s)."""
    if scale == 1.0:
        return problem
    x0_delta = None if problem.x0_delta is None else problem.x0_delta * scale
    return replace(problem, delta_max=problem.delta_max * scale, x0_delta=x0_delta)


def decision_from_init(problem: Problem, init) -> np.ndarray:
    """z of an earlier result of the same problem (a SolveResult or a result JSON dict, read
    by :meth:`SolveResult.from_json` — the one parser of a result's plan).

    Raises :class:`~sqp_robust.problem.description.ProblemError` naming the field when the
    result is malformed or its plan does not fit the problem (other modes, interval counts
    or input sizes).
    """
    if not isinstance(init, (SolveResult, dict)):
        raise ProblemError("init", f"expected a SolveResult or a result JSON object, got "
                                   f"{type(init).__name__}")
    try:
        result = as_solve_result(init, problem)
    except ProblemError as exc:
        raise ProblemError(f"init.{exc.field}" if exc.field else "init", exc.detail) from None
    layout, theirs = plan_layout(problem), plan_layout(result.problem)
    if theirs.modes != layout.modes or theirs.intervals != layout.intervals \
            or theirs.n_u != layout.n_u:
        raise ProblemError("init", f"the result is of a plan with modes {list(theirs.modes)} "
                                   f"of {list(theirs.intervals)} intervals and {theirs.n_u} "
                                   f"inputs; problem {problem.name} plans {list(layout.modes)} "
                                   f"of {list(layout.intervals)} intervals and {layout.n_u}")
    z = np.asarray(result.z, dtype=float)
    check_init_within_bounds(problem, z)
    return z


INIT_SLACK = 1e-3      # relative: a solved plan may sit this far outside its bounds (QP tolerance)


class InitOutOfBounds(ProblemError):
    """A warm start whose δt or input lies outside the problem's bounds (``init.modes[i].dt``
    / ``init.modes[i].u``), or is not finite."""


def check_init_within_bounds(problem: Problem, z: np.ndarray) -> None:
    """A warm start is checked like a problem file's initial guess: every δt within the
    mode's dt_bounds and every input within its bounds (INIT_SLACK of slack), all finite;
    :class:`InitOutOfBounds` names the first one that is not."""
    inputs, dts = plan_layout(problem).unpack(z)
    names = problem.compiled_model().input_names
    for i, (spec, u, dt) in enumerate(zip(problem.modes, inputs, dts)):
        lo, hi = spec.dt_bounds
        if not (np.isfinite(dt) and lo - INIT_SLACK * lo <= dt <= hi + INIT_SLACK * hi):
            raise InitOutOfBounds(f"init.modes[{i}].dt", f"{dt:g} is outside the dt_bounds "
                                                         f"[{lo:g}, {hi:g}] of mode {spec.name}")
        for side, bound, outside in (
                ("below input_lower", spec.u_lower,
                 u < spec.u_lower - INIT_SLACK * np.maximum(1.0, np.abs(spec.u_lower))),
                ("above input_upper", spec.u_upper,
                 u > spec.u_upper + INIT_SLACK * np.maximum(1.0, np.abs(spec.u_upper)))):
            bad = np.argwhere(outside | ~np.isfinite(u))
            if bad.size:
                k, j = (int(v) for v in bad[0])
                what = f"is {side} {bound[j]:g}" if np.isfinite(u[k, j]) else "is not finite"
                raise InitOutOfBounds(f"init.modes[{i}].u", f"{u[k, j]:g} for input "
                                                            f"{names[j]} (interval {k}) {what}")


def grazing_switches(result: SolveResult) -> list[str]:
    """The planned switches of a robust plan that meet transversality only at ε = 0
    (:func:`sqp_robust.tubes.transversality.grazes`: ġ + ρ_ġ ≈ 0 or above, eq. 10), each as
    one phrase with its numbers; [] for a plan without sensitivities."""
    traj = result.trajectory
    if traj is None or not traj.modes or traj.modes[0].theta is None:
        return []
    out = []
    model = result.problem.compiled_model()
    margins = transversality_margins(model, traj, uncertainty_of(result.problem, model)[1])
    for j, (rate, rho) in enumerate(margins):
        if grazes(rate, rho):
            sw = traj.switches[j].transition
            out.append(f"{sw.source}->{sw.target} (ġ = {rate:.4g}, its tube ρ_ġ = {rho:.4g})")
    return out


def robust_stage(solver, scale: float, z0, callback=None, fallback: bool = False
                 ) -> SolveResult:
    """``solver.stage(scale, …, fallback)``, a ``solved`` end with a grazing switch reported
    as ``failed`` (issue 33: a stationary point is not a solution; the continuation then goes
    on as after any failed stage)."""
    began = time.perf_counter()
    # below s = 1 the plan only starts the next stage (termination.settled_for_warm_start)
    result = solver.stage(scale, z0, callback, fallback=fallback, warm_start=scale < 1.0)
    if result.status != "solved":
        return with_stage_seconds(result, began)
    grazing = grazing_switches(result)
    result = with_stage_seconds(result, began)
    if not grazing:
        return result
    return replace(result, status="failed",
                   message=f"not solved: the plan is stationary ({result.message}) but "
                           f"meets transversality (eq. 10) only at ε = 0 — a system of the "
                           f"uncertainty set grazes its guard at {', '.join(grazing)}")


def with_stage_seconds(result: SolveResult, began: float) -> SolveResult:
    """``result`` of a stage that began at ``began``: its solve time the stage's, the
    seconds outside its run (the stage's set-up, its grazing check) in its last record's
    ``check_time_s`` (issue 33, lever 5: every second of a solve in its records)."""
    total = time.perf_counter() - began
    return replace(result, solve_time_s=total,
                   history=with_check_seconds(result.history, total - result.solve_time_s))


def _combine(results: list[tuple[str, SolveResult]], final: SolveResult, started: float
             ) -> SolveResult:
    """The final result with the iterations, time and history of every stage."""
    stages = ", ".join(f"{label} {r.iterations} it ({r.status})" for label, r in results)
    history = tuple(h for _, r in results for h in r.history)
    return replace(final, iterations=sum(r.iterations for _, r in results),
                   solve_time_s=time.perf_counter() - started, history=history,
                   message=f"{final.message} [continuation: {stages}]")


def _robust_after_failed_nominal(solver, nominal: SolveResult, at_one: list) -> SolveResult:
    """What a robust command returns when the continuation's nominal stage fails: never the
    nominal plan (issue 34, item 6).  The last robust iterate at s = 1 (the direct solve's,
    with its own status unless the nominal stage ended worse than ``max_iterations``) when
    there is one, else the nominal stage's last iterate evaluated in the robust formulation
    (no robust iterations, the nominal stage's status); the message says which."""
    if at_one:
        robust = at_one[-1]
    else:
        try:
            robust = evaluate_plan(nominal.problem, solver.formulation, nominal.z)
        except NUMERICAL_FAILURES:       # not even simulated: no trajectory, no tubes
            robust = replace(nominal, formulation=solver.formulation, trajectory=None,
                             constraints=(), cost=float("nan"), max_violation=float("nan"))
    status = robust.status if at_one and nominal.status == "max_iterations" else nominal.status
    source = ("the direct robust solve's last iterate" if at_one else
              "the nominal stage's last iterate evaluated with the robust tubes")
    return replace(robust, status=status,
                   message=f"not solved: the continuation's nominal stage ended "
                           f"{nominal.status} ({nominal.message}); this is {source}, "
                           f"max violation {robust.max_violation:.3g}")


LADDER_FAST = 10           # a stage solved in at most this many iterations: s = 1 next
LADDER_FLOOR = 0.125       # no stage below this fraction of the uncertainty set


def descent_stop(scale: float, stage_index: int) -> Optional[str]:
    """Why the continuation does not run its stage ``stage_index`` (0: the first after the
    nominal one) at ``scale``, or None when it does (issue 33, item 2: the jumping leg's
    ladder went on to s = 0.0625 after four failed stages and crawled 65 iterations there).

    A stage below s = 1 only starts the next one, so it is worth its iterations only when a
    stage is left after it (the last stage runs at s = 1 or not at all), and only at
    s ≥ :data:`LADDER_FLOOR`: a plan robust to less than an eighth of the set says little
    about the set, and a solver that cannot reach s = 1 from there within the remaining
    stages gives the user no plan to use — the verdict (the largest s solved) is what is
    left to report, and it is known without that stage."""
    if scale >= 1.0:
        return None
    if stage_index >= MAX_STAGES - 2:
        return (f"no stage at s = {scale:.3g}, the continuation's stages are spent: its "
                f"plan would leave no stage for s = 1")
    if scale < LADDER_FLOOR:
        return (f"no stage at s = {scale:.3g}, below the ladder's floor {LADDER_FLOOR:g} "
                f"of the uncertainty set")
    return None


def halving_futile(failed: Optional[tuple], scale: float, violation: float) -> Optional[str]:
    """Why the ladder stops after a failed stage at ``scale`` that ended at ``violation``,
    or None: when the stage before it, at a larger scale from the same plan (``failed``:
    (its scale, its violation), None after a solved stage), stalled infeasible and no
    farther from feasible — a smaller set that the solver gets no closer to says that the set's size
    is not what stops it, and halving again costs a stage for the same verdict (issue 33,
    the jumping leg from its nominal plan at main 3437f91: s = 1 stalled at 3.3e-2, 0.5 at
    8.2e-2; its violated rows are the friction cone's at the liftoff, infeasible at every s:
    docs/notes/2026-12-25-jumping-leg-2.md)."""
    if failed is None or not (np.isfinite(violation) and np.isfinite(failed[1])):
        return None
    larger, before = failed
    if larger <= scale or before <= 0.0 or violation < before:
        return None
    return (f"halving the set did not help: the stage at s = {scale:.3g} stalled at violation "
            f"{violation:.3g}, the one at s = {larger:.3g} at {before:.3g} (from the same "
            f"plan): the set's size is not what stops the solve")


def next_scale(solved: float, iterations: int) -> float:
    """The uncertainty scale after a stage solved ``solved`` in ``iterations``: the full set
    when it came easily (≤ :data:`LADDER_FAST` iterations), else half-way to it."""
    return 1.0 if iterations <= LADDER_FAST else 0.5 * (1.0 + solved)


def continuation(solver, z0, callback=None, started: Optional[float] = None,
                 before: Optional[list] = None) -> SolveResult:
    """Nominal first, then the uncertainty scale s → 1 (see the module docstring).

    ``solver`` is the front door (:class:`~sqp_robust.solver.sqp.SQPSolver`): its
    ``nominal_stage(z0, callback)`` solves the nominal problem, its ``stage(scale, z0,
    callback)`` the robust one with the uncertainty set scaled — the same NLP and QP
    structure, updated (:meth:`~sqp_robust.solver.sqp.SQPSolver.update`).  ``before`` holds
    stages already run at s = 1 (label, result), counted in the totals.  A stage ending
    ``infeasible`` is trusted (the infeasibility detection of the SQP is local but the stage
    started from a solved smaller set); one ending ``failed`` or ``max_iterations`` is retried
    at half the scale step; one solved with effort is followed by a scale half-way to 1
    (:func:`next_scale`).  Every stage but the last stops early when it crawls.
    """
    started = time.perf_counter() if started is None else started
    stages = list(before or [])
    at_one = [r for label, r in stages if label != FIRST_ORDER]
    announce(callback, "continuation: the nominal plan first",
             f"the {stages[-1][0]} stage ended {stages[-1][1].status}" if stages else
             "strategy continuation")
    began = time.perf_counter()
    nominal = with_stage_seconds(solver.nominal_stage(z0, callback), began)
    stages.append(("nominal", nominal))
    if not nominal.success:
        return _combine(stages, _robust_after_failed_nominal(solver, nominal, at_one),
                        started)
    solved_scale, z, scale, stopped, failed = 0.0, nominal.z, 1.0, None, None
    for k in range(MAX_STAGES - 1):
        stopped = descent_stop(scale, k)
        if stopped is not None:
            announce(callback, "continuation: stopped", stopped, restarts=False)
            break
        announce(callback, f"continuation: uncertainty scale s = {scale:.3g}",
                 "warm-started from the nominal plan" if solved_scale == 0.0 else
                 f"warm-started from the plan at s = {solved_scale:.3g}")
        # a crawl ends a stage early while another stage may follow (termination.stagnated)
        stage = robust_stage(solver, scale, z, callback, fallback=k < MAX_STAGES - 2)
        stages.append((f"s={scale:.3g}", stage))
        if scale == 1.0:
            at_one.append(stage)
        if stage.success and scale == 1.0:
            return _combine(stages, stage, started)
        if stage.status == "infeasible":
            break
        if stage.success:
            solved_scale, z, scale = scale, stage.z, next_scale(scale, stage.iterations)
            failed = None
            continue
        stopped = halving_futile(failed, scale, stage.max_violation)
        if stopped is not None:
            announce(callback, "continuation: stopped", stopped, restarts=False)
            break
        failed, scale = (scale, stage.max_violation), 0.5 * (solved_scale + scale)
    final = at_one[-1]
    if stopped is not None:
        final = replace(final, message=f"{final.message}; the ladder stopped: {stopped}")
    if solved_scale > 0.0:
        final = replace(final, message=f"{final.message}; the continuation solved the "
                                       f"uncertainty scale {solved_scale:.3g} at most")
    elif stopped is not None:
        tried = ", ".join(dict.fromkeys(label[2:] for label, _ in stages
                                        if label.startswith("s=")))
        final = replace(final, message=f"{final.message}; the continuation solved no "
                                       f"uncertainty scale (s = {tried})")
    return _combine(stages, final, started)


def solve_globalised(solver, z0, callback=None) -> SolveResult:
    """One solve of ``solver`` (the front door) under its ``strategy``: ``auto``,
    ``continuation`` or ``direct`` (module docstring)."""
    started = time.perf_counter()
    if solver.formulation == "nominal":
        return solver.stage(1.0, z0, callback)
    if solver.strategy == "direct":
        return robust_stage(solver, 1.0, z0, callback)
    if solver.strategy == "continuation":
        return continuation(solver, z0, callback, started)
    direct = robust_stage(solver, 1.0, z0, callback, fallback=True)
    if direct.success:
        return direct
    stages = [("direct", direct)]
    warm = from_first_order(solver, z0, callback, stages)
    if warm is not None:
        return _combine(stages, warm, started)
    return continuation(solver, z0, callback, started, stages)


FIRST_ORDER = "first_order"    # the label of the first-order stage in a result's message


def from_first_order(solver, z0, callback, stages: list) -> Optional[SolveResult]:
    """After a failed direct solve: the first-order plan (the paper's tube, eqs. 6–7, from
    ``z0``), then the robust solve at s = 1 warm-started from it; the solved result, or None
    (the nominal continuation follows).  Each run goes to ``stages`` (its iterations count).
    Where the problem's tube is the first-order one already, nothing is run.

    Why (issue 33): the first-order plan meets most rows of the contact-robust tube, and the
    plan one solve away from it is in the robust plan's basin where the nominal plan may not
    be — ``wheel_box_corner``: direct 11 it (infeasible), first-order 14, s = 1 from it 5,
    where the nominal ladder took 34 + 18."""
    if solver.formulation != "robust" or solver.problem.tube_options.is_first_order:
        return None
    announce(callback, "continuation: the first-order plan first",
             f"the direct solve ended {stages[-1][1].status}")
    began = time.perf_counter()
    first = with_stage_seconds(solver.first_order_stage(z0, callback), began)
    stages.append((FIRST_ORDER, first))
    if not first.success:
        return None
    announce(callback, "continuation: uncertainty scale s = 1",
             "warm-started from the first-order plan")
    stage = robust_stage(solver, 1.0, first.z, callback, fallback=True)
    stages.append(("s=1", stage))
    return stage if stage.success else None


def check_strategy(strategy: str) -> str:
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    return strategy


__all__ = ["STRATEGIES", "MAX_STAGES", "with_uncertainty_scale", "decision_from_init",
           "continuation", "solve_globalised", "check_strategy", "robust_stage",
           "grazing_switches", "next_scale", "from_first_order", "descent_stop",
           "LADDER_FLOOR", "halving_futile"]
