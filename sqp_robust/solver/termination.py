"""How one SQP run ends: every reason, the status it gives and its message, in one place.

The loop of :mod:`~sqp_robust.solver.iteration` stops for a *reason*; :func:`termination`
turns it into the result's ``status`` and ``message`` (the only place a status is set), and
:func:`stationary`, :func:`violation_stalled` and :func:`failed_search_reason` are the tests
that decide the reasons beyond convergence and the iteration limit.  Pure functions of the
run's records, its last direction and the solver options.
"""

from __future__ import annotations


PENALTY_CAP = 1e8          # the ℓ1 penalty is not raised beyond this within one direction
STATIONARY_WINDOW = 3      # iterations of a feasible, unchanging cost that count as converged
STATIONARY_COST = 1e-7     # … relative cost change below this, with the step below 1e3·tol
INFEASIBLE_WINDOW = 4      # iterations over which a stalled violation means local infeasibility
INFEASIBLE_PROGRESS = 5e-2  # … when it fell by less than this fraction, at the penalty cap
STATIONARY_REMAINING = 1.0   # exact_stationary: the tail's estimated rest ≤ this × tolerance
STAGNATION_WINDOW = 3      # iterations of short steps without progress that count as a crawl
STAGNATION_ALPHA = 0.25    # … every line-search step at most this
STAGNATION_PROGRESS = 0.5  # … and the violation not below this fraction of where it was
CRAWL_ALPHA = 1e-2         # a feasible crawl: every step of the window at most this …
CRAWL_COST = 1e-3          # … and the cost down by less than this fraction over it
WARM_START_STOP = True     # an intermediate stage ends at its first stationary window
WARM_START_NEAR = True     # … or where its cost settled while its violation is still small
WARM_START_VIOLATION = 5e-4  # … at most this (the next stage's rows move by more)
WARM_START_COST = 1e-5     # … and its cost unchanged to this (relative) over the window
KKT_TOLERANCE = 1e-8       # solver.stop "kkt": the QP's KKT measure (scaled cost) below this

# the reasons a run ends, and the status each gives
STATUS_OF_REASON = {
    "converged": "solved", "stalled_feasible": "solved", "stationary": "solved",
    "iteration_limit": "max_iterations", "qp_failed": "failed", "line_search": "failed",
    "inconsistent": "infeasible", "stalled_infeasible": "infeasible", "numerical": "failed",
    "initial_guess": "failed", "stagnated": "failed", "crawled_feasible": "failed",
    "settled_for_warm_start": "solved", "settled_near_feasible": "solved",
    "zero_step_infeasible": "failed"}


def termination(reason: str, iteration: int, values, options, detail: str = "",
                direction=None) -> tuple[str, str]:
    """(status, message) of a run that ended for ``reason`` at ``iteration`` with the
    iterate ``values`` (NLPValues; None when the initial guess failed) and the last
    ``direction``; a ``solved`` end above the constraint tolerance is ``infeasible``."""
    messages = {
        "converged": lambda: f"step {direction.norm:.2e} and violation "
                             f"{values.max_violation():.2e} below tolerance",
        "stalled_feasible": lambda: f"no further decrease at step {direction.norm:.2e}",
        "stationary": lambda: f"cost and violation {values.max_violation():.2e} stationary "
                              f"over {STATIONARY_WINDOW} iterations at step "
                              f"{direction.norm:.2e}",
        "iteration_limit": lambda: f"reached {options.max_iterations} iterations",
        "qp_failed": lambda: f"QP subproblem: {direction.qp.status} (iteration {iteration})",
        "line_search": lambda: "line search could not decrease the merit function at "
                               f"iteration {iteration}",
        "inconsistent": lambda: "the linearised constraints stay inconsistent (slack "
                                f"{direction.slack:.3g}) at iteration {iteration}",
        "stalled_infeasible": lambda: f"locally infeasible: the violation "
                                      f"{values.max_violation():.3g} stopped decreasing "
                                      f"with inconsistent linearisations (iteration "
                                      f"{iteration})",
        "numerical": lambda: f"iteration {iteration}: {detail}",
        "initial_guess": lambda: f"initial guess: {detail}",
        "stagnated": lambda: f"stagnated: {STAGNATION_WINDOW} iterations at line-search "
                             f"steps ≤ {STAGNATION_ALPHA:g} without halving the violation "
                             f"{values.max_violation():.3g} (iteration {iteration}; a "
                             f"strategy with a fallback stops here)",
        "settled_for_warm_start": lambda: f"settled for a warm start: cost and violation "
                                          f"{values.max_violation():.2e} stationary over "
                                          f"{STATIONARY_WINDOW} iterations at step "
                                          f"{direction.norm:.2e} (a stage whose plan only "
                                          f"starts the next one)",
        "settled_near_feasible": lambda: f"settled for a warm start near feasibility: the "
                                         f"cost unchanged over {STATIONARY_WINDOW} "
                                         f"iterations at violation "
                                         f"{values.max_violation():.2e} (≤ "
                                         f"{WARM_START_VIOLATION:g}, not the tolerance: a "
                                         f"stage whose plan only starts the next one)",
        "zero_step_infeasible": lambda: f"the QP step is 0 at violation "
                                        f"{values.max_violation():.3g} over "
                                        f"{STATIONARY_WINDOW} iterations (iteration "
                                        f"{iteration}): the violated rows are within the "
                                        f"QP's tolerance at their row scaling (1/‖∇row‖ "
                                        f"at the run's start), so no step brings the "
                                        f"plan closer",
        "crawled_feasible": lambda: f"crawled: {STAGNATION_WINDOW} iterations at line-search "
                                    f"steps ≤ {CRAWL_ALPHA:g} at a feasible point, the cost "
                                    f"down by less than {CRAWL_COST:g} of itself (iteration "
                                    f"{iteration}; a strategy with a fallback stops here)",
    }
    status, message = STATUS_OF_REASON[reason], messages[reason]()
    if reason == "settled_near_feasible" and values.max_violation() <= WARM_START_VIOLATION:
        return status, message
    if status == "solved" and values.max_violation() > options.constraint_tolerance:
        status, message = "infeasible", f"constraint violation {values.max_violation():.3g}"
    return status, message


