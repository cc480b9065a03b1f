"""The filter line search (``solver.globalisation: "filter"``; Wächter & Biegler 2006).

Instead of one ℓ1 merit function φ = J/J_s + ν θ, whose penalty ν (raised to the QP's
multipliers) makes a step that trades a little violation for a lot of cost look bad, a trial
point z + α d is judged by the pair (θ, f) — θ the scaled ℓ1 violation
(:meth:`~.records.Scaling.violation`), f = J/J_s the scaled cost:

* it must be acceptable to the *filter* F, a set of corners (θ_j, f_j) built from earlier
  iterates: for every j, θ < θ_j or f < f_j, and θ < θ_max (W&B eq. 21);
* **f-type step** — where the iterate is nearly feasible (θ_k ≤ θ_min) and the step's model
  decrease of the cost dominates the violation (the *switching condition*, W&B eq. 19:
  m(α) = α ∇fᵀd < 0 and (−m(α))^{s_f} α^{1−s_f} > δ θ_k^{s_θ}), the Armijo condition on the
  cost alone, f ≤ f_k + η m(α) (eq. 20);
* **h-type step** — otherwise, sufficient decrease of either measure against the current
  iterate: θ ≤ (1 − γ_θ) θ_k or f ≤ f_k − γ_f θ_k (eq. 18); an accepted h-type step adds
  the corner ((1 − γ_θ) θ_k, f_k − γ_f θ_k) to the filter (eq. 22), so that the iteration
  cannot cycle back.

When the full step is rejected and it did not reduce the violation, one second-order
correction (the QP re-centred on the constraint values at the full step) is tried at α = 1
with the same tests.  Backtracking halves α down to α_min (eq. 23); below it the search fails
and the iteration's recovery (a tighter QP, feasibility restoration) takes over — a
restoration step adds the current iterate to the filter.

The filter belongs to one run (:class:`~.records.Iterate`) and to one measure: it starts
afresh when the cost scale J_s or the imposed back-off β (which changes the rows, hence θ)
changes.  The constants are Ipopt's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

GAMMA_THETA = 1e-5      # γ_θ: the filter's margin in the violation
GAMMA_F = 1e-8          # γ_f: … and in the cost
DELTA = 1.0             # δ of the switching condition
S_THETA = 1.1           # s_θ
S_F = 2.3               # s_f
ETA_F = 1e-8            # η: the Armijo fraction of the f-type step
GAMMA_ALPHA = 0.05      # the safety factor of α_min (eq. 23)
THETA_MAX_FACTOR = 1e4  # θ_max = this · max(1, θ₀)
THETA_MIN_FACTOR = 1e-4  # θ_min = this · max(1, θ₀)
ALPHA_FLOOR = 1e-12     # α_min is never below this


@dataclass(frozen=True)
class Filter:
    """The corners (θ_j, f_j) of the forbidden region, its θ_max and θ_min, and what it
    measures: the cost scale J_s and the run's data (β) it was made for."""

    corners: tuple
    theta_max: float
    theta_min: float
    cost_scale: float
    owner: object = None

    @staticmethod
    def start(theta0: float, cost_scale: float, owner=None) -> "Filter":
        """The filter of a run at its first iterate's violation θ₀ (W&B: F₀ = {θ ≥ θ_max})."""
        scale = max(1.0, theta0)
        return Filter((), THETA_MAX_FACTOR * scale, THETA_MIN_FACTOR * scale, cost_scale,
                      owner)

    def measures(self, cost_scale: float, owner) -> bool:
        """Whether the filter's values are in the units of (cost_scale, owner)."""
        return self.cost_scale == cost_scale and self.owner is owner

    def acceptable(self, theta: float, f: float) -> bool:
        """(θ, f) outside the forbidden region (W&B eq. 21)."""
        if not (np.isfinite(theta) and np.isfinite(f)) or theta >= self.theta_max:
            return False
        return all(theta < t or f < g for t, g in self.corners)

    def augmented(self, theta: float, f: float) -> "Filter":
        """The filter with the corner of the iterate (θ, f) (eq. 22); corners it dominates
        are dropped."""
        corner = ((1.0 - GAMMA_THETA) * theta, f - GAMMA_F * theta)
        kept = tuple(c for c in self.corners if not (c[0] >= corner[0] and c[1] >= corner[1]))
        return Filter(kept + (corner,), self.theta_max, self.theta_min, self.cost_scale,
                      self.owner)


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    f_type: bool          # accepted by the Armijo condition on the cost (no filter corner)


def switching(slope: float, alpha: float, theta0: float) -> bool:
    """The switching condition (W&B eq. 19) for the model decrease m(α) = α·slope."""
    m = alpha * slope
    return m < 0 and (-m) ** S_F * alpha ** (1.0 - S_F) > DELTA * theta0 ** S_THETA


