"""Input tubes under feedback (paper ref. [17]): finite input bounds tightened by ρ_u.

Under a tracking law u = u_ff + K (x_ref − x) the applied input deviates by Θ_u Δθ, so a
finite bound u_min ≤ u ≤ u_max of a robust solve becomes (u_ff − u_min) − ρ_u ≥ 0 and
(u_max − u_ff) − ρ_u ≥ 0 at every sampling instant (the S sub-step points s < S of every
interval), ρ_u = ‖Θ_u D‖; one block per side (``sign``, ``bound``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.tubes.path import PathConstraint, evaluate_input_tubes
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass, causal_intervals


class InputTubes(RowKind):
    """±(u_ff − bound) − ρ_u ≥ 0 per finite input bound, closed loop, robust solves."""

    name = "input"
    result_key = "input_tubes"
    scales_radius = False

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        problem = ctx.problem
        if not (ctx.tightened and problem.input_tubes and problem.feedback is not None):
            return []
        S = problem.substeps
        out = []
        for i, mode in enumerate(problem.modes):
            for j, name in enumerate(ctx.model.input_names):
                for sign, bound in ((1.0, mode.u_lower[j]), (-1.0, mode.u_upper[j])):
                    if np.isfinite(bound):
                        out.append(RowBlock(i, name, self.name,
                                            causal_intervals(mode.intervals, S), True, sign,
                                            float(bound)))
        return out

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        return evaluate_input_tubes(rows.model, rows.traj, rows.uncertainty, rows.derivatives)
