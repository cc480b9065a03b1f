"""Rows on the extended branches of each contact-timing window (docs/contact-robust.md §2).

A perturbed system switches at τ + Δτ, |Δτ| ≤ ρ_τ = ‖(∂τ/∂θ) D‖ (eq. 15).  In [τ, τ + ρ_τ] a
late system is still in the ante-event mode j: its robust constraints (all but the guard
itself) are imposed on the extended ante branch at τ + φρ_τ (:class:`AntePoints`).  In
[τ − ρ_τ, τ] an early system is already in mode j + 1: its robust constraints are imposed on
the extended post branch at τ − φρ_τ (:class:`PostPoints`), φ = j/``window_points``
(:func:`sqp_robust.tubes.continuous.window_points`, eqs. 18–20).  The ante rows use mode j's
last input, the post rows mode j+1's first, as the replay does.

They are screened as the between points are (:mod:`sqp_robust.tubes.between_points`):
value and radius always (the branches' x and Θ, ρ_τ without its z-derivative), exact
derivatives for a switch's whole window when a point of it is asked for; elsewhere the
derivatives of the plan row at the switch (mode j's last point, mode j+1's first), which the
solver uses only while the row is not active.

A window whose points are not finite is evaluated with ρ_τ capped, and its guard-crossing row
becomes the window's deficit (:mod:`sqp_robust.tubes.window_cap`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from sqp_robust.tubes.continuous import evaluate_check_points, window_points
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass
from sqp_robust.tubes.window_cap import capped, finite_points, mark_capped, window_cap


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

    screened = True

    def _switch(self, mode_index: int) -> int:
        return mode_index - 1 if self.post else mode_index

    def _points(self, ctx, rows: RowPass, j: int, tangents: bool):
        """The window points of this side of switch j (computed once per pass and kind of
        derivative, shared by both sides)."""
        key = ("window", j, tangents)
        if key not in rows.cache:
            traj = rows.traj if tangents else _without_tangents(rows.traj)
            options = ctx.problem.tube_options
            args = (rows.model, traj, j, rows.uncertainty, options.window_fractions,
                    options.early_branch)
            found = window_points(*args)
            cap = capped(rows.cache, j)
            if cap is None and not finite_points(*found[:2]):
                cap = window_cap(rows.traj, j)      # too wide to integrate: capped, flagged
                mark_capped(rows.cache, j, cap)
            if cap is not None and not found[2] <= cap:
                found = window_points(*args, rho_cap=cap)
            rows.cache[key] = found
        return rows.cache[key][1 if self.post else 0]

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        if rows.traj.sensitivity is None:
            return []
        out = []
        for j in range(len(ctx.windows)):
            names = [b.name for b in blocks if b.mode_index == self._mode(j)]
            if not names:
                continue
            # screened: exact derivatives for the whole window when a point of either side
            # is asked for (its partial steps give all of them at once), else none
            screened = rows.derivatives != "none" and rows.exact is not None and not (
                rows.exact.get((j, "ante")) or rows.exact.get((j + 1, "post")))
            found = evaluate_check_points(rows.model, rows.traj,
                                          self._points(ctx, rows, j, not screened), names,
                                          rows.uncertainty,
                                          "none" if screened else rows.derivatives)
            if screened:
                found = [self._approximate(rows, c) for c in found]
            elif rows.exact is not None and rows.derivatives != "none":
                found = [replace(c, exact=np.ones(c.value.size, dtype=bool)) for c in found]
            out += found
        return out

    def _approximate(self, rows: RowPass, c: PathConstraint) -> PathConstraint:
        plan = rows.found[(c.mode_index, c.name, "constraint")]
        end = 0 if self.post else -1
        n = c.value.size
        return replace(c, value_z=np.repeat(plan.value_z[end][None], n, axis=0),
                       radius_z=np.repeat(plan.radius_z[end][None], n, axis=0),
                       exact=np.zeros(n, dtype=bool))

    def refine(self, ctx: RowContext, rows: RowPass, constraint: PathConstraint,
               points: np.ndarray) -> PathConstraint:
        j = self._switch(constraint.mode_index)
        key = ("window-exact", self.name, j)
        if key not in rows.cache:
            names = ctx.windows[j][1 if self.post else 0]
            rows.cache[key] = {c.name: c for c in evaluate_check_points(
                rows.model, rows.traj, self._points(ctx, rows, j, True), names,
                rows.uncertainty, rows.derivatives)}
        got = rows.cache[key][constraint.name]
        points = np.asarray(points, dtype=np.int64)
        value_z, radius_z = constraint.value_z.copy(), constraint.radius_z.copy()
        value_z[points], radius_z[points] = got.value_z[points], got.radius_z[points]
        exact = constraint.exact.copy()
        exact[points] = True
        return replace(constraint, value_z=value_z, radius_z=radius_z, exact=exact)

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        # the β of the plan point nearest the switch: the mode's first (post) or last (ante)
        end = grid_beta[0, 0] if self.post else grid_beta[-1, -1]
        return np.full(block.size, end)


def _without_tangents(traj):
    """The trajectory without its z-tangents (x and Θ alone)."""
    return replace(traj, modes=[replace(mt, x_z=None, theta_z=None, theta_u_z=None)
                                for mt in traj.modes])


class AntePoints(_WindowSide):
    """Mode j's robust constraints on the extended ante branch at τ + φρ_τ."""

    name = "ante"
    post = False


class PostPoints(_WindowSide):
    """Mode j+1's robust constraints on the extended post branch at τ − φρ_τ."""

    name = "post"
    post = True