def judge(filt: Filter, theta0: float, f0: float, slope: float, alpha: float, theta: float,
          f: float) -> Verdict:
    """Whether the trial (θ, f) at step α from the iterate (θ₀, f₀) is accepted, and as
    which type (module docstring)."""
    if not filt.acceptable(theta, f):
        return Verdict(False, False)
    if theta0 <= filt.theta_min and switching(slope, alpha, theta0):
        return Verdict(f <= f0 + ETA_F * alpha * slope, True)
    return Verdict(theta <= (1.0 - GAMMA_THETA) * theta0 or f <= f0 - GAMMA_F * theta0, False)


def alpha_min(filt: Filter, theta0: float, slope: float) -> float:
    """The smallest step tried before the search fails (W&B eq. 23)."""
    if slope < 0:
        if theta0 <= filt.theta_min:
            bound = min(GAMMA_THETA, GAMMA_F * theta0 / -slope,
                        DELTA * theta0 ** S_THETA / (-slope) ** S_F)
        else:
            bound = min(GAMMA_THETA, GAMMA_F * theta0 / -slope)
    else:
        bound = GAMMA_THETA
    return max(ALPHA_FLOOR, GAMMA_ALPHA * bound)


@dataclass(frozen=True)
class Outcome:
    """What the search found: the accepted evaluation (None: failed), its α, whether the
    second-order correction was taken, and the filter after it."""

    accepted: Optional[object]
    alpha: float
    corrected: bool
    filter: Filter


def filter_search(filt: Filter, theta0: float, f0: float, slope: float,
                  trial: Callable[[float, bool], tuple], corrected: Callable[[object], tuple],
                  max_steps: int) -> Outcome:
    """Backtracking under the filter from the iterate (θ₀, f₀) along a step whose cost slope
    is ``slope`` (∇fᵀd, scaled).  ``trial(α, first)`` evaluates z + α d (``first``: the full
    step, which may be linearised) and returns (evaluation, θ, f); ``corrected(evaluation)``
    the second-order correction from the rejected full step, (evaluation, θ, f) or None.
    Raised numerical failures of a trial count as a rejection (halving α)."""
    alpha, smallest = 1.0, alpha_min(filt, theta0, slope)
    for attempt in range(max_steps):
        if alpha < smallest:
            break
        try:
            values, theta, f = trial(alpha, attempt == 0)
            verdict = judge(filt, theta0, f0, slope, alpha, theta, f)
            if not verdict.accepted and attempt == 0 and np.isfinite(theta) \
                    and theta >= theta0:
                soc = corrected(values)
                if soc is not None:
                    soc_verdict = judge(filt, theta0, f0, slope, 1.0, soc[1], soc[2])
                    if soc_verdict.accepted:
                        return Outcome(soc[0], 1.0, True,
                                       _after(filt, soc_verdict, theta0, f0))
            if verdict.accepted:
                return Outcome(values, alpha, False, _after(filt, verdict, theta0, f0))
        except NUMERICAL_FAILURES:
            pass
        alpha *= 0.5
    return Outcome(None, alpha, False, filt)


def _after(filt: Filter, verdict: Verdict, theta0: float, f0: float) -> Filter:
    return filt if verdict.f_type else filt.augmented(theta0, f0)


def filter_line_search(solver, state, direction, scaling):
    """The filter line search of ``solver`` (an :class:`~.iteration.SQPIteration`) from the
    run's iterate along ``direction`` (:func:`filter_search`): (accepted evaluation or None,
    α, whether the correction was taken).  The run's filter (``state.filter``) starts afresh
    when the cost scale J_s or the run's data (β) changed; the accepted step updates it."""
    values = state.values
    z = values.z
    theta0, f0 = scaling.violation(values), values.cost / scaling.cost
    filt = state.filter
    if filt is None or not filt.measures(scaling.cost, state.data):
        filt = Filter.start(theta0, scaling.cost, state.data)

    def measured(trial):
        return trial, scaling.violation(trial), trial.cost / scaling.cost

    def trial(alpha: float, first: bool):
        return measured(solver._trial(z + alpha * direction.step, state,
                                      first and solver.linearise_trials))

    def corrected(full):
        step = solver._second_order_correction(state, full, direction, scaling)
        return None if step is None else measured(solver._trial(z + step, state,
                                                                solver.linearise_trials))

    slope = float(direction.gradient @ direction.d)
    outcome = filter_search(filt, theta0, f0, slope, trial, corrected,
                            solver.options.line_search_steps)
    state.filter = outcome.filter
    return outcome.accepted, outcome.alpha, outcome.corrected


__all__ = ["Filter", "Verdict", "Outcome", "judge", "switching", "alpha_min",
           "filter_search", "filter_line_search"]