def stationary(history: list, options) -> bool:
    """Converged in cost and violation although the step is not below tolerance: over the
    last :data:`STATIONARY_WINDOW` iterations feasible, the cost unchanged to
    :data:`STATIONARY_COST` (relative) and the step below 1e3·tolerance.  The loop first
    raises the QP accuracy (the drift may be the QP's inexactness) and stops only when the
    iterates stay stationary with the QP at its tightest tolerance."""
    if len(history) < STATIONARY_WINDOW:
        return False
    last = history[-STATIONARY_WINDOW:]
    costs = [r.cost for r in last]
    return (all(r.violation <= options.constraint_tolerance for r in last)
            and all(r.step < 1e3 * options.tolerance for r in last)
            and max(costs) - min(costs) <= STATIONARY_COST * max(1.0, abs(costs[-1])))


def settled_for_warm_start(history: list, options, warm_start: bool) -> bool:
    """An intermediate stage — one whose plan only warm-starts the next stage (the
    first-order stage before s = 1, the continuation's nominal stage and its scales below 1:
    :mod:`~.globalisation`) — ends at its first :func:`stationary` window (feasible, the cost
    unchanged to :data:`STATIONARY_COST`, the step below 1e3·tolerance) instead of running
    its linear tail down to the step tolerance: the next stage starts from a plan that far
    (≤ 1e-3 scaled) from its own limit and converges to the tolerance itself (issue 33:
    slope_lander's first-order stage, a 15-iteration tail at an unchanged cost, rate 0.64).
    A stage whose plan is the result (``warm_start`` false) never ends here."""
    return WARM_START_STOP and warm_start and stationary(history, options)


def warm_start_reason(history: list, options, warm_start: bool) -> str:
    """Why an intermediate stage (``warm_start``) ends now, or "" (it goes on):
    ``settled_for_warm_start`` (:func:`settled_for_warm_start`) or ``settled_near_feasible``
    (:func:`settled_near_feasible`)."""
    if settled_for_warm_start(history, options, warm_start):
        return "settled_for_warm_start"
    if WARM_START_STOP and warm_start and settled_near_feasible(history, options):
        return "settled_near_feasible"
    return ""


def settled_near_feasible(history: list, options) -> bool:
    """An intermediate stage whose cost has settled while its violation is still being driven
    to the tolerance (issue 33, lever (c): examples/slope_lander's first-order stage, the cost
    1.60894 from its iteration 17 at violation 4e-4, feasible only from 25, the violation
    falling ~0.4× an iteration): over the last :data:`STATIONARY_WINDOW` iterations the
    violation at most :data:`WARM_START_VIOLATION` and not rising, still above the
    tolerance at the last (a feasible tail is :func:`settled_for_warm_start`'s), the step below
    1e3·tolerance and the cost unchanged to :data:`WARM_START_COST` (relative).  Its plan
    only starts the next stage, whose rows differ (another tube, another scale): that stage's
    first iterate violates them by far more (slope_lander's s = 1 stage: 6e-2) and its cost
    moves by far more (1.609 → 1.842) whatever this one's last iterations do.  Such a stage
    ends ``solved`` with a message that gives its violation (:func:`termination`; never the
    returned plan).  Off with :data:`WARM_START_NEAR` false."""
    if not WARM_START_NEAR or len(history) < STATIONARY_WINDOW:
        return False
    last = history[-STATIONARY_WINDOW:]
    costs, violations = [r.cost for r in last], [r.violation for r in last]
    return (options.constraint_tolerance < violations[-1]
            and all(v <= WARM_START_VIOLATION for v in violations)
            and all(b <= a for a, b in zip(violations, violations[1:]))
            and all(r.step < 1e3 * options.tolerance for r in last)
            and max(costs) - min(costs) <= WARM_START_COST * max(1.0, abs(costs[-1])))


