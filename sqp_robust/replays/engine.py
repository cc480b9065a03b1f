"""Batched event-driven simulation of the true hybrid system along a plan (the replay).

A *replay* integrates B samples (perturbed p, and x₀) of the hybrid system under the plan's
inputs, vectorised over the samples, following PROBLEMS.md "Open-loop replay", "Failure" and
"Failure classification".  Shared by both integrators:

* a sample actually in mode m at time t gets the input of interval
  k = clip(⌊(t − T_m)/δt_m⌋, 0, N_m − 1) of mode m (its last input held past the planned end,
  its first input used before the planned start); a closed-loop plan samples its law
  u = u_ff + K (x_ref − x) at the mode's RK4 sub-step points and holds it over the sub-step
  (right after a switch from the state carried back to the sub-step start, as eq. 13 assumes);
* from mode m_i only the planned transition to m_{i+1} is watched.  **Guard arming rule:** the
  guard is *armed* once it has been > 0 since its mode was entered; an armed guard fires when it
  reaches ≤ 0 — at its located crossing, or at once when an input jump puts it there.  A guard
  that is ≤ 0 on entering its mode (the natural liftoff guard l0 − l is exactly 0 at touchdown)
  therefore does not fire until it has become positive.  The reset map is applied and the
  sample continues in the new mode;
* a sample fails at the first instant a checked constraint of its *current* mode is < 0,
  evaluated with that instant's input; crossings within ``TIE_TOLERANCE`` seconds are ties and
  go to the constraint listed first.  A crossing at the sample's own guard event (within
  ``TIE_TOLERANCE``) is the switch, not a failure: a checked constraint that is the guard
  itself (a liftoff force F_z labelled ``early_liftoff``), or vanishes with it, is 0 there,
  and the sample is in the next mode after it (:func:`~sqp_robust.replays.events.after_switch`;
  the plan-grid replay checks up to the guard's bracket from above, which has the same effect).  At the end of the horizon a sample that is not in the last
  planned mode fails with the problem's missed-contact label; a non-finite state (or a step size
  underflow) is the failure ``numerical``.  Each sample counts once, under its first failure,
  with its time, hybrid mode, constraint and the constraint's value there.

**Accurate replay** (``integrator="accurate"``, the default of Monte Carlo): independent of the
plan's discretisation.  Dormand–Prince 5(4) (:mod:`sqp_robust.replays.dopri5`) with a per-sample step
size under the error control atol + rtol·|x|, vectorised over the samples (each loop pass
attempts one step for every running sample, grouped by actual mode; rejected samples retry
with a smaller step, the others move on).  Steps never cross an input breakpoint of the
sample's current mode (interval ends; sub-step points for a closed-loop law), so each step
integrates a smooth field with a constant input.  On every accepted step the guard and every
checked constraint are evaluated on the quartic dense output at ``monitor_points`` + 1 equally
spaced points of the step (both ends included):

* a sampled sign change is bracketed and its first crossing located by Illinois regula falsi on
  the dense output (to ``ROOT_TOLERANCE`` s);
* every discrete local minimum of the samples before that (the ends included, one-sided)
  whose value lies within one neighbouring variation of zero is refined by golden-section
  search on the dense output over its two neighbouring sub-intervals; a minimum below zero is
  a crossing, located in [left sample, minimum]; the earliest crossing wins.  So a constraint
  that dips below zero and recovers inside a step fails at its first crossing.  What could
  still hide a dip: a minimum and a maximum within one monitor spacing (1/8 of an
  error-controlled step), so that no sample is a local minimum — a wiggle on a scale the
  step-size control does not resolve.

The guard's event truncates the step (the constraints count up to it); the state there is the
dense output.  Samples that have failed stop (unless ``follow`` asks for their trajectory).
With ``margins`` the replay also keeps each checked constraint's minimum over the replay and
the contact margin (:mod:`sqp_robust.replays.margins`, for the worst-case search of
:mod:`sqp_robust.analysis.verify`).
With the compiled kernels the same loop runs per sample in compiled code
(:mod:`sqp_robust.replays._numba_replay`, :func:`replay_accurate_compiled`); this NumPy loop is its
reference (``tests/model/test_kernels.py`` compares the two sample for sample).

**Plan-grid replay** (``integrator="plan"``, for diagnosis: what the plan itself can see):
RK4 on the plan's own sub-step grid (the union over modes of mode i's planned interval split
into N_i·substeps equal steps), input looked up at the step midpoint, guard and constraint
crossings located on the partial RK4 step from sign changes between step ends only — a dip
that recovers within one sub-step is not seen, as it is not by the plan."""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from sqp_robust.model.compiled import CompiledModel
from sqp_robust.replays.accurate import replay_accurate
from sqp_robust.replays.compiled_loop import compiled_replay_usable, replay_accurate_compiled
from sqp_robust.replays.grid import replay_on_grid
from sqp_robust.replays.margins import contact_margins
from sqp_robust.replays.ops import mode_ops
from sqp_robust.replays.options import Integrator, IntegratorOptions
from sqp_robust.replays.outcome import History, Replay, record_mode
from sqp_robust.replays.plan import ReplayPlan


