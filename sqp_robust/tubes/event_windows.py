"""Rows on the extended branches of each contact-timing window (docs/contact-robust.md §2).

A perturbed system switches at τ + Δτ, |Δτ| ≤ ρ_τ = ‖(∂τ/∂θ) D‖ (eq. 15).  In [τ, τ + ρ_τ] a
late system is still in the ante-event mode j: its robust constraints (all but the guard
itself) are imposed on the extended ante branch at τ + φρ_τ (:class:`AntePoints`).  In
[τ − ρ_τ, τ] an early system is already in mode j + 1: its robust constraints are imposed on
the extended post branch at τ − φρ_τ (:class:`PostPoints`), φ = j/``window_points``
(:func:`sqp_robust.tubes.continuous.window_points`, eqs. 18–20).  The ante rows use mode j's
last input, the post rows mode j+1's first, as the replay does.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from sqp_robust.tubes.continuous import evaluate_check_points, window_points
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass


class _WindowSide(RowKind):
    """The rows of one side of every planned switch's window."""

    result_key = "check_points"
    post = False

    def _mode(self, switch: int) -> int:
        return switch + 1 if self.post else switch

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        options = ctx.problem.tube_options
        if not (ctx.tightened and options.event_timing):
            return []
        n = options.window_points
        out = []
        for j, names in enumerate(ctx.windows):
            i = self._mode(j)
            interval = 0 if self.post else ctx.problem.modes[i].intervals - 1
            out += [RowBlock(i, c, self.name, (interval,) * n, True)
                    for c in names[1 if self.post else 0]]
        return out

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        if rows.traj.sensitivity is None:
            return []
        fractions = ctx.problem.tube_options.window_fractions
        out = []
        for j in range(len(ctx.windows)):
            names = [b.name for b in blocks if b.mode_index == self._mode(j)]
            if not names:
                continue
            key = ("window", j)
            if key not in rows.cache:
                rows.cache[key] = window_points(rows.model, rows.traj, j, rows.uncertainty,
                                                fractions)
            points = rows.cache[key][1 if self.post else 0]
            out += evaluate_check_points(rows.model, rows.traj, points, names,
                                         rows.uncertainty, rows.derivatives)
        return out

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        # the β of the plan point nearest the switch: the mode's first (post) or last (ante)
        end = grid_beta[0, 0] if self.post else grid_beta[-1, -1]
        return np.full(block.size, end)


class AntePoints(_WindowSide):
    """Mode j's robust constraints on the extended ante branch at τ + φρ_τ."""

    name = "ante"
    post = False


class PostPoints(_WindowSide):
    """Mode j+1's robust constraints on the extended post branch at τ − φρ_τ."""

    name = "post"
    post = True