def exact_steps(history: list) -> bool:
    """Whether every QP solve of the last :data:`STATIONARY_WINDOW` iterations was exact
    (DAQP's active-set solution: ``IterationRecord.qp_solves``), so that a more accurate QP
    cannot change their steps."""
    last = history[-STATIONARY_WINDOW:]
    return len(last) == STATIONARY_WINDOW and all(
        r.qp_solves and all(s == "daqp:solved" for s in r.qp_solves) for r in last)


def exact_stationary(history: list, options) -> bool:
    """``solver.exact_stationary``: a stationary window (:func:`stationary`) of exact steps
    (:func:`exact_steps`) ends the run without tightening the QP, when the steps contract
    linearly (each below the one before, the largest ratio ρ < 1: the Gauss–Newton tail of a
    non-zero residual) and the rest of that tail, the geometric series ρ/(1 − ρ)·‖d_last‖∞,
    is at most :data:`STATIONARY_REMAINING` × ``tolerance`` (scaled): the run stops where
    its z is, by that estimate, as close to where the tail goes as a converged step
    (‖d‖∞ < tolerance) leaves it — so two solves of one plan with other tails (the nominal
    and the zero-uncertainty robust solve: Gauss–Newton and secant) end as close as two
    converged ones.  (The bare window, the step below 1e3 × tolerance, left them 1.6e-5
    apart in z on the planar quadruped.)"""
    if not (options.exact_stationary and exact_steps(history)):
        return False
    steps = [r.step for r in history[-STATIONARY_WINDOW - 1:]]
    if len(steps) <= STATIONARY_WINDOW or min(steps[:-1]) <= 0.0:
        return False
    rho = max(b / a for a, b in zip(steps[:-1], steps[1:]))
    return rho < 1.0 and rho / (1.0 - rho) * steps[-1] <= STATIONARY_REMAINING * options.tolerance


def kkt_measure(direction) -> float:
    """The QP's measure of how far its iterate is from a KKT point, in units of the scaled
    cost: max(½dᵀHd, |gᵀd + dᵀHd|) of its step d.  By the QP's own KKT conditions
    (H d + g + Aᵀλ + bound multipliers = 0) the Lagrangian's gradient at the iterate, with
    the QP's multipliers, is ∇L = −H d − (bound multipliers): ½dᵀHd is half its squared
    norm in H⁻¹'s metric (the dual infeasibility) and gᵀd + dᵀHd = −λᵀA d − (bound terms),
    which on the active rows (A d = −c) is the multipliers times the violation
    (complementarity).  Both are first-order in how far the iterate's cost is from the
    stationary point's along the model: a measure in the cost's units where the step
    test is in the variables'."""
    d, H = direction.d, direction.hessian
    curvature = float(d @ H @ d)
    return max(0.5 * curvature, abs(float(direction.gradient @ d) + curvature))


def kkt_converged(direction, options) -> bool:
    """``solver.stop: "kkt"`` (opt-in; issue 33): a step that is not a restoration step
    whose :func:`kkt_measure` is at most :data:`KKT_TOLERANCE` counts as converged (the
    caller checks the violation against ``constraint_tolerance``) — as Ipopt and SNOPT stop
    on scaled dual infeasibility and complementarity, not on the step.  A linear tail whose
    steps still move z by 1e-5–1e-4 (scaled) at a cost unchanged to 1e-8 stops there
    (docs/notes/2026-12-25-robust-iterations-4.md); ``step`` (the default) never does."""
    return (options.stop == "kkt" and not direction.restoration
            and kkt_measure(direction) <= KKT_TOLERANCE)


def violation_stalled(history: list, direction) -> bool:
    """Local infeasibility: with inconsistent linearisations — at the penalty cap, or where
    raising the penalty no longer reduced the QP's slacks (``direction.inconsistent``) — the
    violation fell by less than :data:`INFEASIBLE_PROGRESS` over the last
    :data:`INFEASIBLE_WINDOW` iterations."""
    if len(history) <= INFEASIBLE_WINDOW or (direction.penalty < PENALTY_CAP
                                             and not direction.inconsistent):
        return False
    if direction.slack <= 1e-6:
        return False
    before, now = history[-INFEASIBLE_WINDOW - 1].violation, history[-1].violation
    return now > 0 and before - now < INFEASIBLE_PROGRESS * before


