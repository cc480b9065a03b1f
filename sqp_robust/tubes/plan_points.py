"""Rows at the plan's RK4 sub-step points (PROBLEMS.md; paper eqs. 6–7, 24–25).

Every path constraint c of a mode is imposed at every RK4 sub-step point of every interval
of its mode, both interval ends included, each with its interval's input: c − ρ_c ≥ 0 where
the constraint is robust and the formulation tightens, c ≥ 0 otherwise.  These are the
paper's rows; with ``"tube": "ellipsoid"`` they are the only ones.  A robust constraint
that vanishes at its mode's start by construction (``RowContext.vanishing``) has no tube at
the mode's first point (the switch instant): c ≥ 0 there.  A robust constraint that is the
guard of its mode's planned exit (``RowContext.clearance``) carries its tube at the guard's
valleys alone (:mod:`sqp_robust.tubes.guard_clearance`; none in the first-order tube).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from sqp_robust.tubes.guard_clearance import with_clearance
from sqp_robust.tubes.path import PathConstraint, evaluate_path_constraints
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass, causal_intervals


class PlanPoints(RowKind):
    """c (− ρ_c) ≥ 0 at the N·(S+1) sub-step points of the mode."""

    name = "constraint"
    result_key = "constraints"

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        problem, S = ctx.problem, ctx.problem.substeps
        return [RowBlock(i, c.name, self.name, causal_intervals(mode.intervals, S + 1),
                         ctx.tightened and c.tightened)
                for i, mode in enumerate(problem.modes)
                for c in problem.constraints if c.mode == mode.name]

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        modes = ctx.problem.mode_names
        selected = tuple((modes[b.mode_index], b.name) for b in blocks)
        out = evaluate_path_constraints(rows.model, rows.traj, selected, rows.uncertainty,
                                        rows.derivatives)
        if ctx.tightened and ctx.vanishing:
            out = [_untightened_at_start(c) if (c.mode_index, c.name) in ctx.vanishing else c
                   for c in out]
        if ctx.tightened and ctx.clearance:
            valleys = ctx.problem.tube_options.event_timing
            out = [with_clearance(c, valleys) if (c.mode_index, c.name) in ctx.clearance else c
                   for c in out]
        return out

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        beta = grid_beta[:, ::fine].reshape(-1)
        if (block.mode_index, block.name) in ctx.vanishing:
            beta = beta.copy()
            beta[0] = 0.0
        return beta


def _untightened_at_start(c: PathConstraint, points: int = 1) -> PathConstraint:
    """A constraint that vanishes at its mode's start by construction (issue 33, lever 4):
    no tube at the mode's first ``points`` points — the switch instant, where c = 0 for every
    system of the set at its own switch (so c − ρ_c ≥ 0 could never hold there), and the
    check points inside the first sub-step (:mod:`sqp_robust.tubes.between_points`)."""
    radius = c.radius.copy()
    radius[:points] = 0.0
    radius_z = None
    if c.radius_z is not None:
        radius_z = c.radius_z.copy()
        radius_z[:points] = 0.0
    return replace(c, radius=radius, radius_z=radius_z)
