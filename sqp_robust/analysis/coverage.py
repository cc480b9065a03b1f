"""Tube coverage: the fraction of replayed constraint values inside the planned value ± radius
at the plan's sub-step points (and sub-step midpoints) away from switches."""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)
from sqp_robust.problem.description import Problem
from sqp_robust.replays.outcome import Replay
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.results.solve_result import SolveResult


def plan_constraints(result: SolveResult) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """{mode: {constraint: (value, radius)}} of a result's path constraints, each array over
    the mode's sub-step points, interval-major (N·(substeps+1) entries)."""
    out: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for c in result.constraints:
        if c.kind == "constraint":
            out.setdefault(c.mode, {}).setdefault(c.name, (c.value, c.radius))
    return out


def midpoint_tube(problem: Problem, plan: ReplayPlan) -> Optional[dict]:
    """{mode: {constraint: (value, radius)}} of the planned nominal at every sub-step midpoint.

    The tube between the plan's points: the plan's inputs and δt simulated with Θ (eqs. 4,
    12–13) on 2·substeps RK4 sub-steps per interval, whose odd points are the plan's sub-step
    midpoints, and ρ = ‖Π_c D‖ there (eqs. 6–7) — the same first-order tube the planner
    imposes at its points, evaluated where it does not look.  None for a closed-loop plan
    (its law is held per planned sub-step, which a finer grid would resample).
    """
    from sqp_robust.problem.layout import PlanLayout
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.tubes.path import evaluate_path_constraints

    if plan.closed_loop:
        return None
    model = problem.compiled_model()
    layout = PlanLayout(plan.modes, plan.intervals, model.n_u, 2 * plan.substeps)
    spec, uncertainty = uncertainty_of(problem, model)
    traj = simulate_plan(model, layout, plan.x0, problem.p_nominal,
                         layout.pack(plan.inputs, plan.dts), spec)
    selected = [(m, c) for m, c, _ in plan.checks]
    out: dict = {}
    for pc in evaluate_path_constraints(model, traj, selected, uncertainty):
        odd = np.arange(pc.value.size).reshape(plan.intervals[pc.mode_index], -1)[:, 1::2]
        out.setdefault(pc.mode, {}).setdefault(pc.name, (pc.value[odd].reshape(-1),
                                                         pc.radius[odd].reshape(-1)))
    return out


def coverage_counts(rep: Replay, planned: dict, away_intervals: float = 2.0,
                    atol: float = 1e-9, records=None) -> tuple[int, int]:
    """(inside, total) replayed constraint values within the planned value ± radius.

    Counted: every checked constraint present in both, at every sub-step point of its mode
    more than ``away_intervals`` intervals (δt of that mode) from every planned switch, for
    every sample actually in that mode there and not failed before.  A mode that occurs more
    than once in the sequence is compared on its first occurrence only.  ``records`` (default
    ``rep.modes``) may be ``rep.midpoints``, with ``planned`` from :func:`midpoint_tube`.
    """
    switches = rep.plan.mode_starts[1:-1]
    inside = total = 0
    failed_at = np.where(np.isnan(rep.failure_time), np.inf, rep.failure_time)
    for i, rec in enumerate(rep.modes if records is None else records):
        if rec.name in rep.plan.modes[:i]:
            continue
        far = np.ones(rec.t.shape, dtype=bool)
        if switches.size:
            far = np.abs(rec.t[..., None] - switches).min(axis=-1) > away_intervals * rec.dt
        mask = rec.in_mode & far & (rec.t[None] <= failed_at[:, None, None])
        for j, name in enumerate(rec.constraint_names):
            if name not in planned.get(rec.name, {}):
                continue
            value, radius = planned[rec.name][name]
            if value.size != rec.t.size or radius.size != rec.t.size:
                raise ValueError(f"planned {rec.name}.{name} has {value.size} points; the "
                                 f"replay recorded {rec.t.size} points in that mode")
            ok = np.abs(rec.constraints[..., j] - value.reshape(rec.t.shape)) \
                <= radius.reshape(rec.t.shape) + atol
            inside += int(np.sum(ok & mask))
            total += int(np.sum(mask))
    return inside, total


def coverage(rep: Replay, planned: dict, away_intervals: float = 2.0,
             atol: float = 1e-9) -> Optional[float]:
    """:func:`coverage_counts` as a fraction; None when no point qualifies."""
    inside, total = coverage_counts(rep, planned, away_intervals, atol)
    return inside / total if total else None
