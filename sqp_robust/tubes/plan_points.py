"""Rows at the plan's RK4 sub-step points (PROBLEMS.md; paper eqs. 6–7, 24–25).

Every path constraint c of a mode is imposed at every RK4 sub-step point of every interval
of its mode, both interval ends included, each with its interval's input: c − ρ_c ≥ 0 where
the constraint is robust and the formulation tightens, c ≥ 0 otherwise.  These are the
paper's rows; with ``"tube": "ellipsoid"`` they are the only ones.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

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
        return evaluate_path_constraints(rows.model, rows.traj, selected, rows.uncertainty,
                                         rows.derivatives)

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        return grid_beta[:, ::fine].reshape(-1)
