"""The trust-region step (``solver.globalisation: "trust_region"``, and ``"auto"`` once its
line search has failed), and the step search of one iteration whichever the globalisation.

Instead of backtracking along one QP step, the QP's step is bounded in the ℓ∞ norm by a
radius Δ (a box on the scaled step, :meth:`~.iteration.SQPIteration.qp_step`), and the step
is judged by the ratio r of the actual decrease of the ℓ1 merit function φ (the one of the
merit line search) to the decrease the QP model predicts (``Direction.predicted``):

* r ≥ :data:`ACCEPT` (after one second-order correction if the full step fails): accepted;
  r > :data:`EXPAND` with the step on the box: Δ doubled (up to :data:`RADIUS_MAX`);
  r < :data:`SHRINK`: Δ = ¼‖d‖∞ for the next iteration;
* otherwise rejected: Δ = ¼‖d‖∞ and the QP solved again at the same iterate, at most
  ``solver.line_search_steps`` times (then the iteration's recovery: a tighter QP, the
  penalty reset, feasibility restoration).

Δ starts at ``solver.trust_region`` when it is set, else :data:`RADIUS_START` (the variables
are scaled by their bound widths, so 1 is a bound's whole width): where full steps are
accepted the iterates are those of the merit line search.  The record's α is ‖d‖∞ of the
accepted step over that of the first QP step (1 when the first was accepted), so that the
crawl test reads it as it reads a line search's α.

``globalisation: "auto"`` (the default) is the merit line search until its search and the
recovery (:meth:`~.iteration.SQPIteration.recover`) find no acceptable point; then, instead of
ending the run failed (and the strategy falling back to continuation), the run goes on with
trust-region steps from that iterate, Δ starting at ¼‖d‖∞ of the failed step
(:func:`switch_to_trust_region`).  Where no line search fails, its iterates are those of
``"merit"``.
"""

from __future__ import annotations

import numpy as np

from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

ACCEPT = 1e-4          # the smallest ratio of actual to predicted merit decrease accepted
SHRINK = 0.25          # below this ratio the radius shrinks
EXPAND = 0.75          # above it, with the step on the box, the radius doubles
RADIUS_START = 1.0     # scaled: a bound's whole width
RADIUS_MAX = 1e3
RADIUS_MIN = 1e-10     # a radius below this ends the search (failed)
LINEARISE_RETRIALS = False  # trials after a rejection without derivatives (True: as before)
NEGLIGIBLE = 1e-12     # a predicted decrease below this (relative to φ₀) is not a ratio's


def initial_radius(options) -> float | None:
    """Δ₀ of a run under ``options`` (None: not a trust-region run)."""
    if options.globalisation != "trust_region":
        return None
    return options.trust_region if options.trust_region > 0 else RADIUS_START


def switch_to_trust_region(solver, state, direction, scaling):
    """``globalisation: "auto"`` after a failed line search and recovery: the run becomes a
    trust-region run (``state.radius`` set, kept for its remaining iterations), its first
    trial at Δ = ¼‖d‖∞ of the failed step.  (accepted or None, α, correction taken, the
    direction used); a run that is already a trust-region one, or another globalisation,
    is returned as failed."""
    if (solver.options.globalisation != "auto" or state.radius is not None
            or direction.restoration or not direction.norm > 0
            or converged_as_far_as_it_can(state.values, direction, solver.options)):
        return None, 0.0, False, direction
    state.radius = SHRINK * direction.norm
    retry = solver.direction(state, state.values, scaling, direction.penalty)
    if not retry.qp.ok:
        return None, 0.0, False, direction
    return trust_region_search(solver, state, retry, scaling)


def converged_as_far_as_it_can(values, direction, options) -> bool:
    """A feasible iterate whose step is below 1e3·tolerance (the run then ends
    ``stalled_feasible``, solved: :func:`~.termination.failed_search_reason`): no
    trust-region steps from there — they polish the merit function's rounding at the cost of
    a QP and a linearised trial each (issue 33, lever 5: 12 s of the wide hopper's solve for
    a step of 1e-6)."""
    return (values.max_violation() <= options.constraint_tolerance
            and direction.norm < 1e3 * options.tolerance)