def _accurate(ops, plan, P, X0, options, hist, progress, follow, margins=None):
    """The accurate replay: the compiled per-sample loop where it can run, else the NumPy
    loop (its reference); ``margins``: the number of checks whose minima are tracked."""
    run = replay_accurate_compiled if compiled_replay_usable(ops) else replay_accurate
    return run(ops, plan, P, X0, options, hist, progress, follow, margins)


def _plan_grid(ops, plan, P, X0, options, hist, progress, follow, margins=None):
    return replay_on_grid(ops, plan, P, X0, hist, progress)


# one runner per integrator (replays/options.py names them): a new integrator is a module
# with its loop and one entry here
RUNNERS = {Integrator.ACCURATE: _accurate, Integrator.PLAN: _plan_grid}


def replay(model: CompiledModel, plan: ReplayPlan, p_samples, record: bool = True,
           progress: Optional[Callable[[float], None]] = None, x0_samples=None,
           options: Optional[IntegratorOptions] = None, follow=None,
           midpoints: bool = False, margins: bool = False) -> Replay:
    """Replay of ``plan`` under each parameter vector of ``p_samples`` (B, n_p).

    Follows PROBLEMS.md "Open-loop replay" and "Failure classification" (see the module
    docstring), vectorised over the samples.  ``options`` chooses the integrator
    (:class:`IntegratorOptions`: the accurate replay, or ``IntegratorOptions.plan_grid()``).
    Without it this function replays on the plan grid, as in 0.1 — deprecated: from 0.3 the
    default will be the accurate replay that Monte Carlo and the CLI use, so pass it
    explicitly (a :class:`DeprecationWarning` says so).  ``x0_samples`` (B, n_x) perturbs the
    initial state too.  ``progress`` is called with the completed fraction.  ``follow`` (B,)
    bool: which failed samples the accurate replay integrates on to the horizon end (default:
    all of them when ``record``, none otherwise); the plan-grid replay integrates everyone.
    ``midpoints`` (accurate, open loop, with ``record``): also record every sub-step midpoint.
    A plan with a ``window`` (:meth:`ReplayPlan.segment`) is replayed from ``x0_samples`` at
    the window's start in its mode 0 to the window's stop (accurate, without ``record``);
    the missed-contact rule applies only if the window reaches the planned horizon end.
    ``margins`` (accurate): track each checked constraint's minimum over the replay
    (:mod:`sqp_robust.replays.margins`, the :class:`Replay` fields); ``follow`` then defaults
    to every sample, so that a failed sample's margins go on to the end of the horizon.
    """
    if options is None:
        warnings.warn("replay() without options replays on the plan grid (as in 0.1); from 0.3 "
                      "it will be the accurate replay: pass options=IntegratorOptions() or "
                      "IntegratorOptions.plan_grid()", DeprecationWarning, stacklevel=2)
        options = IntegratorOptions.plan_grid()
    if margins and options.integrator is not Integrator.ACCURATE:
        raise ValueError("margins need the accurate integrator")
    if plan.window is not None and (record or margins or not options.accurate):
        raise ValueError("a segment replay (plan.window) runs the accurate integrator without "
                         "record or margins")
    P = np.atleast_2d(np.asarray(p_samples, dtype=float))
    if P.ndim != 2 or P.shape[1] != model.n_p:
        raise ValueError(f"p_samples must be (samples, {model.n_p}), got {P.shape}")
    if plan.x0.shape != (model.n_x,):
        raise ValueError(f"plan x0 has {plan.x0.size} entries; model {model.name} has "
                         f"{model.n_x} states")
    if any(u.shape[1] != model.n_u for u in plan.inputs):
        raise ValueError(f"plan inputs must have {model.n_u} columns (model {model.name})")
    ops = mode_ops(model, plan)
    B, M = len(P), plan.n_modes
    X0 = np.tile(plan.x0, (B, 1)) if x0_samples is None else \
        np.array(np.broadcast_to(np.asarray(x0_samples, dtype=float), (B, model.n_x)))
    midpoints = midpoints and record and options.accurate and not plan.closed_loop
    grid = (replace(plan, substeps=2 * plan.substeps) if midpoints else plan).grid
    hist = History.empty(grid, B, model.n_x) if record else None
    with np.errstate(all="ignore"):
        follow = np.full(B, record or margins) if follow is None else \
            np.asarray(follow, dtype=bool)
        st = RUNNERS[options.integrator](ops, plan, P, X0, options, hist, progress, follow,
                                         len(plan.checks) if margins else None)
        if plan.reaches_horizon_end:
            late = np.nonzero(st.mode != M - 1)[0]
            st.fail(late, plan.missed_contact_failure, grid[-1], st.mode[late])
        tracked = {} if not margins else dict(
            margins=st.margin_value, margin_times=st.margin_time,
            contact_margin=contact_margins(ops, plan, st))
        stride = 2 if midpoints else 1
        records = tuple(record_mode(ops[i], plan, i, hist, P, stride * plan.point_index(i))
                        for i in range(M)) if record else ()
        middle = tuple(record_mode(ops[i], plan, i, hist, P, 2 * plan.point_index(i)[:, :-1] + 1)
                       for i in range(M)) if midpoints else ()
    return Replay(plan, P, st.failure, st.failure_time, st.switch_times, st.mode, st.x, records,
                  st.failure_mode, st.failure_constraint, st.failure_value, options, middle,
                  impact_values=st.impact_values, **tracked)