def zero_step_infeasible(history: list, options) -> bool:
    """A run that cannot move (issue 33, the jumping leg at s = 0.003: 22 iterations of
    step 0 at violation 5.5e-3, α = 1, until the iteration limit): over the last
    :data:`STATIONARY_WINDOW` iterations the QP's step was below the step tolerance, the
    violation above the constraint tolerance and the same.  The QP sees a feasible point
    there — the violated rows (the friction cone's −2.8e-2 N at s = 0.0625), scaled by
    1/‖∇row‖ at the run's start (7.6e-6 where ∂F/∂z is large), are −2.1e-7 to it,
    within its tolerance — so the iterate cannot change; only a new back-off could change
    the rows, and it changes their violation, which ends the window."""
    if len(history) < STATIONARY_WINDOW:
        return False
    last = history[-STATIONARY_WINDOW:]
    violations = [r.violation for r in last]
    return (all(r.step < options.tolerance for r in last)
            and min(violations) > options.constraint_tolerance
            and max(violations) - min(violations) <= 1e-12 * max(violations))


def stalled_reason(history: list, direction, options) -> str:
    """The reason a run that is not converging ends here ("" for none): local
    infeasibility (:func:`violation_stalled`: ``stalled_infeasible``) or a zero step at an
    infeasible point of a consistent QP (:func:`zero_step_infeasible`; an inconsistent QP's
    zero step is left to :func:`violation_stalled`, which calls it infeasible)."""
    if violation_stalled(history, direction):
        return "stalled_infeasible"
    consistent = direction.slack <= 1e-6 and not direction.inconsistent
    return ("zero_step_infeasible" if consistent and zero_step_infeasible(history, options)
            else "")


def stagnated(history: list, options) -> bool:
    """A crawl (issue 33): over the last :data:`STAGNATION_WINDOW` iterations every step was
    short (α ≤ :data:`STAGNATION_ALPHA`) and the violation, still above the tolerance, fell
    to no less than :data:`STAGNATION_PROGRESS` of its value before them.  Checked only in
    runs that have a fallback (the strategies of :mod:`~.globalisation`)."""
    if len(history) <= STAGNATION_WINDOW:
        return False
    last = history[-STAGNATION_WINDOW:]
    before, now = history[-STAGNATION_WINDOW - 1].violation, history[-1].violation
    return (all(r.alpha <= STAGNATION_ALPHA for r in last)
            and now > options.constraint_tolerance and now > STAGNATION_PROGRESS * before)


def crawled_feasible(history: list, options) -> bool:
    """A crawl at a feasible point (issue 33, examples/wheel_box_corner: 90 iterations at
    α ≈ 1e-4 with the violation at 4e-11): over the last :data:`STAGNATION_WINDOW`
    iterations every step was tiny (α ≤ :data:`CRAWL_ALPHA`) though the QP's step was not
    (above 1e3·tolerance, so not a converging tail), every iterate feasible, and the cost
    fell by less than :data:`CRAWL_COST` of itself.  Checked only in runs that have a
    fallback, as :func:`stagnated`."""
    if len(history) <= STAGNATION_WINDOW:
        return False
    last = history[-STAGNATION_WINDOW:]
    before, now = history[-STAGNATION_WINDOW - 1].cost, history[-1].cost
    return (all(r.alpha <= CRAWL_ALPHA and r.step > 1e3 * options.tolerance
                and r.violation <= options.constraint_tolerance for r in last)
            and before - now < CRAWL_COST * abs(before))


def failed_search_reason(values, direction, options) -> str:
    """Why a line search (and its recovery) found no acceptable point: a feasible iterate
    with a tiny step has converged as far as it can; inconsistent linearisations at the
    penalty cap are infeasibility; anything else is a failed line search."""
    if (values.max_violation() <= options.constraint_tolerance
            and direction.norm < 1e3 * options.tolerance):
        return "stalled_feasible"
    if direction.slack > 1e-6 and direction.penalty >= PENALTY_CAP:
        return "inconsistent"
    return "line_search"


__all__ = ["PENALTY_CAP", "STATIONARY_WINDOW", "STATIONARY_COST", "INFEASIBLE_WINDOW",
           "INFEASIBLE_PROGRESS", "STATUS_OF_REASON", "termination", "stationary",
           "violation_stalled", "failed_search_reason", "stagnated", "STAGNATION_WINDOW",
           "exact_steps", "exact_stationary", "STATIONARY_REMAINING", "crawled_feasible",
           "settled_for_warm_start", "settled_near_feasible", "warm_start_reason",
           "WARM_START_VIOLATION", "kkt_measure", "kkt_converged", "KKT_TOLERANCE",
           "zero_step_infeasible", "stalled_reason"]