def stalled_trust_region(state, direction, options) -> bool:
    """A trust-region run whose search found nothing at a point converged as far as it can
    (:func:`converged_as_far_as_it_can`): no recovery (its line searches are the merit's,
    20 trials each); the run ends ``stalled_feasible``."""
    return state.radius is not None and converged_as_far_as_it_can(state.values, direction,
                                                                     options)


def at_radius(radius, direction) -> bool:
    """Whether the step was stopped by the box (not a converged step, however short)."""
    return radius is not None and direction.norm >= 0.99 * radius


def search(solver, state, direction, scaling):
    """The step search of one iteration: (accepted evaluation or None, α, correction taken,
    the direction finally used) — the trust-region search, or the line search
    (``SQPIteration.line_search``: the merit or the filter one)."""
    if state.radius is None:
        accepted, alpha, corrected = solver.line_search(state, direction, scaling)
        return accepted, alpha, corrected, direction
    return trust_region_search(solver, state, direction, scaling)


def _ratio(solver, state, trial, direction, scaling, phi0) -> float:
    """Actual over predicted merit decrease.  Where the prediction is negligible (≤ 1e-12
    of φ₀: the last steps of a converging run) the step is judged as the line search judges
    it — accepted when φ does not rise — with a ratio that leaves the radius as it is."""
    value = solver.merit(trial, scaling, direction.penalty)
    if not np.isfinite(value):
        return -np.inf
    if direction.predicted <= NEGLIGIBLE * max(1.0, abs(phi0)):
        return 0.5 * (SHRINK + EXPAND) if value <= phi0 else -np.inf
    return (phi0 - value) / direction.predicted


def trust_region_search(solver, state, direction, scaling):
    """Trial steps of a shrinking radius until one is accepted (module docstring)."""
    z, first = state.values.z, direction.norm
    for attempt in range(solver.options.line_search_steps):
        phi0 = solver.merit(state.values, scaling, direction.penalty)
        ratio, trial, corrected = -np.inf, None, False
        # the first trial linearised (where trials may be: accepted, it is the next
        # iterate), the trials after a rejection evaluated without derivatives (the
        # accepted one is linearised as it is moved to): the same iterates, fewer passes
        linearise = (attempt == 0 or LINEARISE_RETRIALS) and solver.linearise_trials
        try:
            trial = solver._trial(z + direction.step, state, linearise)
            ratio = _ratio(solver, state, trial, direction, scaling, phi0)
            if ratio < ACCEPT and np.isfinite(ratio):
                step = solver._second_order_correction(state, trial, direction, scaling)
                if step is not None:
                    soc = solver._trial(z + step, state, linearise)
                    soc_ratio = _ratio(solver, state, soc, direction, scaling, phi0)
                    if soc_ratio >= ACCEPT:
                        trial, ratio, corrected = soc, soc_ratio, True
        except NUMERICAL_FAILURES:
            pass
        if ratio >= ACCEPT:
            if ratio > EXPAND and at_radius(state.radius, direction):
                state.radius = min(2.0 * state.radius, RADIUS_MAX)
            elif ratio < SHRINK:
                state.radius = SHRINK * direction.norm
            alpha = 1.0 if first <= 0 else min(1.0, direction.norm / first)
            return trial, alpha, corrected, direction
        state.radius = SHRINK * direction.norm
        if state.radius < RADIUS_MIN or converged_as_far_as_it_can(state.values, direction,
                                                                   solver.options):
            break
        direction = solver.direction(state, state.values, scaling, direction.penalty)
        if not direction.qp.ok:
            break
    return None, 0.0, False, direction


__all__ = ["search", "trust_region_search", "switch_to_trust_region", "initial_radius", "at_radius",
           "converged_as_far_as_it_can", "stalled_trust_region", "ACCEPT",
           "SHRINK", "EXPAND", "RADIUS_START", "RADIUS_MAX", "RADIUS_MIN"]
