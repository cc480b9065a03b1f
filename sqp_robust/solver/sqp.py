"""The front door: one solver object that is the method (METHOD.md; issue 22, item 2).

:class:`SQPSolver` is set up once from a problem and a formulation — the NLP with its row
structure, the QP structure (:mod:`sqp_robust.solver.iteration`) — and then

* :meth:`SQPSolver.solve` runs the whole method: the model checks of
  :mod:`~sqp_robust.solver.sanity`, the strategy (``auto``: the robust solve from the
  starting point and, if it fails, the continuation from the nominal plan in the uncertainty
  scale, :mod:`~sqp_robust.solver.globalisation`), and the second-order back-off updated
  inside the iteration (:mod:`~sqp_robust.solver.backoff`), and the tube check of the solved
  plan (:mod:`~sqp_robust.solver.tube_check`: re-solved with a larger β where the true system
  at the set's boundary shows the back-off short);
* :meth:`SQPSolver.update` changes the initial state, the terminal target, the time-step
  bounds, the input weights, the uncertainty set or fixes the back-off without rebuilding
  the NLP or the QP
  structure — as osqp's setup/update/solve (shapes checked, structural changes refused);
  ``solve(x0=…)`` is ``update(x0=…)`` then ``solve``, warm-started from ``z0``/``init``.

Every run keeps its own state (:class:`~.records.Iterate`): the continuation's stages are
runs with the uncertainty set scaled (:class:`~.nlp.NLPData`), not a swapped problem, and two
solves through one object — interleaved or nested in a callback — give what two objects would.

:func:`sqp_robust.solver.api.solve` is the one-line convenience
``SQPSolver(problem, formulation).solve()``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.globalisation import (
    check_strategy,
    decision_from_init,
    solve_globalised,
    with_uncertainty_scale,
)
from sqp_robust.solver.iteration import (  # noqa: F401  (the names scripts import from here)
    GAIN_FREEZE_STEP,
    INFEASIBLE_PROGRESS,
    INFEASIBLE_WINDOW,
    PENALTY_CAP,
    PENALTY_RETRIES,
    QP_EPS_MIN,
    STATIONARY_COST,
    STATIONARY_WINDOW,
    SQPIteration,
)
from sqp_robust.solver.progress import IterationLog
from sqp_robust.solver.records import (  # noqa: F401  (the names scripts import from here)
    COST_RESCALE,
    Callbacks,
    Direction,
    Iterate,
    IterationRecord,
    Scaling,
    as_callbacks,
)
from sqp_robust.solver.refinement import solve_with_scenarios
from sqp_robust.solver.sanity import ModelSanityError, check_guards, check_start
from sqp_robust.solver.tube_check import checked_tube

_Iterate = Iterate          # the earlier private name (tests and scripts)


class SQPSolver(SQPIteration):
    """The method for one problem and formulation (``nominal``, ``robust``, ``zero_order``).

    ``strategy`` (``auto``, ``continuation``, ``direct``; :mod:`~.globalisation`) and
    ``check_model`` (the plan is checked by :mod:`~.sanity` at the start and on the
    solution) are those of :func:`~.api.solve`; ``backoff`` fixes the second-order back-off
    {(mode index, constraint, kind): β} instead of updating it inside the iteration;
    ``scenarios`` adds scenario rows; ``verifier`` (with ``tube.scenarios``) refines the
    solved plan by scenario rows from the true system (:mod:`~.refinement`).
    """

    def __init__(self, problem, formulation: str = "robust", backoff: Optional[dict] = None,
                 scenarios=(), *, strategy: str = "auto", check_model: bool = True,
                 verifier=None):
        super().__init__(problem, formulation, backoff, scenarios)
        self.strategy = check_strategy(strategy)
        self.check_model = check_model
        self.verifier = verifier
        self._nominal: Optional[SQPIteration] = None   # the nominal NLP, built on first use
        self._first_order: Optional[SQPIteration] = None   # the paper's tube, likewise

    # -- setup / update ------------------------------------------------------------------
    def update(self, x0=None, target=None, delta_max=None, x0_delta=None,
               backoff: Optional[dict] = None, dt_bounds=None,
               input_weights=None) -> "SQPSolver":
        """Change what the next solves start from, keeping the NLP's layout and row
        structure and the QP's structure (osqp's ``update``):

        ``x0`` the initial state (n_x), ``target`` the terminal target (n_x), ``delta_max``
        the half-widths of the parameter set (n_p, ≥ 0), ``x0_delta`` those of the
        initial-state set (n_x, ≥ 0; only where the problem has one), ``backoff`` a fixed
        second-order back-off β {(mode index, constraint, row kind): β per point},
        ``dt_bounds`` per mode (lower, upper) of its time step (0 < lower ≤ upper),
        ``input_weights`` per mode its n_u input weights R (≥ 0; the cost Σ u_kᵀ R u_k of
        eq. 21, e.g. the controller's time-consistent weights,
        :func:`~sqp_robust.control.horizon.remaining_problem`).

        Every value is checked (shape, finite); an update that gives nothing raises
        ``ValueError``; anything else would change the NLP's structure and needs a new
        solver.  Returns the solver."""
        problem = self.problem
        n_x = problem.x0.size
        changes = {}
        if x0 is not None:
            changes["x0"] = _vector(x0, n_x, "x0")
        if target is not None:
            changes["terminal_target"] = _vector(target, n_x, "target")
        if delta_max is not None:
            changes["delta_max"] = _vector(delta_max, problem.delta_max.size, "delta_max",
                                           non_negative=True)
        if x0_delta is not None:
            if problem.x0_delta is None:
                raise ValueError("x0_delta: the problem has no initial-state uncertainty set")
            changes["x0_delta"] = _vector(x0_delta, n_x, "x0_delta", non_negative=True)
        if dt_bounds is not None:
            changes["modes"] = _with_dt_bounds(problem.modes, dt_bounds)
        if input_weights is not None:
            changes["modes"] = _with_input_weights(changes.get("modes", problem.modes),
                                                   input_weights)
        if not changes and backoff is None:
            raise ValueError("update: nothing to update (give x0, target, delta_max, "
                             "x0_delta, backoff, dt_bounds or input_weights)")
        data = self.nlp.data_for(replace(problem, **changes), self.data.backoff) \
            if changes else self.data
        if backoff is not None:
            data = data.with_backoff(backoff)
            self.fixed_backoff = True
        self.data = data
        return self

    # -- solve -------------------------------------------------------------------------
    @limited_blas_threads
    def solve(self, z0=None, callback: Optional[Callable[[IterationRecord], None]] = None,
              *, init=None, verbose: Optional[bool] = None, x0=None,
              callbacks: Sequence[Callable] = ()) -> SolveResult:
        """Solve from z0 (default: the problem's initial guess), or from ``init`` — an
        earlier result of the same problem (a :class:`SolveResult` or a result JSON dict),
        e.g. the nominal plan.  ``x0``: a new initial state first (``update(x0=x0)``, kept
        for later solves), so that ``solve(z0=last.z, x0=measured)`` re-plans from a new
        state warm-started.  ``callbacks``: each called with every record of the solve
        (:class:`~sqp_robust.solver.records.Callbacks`; ``callback=`` is its deprecated 0.2
        form).  ``verbose`` logs one line per iteration on stderr (default: the problem's
        ``solver.verbose``).  Never raises on numerical trouble (the status
        says); a model that cannot make the planned switches raises
        :class:`~sqp_robust.solver.sanity.ModelSanityError` (with ``check_model``)."""
        if x0 is not None:
            self.update(x0=x0)
        problem = self.problem
        if init is not None:
            if z0 is not None:
                raise ValueError("give z0 or init, not both")
            z0 = decision_from_init(problem, init)
        if verbose is None:
            verbose = problem.solver.verbose
        callback = as_callbacks(callback, callbacks, stacklevel=4)   # the caller of the wrapper
        if verbose and callback is None:
            callback = Callbacks([IterationLog()])
        if self.check_model:
            check_start(problem, self.formulation, z0)
        result = solve_globalised(self, z0, callback)
        result = checked_tube(self, result, callback)
        result = self._refine(result, callback)
        result = self._vanishing_note(result)
        if self.check_model and result.success and result.trajectory is not None:
            try:
                check_guards(problem.compiled_model(), result.trajectory, "solution")
            except ModelSanityError as exc:
                exc.result = result
                raise
        return result

    def _vanishing_note(self, result: SolveResult) -> SolveResult:
        """Tell the user (a warning and the result's message) which robust constraints vanish
        at their mode's start by construction and how the rows treat them (issue 33,
        lever 4: :func:`~.sanity.vanishing_at_entry`)."""
        vanishing = self.nlp.structure.context.vanishing
        if not vanishing:
            return result
        names = self.problem.mode_names
        which = ", ".join(f"{names[i]}.{c} (at {names[i - 1]}->{names[i]})"
                          for i, c in sorted(vanishing))
        note = (f"{which} vanish(es) at the mode's start by construction (0 on the guard "
                f"surface after the reset, for every parameter): no tube at the switch "
                f"instant (c >= 0 there) nor on the early-switch branch; instead its rate "
                f"at the switch is robustly positive (dc/dt - rho >= 0), and the tube applies "
                f"from the end of the mode's first sub-step")
        warnings.warn(note, stacklevel=3)
        return replace(result, message=f"{result.message}; {note}")

    def _refine(self, result: SolveResult, callback) -> SolveResult:
        """Scenario refinement of a solved plan (``tube.scenarios``, any formulation, the
        nominal one included) by the verifier; without one, the plan as it is, with a
        warning."""
        problem = self.problem
        if not (problem.tube_options.scenarios and result.success):
            return result
        if self.verifier is None:
            warnings.warn("tube.scenarios: no verifier given, the plan is not refined (use "
                          "sqp_robust.solve_refined or sqp-robust solve)", stacklevel=3)
            return result
        return solve_with_scenarios(problem, self.formulation, result, self.verifier,
                                    callback=callback)

    def stage(self, scale: float, z0, callback=None, fallback: bool = False,
              warm_start: bool = False) -> SolveResult:
        """One run of this formulation with the uncertainty set scaled by ``scale``
        (``fallback``: the strategy has one, so a crawl ends the run early; ``warm_start``:
        its plan only starts the next stage, :func:`~.termination.settled_for_warm_start`)."""
        problem = self.problem
        data = self.data if scale == 1.0 else \
            self.nlp.data_for(with_uncertainty_scale(problem, scale), self.data.backoff)
        return self.iterate(z0, callback, data, fallback=fallback, warm_start=warm_start)

    def nominal_stage(self, z0, callback=None) -> SolveResult:
        """One run of the nominal formulation (its own NLP: no tubes, no check points), a
        warm start for the robust stages (its first stationary window ends it)."""
        if self.formulation == "nominal":
            return self.stage(1.0, z0, callback)
        if self._nominal is None:
            self._nominal = SQPIteration(self.nlp.problem, "nominal",
                                         scenarios=self.nlp.scenarios)
        nominal = self._nominal
        return nominal.iterate(z0, callback, nominal.nlp.data_for(self.problem),
                               warm_start=True)

    def first_order_stage(self, z0, callback=None) -> SolveResult:
        """One robust run with the paper's first-order tube (eqs. 6–7 at the sub-step
        points: :meth:`~sqp_robust.problem.description.Problem.first_order`; its own NLP,
        built on first use), a crawl ending it early (a fallback follows), its first
        stationary window too (its plan only starts the s = 1 stage)."""
        problem = self.problem
        if self._first_order is None:
            self._first_order = SQPIteration(self.nlp.problem.first_order(), "robust",
                                             scenarios=self.nlp.scenarios)
        first_order = self._first_order
        return first_order.iterate(z0, callback,
                                   first_order.nlp.data_for(problem.first_order()),
                                   fallback=True, warm_start=True)


def _vector(values, size: int, name: str, non_negative: bool = False) -> np.ndarray:
    """``values`` as a float vector of ``size`` finite (and, if asked, non-negative) numbers;
    ``ValueError`` naming ``name`` otherwise."""
    try:
        out = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {size} numbers, got {values!r}") from None
    if out.shape != (size,) or not np.all(np.isfinite(out)) or (non_negative
                                                                and np.any(out < 0)):
        kind = "finite non-negative" if non_negative else "finite"
        raise ValueError(f"{name}: expected {size} {kind} numbers, got "
                         f"{np.asarray(values).tolist()!r}")
    return out


def _with_dt_bounds(modes, dt_bounds) -> tuple:
    """``modes`` with their time-step bounds replaced ((lower, upper) per mode)."""
    bounds = np.asarray(dt_bounds, dtype=float)
    if bounds.shape != (len(modes), 2) or not np.all(np.isfinite(bounds)) \
            or np.any(bounds[:, 0] <= 0) or np.any(bounds[:, 0] > bounds[:, 1]):
        raise ValueError(f"dt_bounds: expected {len(modes)} pairs 0 < lower <= upper, got "
                         f"{np.asarray(dt_bounds).tolist()!r}")
    return tuple(replace(m, dt_bounds=(float(lo), float(hi)))
                 for m, (lo, hi) in zip(modes, bounds))


def _with_input_weights(modes, input_weights) -> tuple:
    """``modes`` with their input weights replaced (n_u finite non-negative numbers per
    mode)."""
    n_u = np.size(modes[0].input_weights)
    try:
        weights = np.asarray(input_weights, dtype=float)
    except (TypeError, ValueError):
        weights = np.full(0, np.nan)
    if weights.shape != (len(modes), n_u) or not np.all(np.isfinite(weights)) \
            or np.any(weights < 0):
        given = getattr(input_weights, "tolist", lambda: input_weights)()
        raise ValueError(f"input_weights: expected {len(modes)} rows of {n_u} finite "
                         f"non-negative numbers, got {given!r}")
    return tuple(replace(m, input_weights=w.copy()) for m, w in zip(modes, weights))
