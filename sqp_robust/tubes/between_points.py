"""Rows at check points inside the RK4 sub-steps (docs/contact-robust.md §1).

Inside every sub-step [t_s, t_s + h] of every interval, the robust constraints of the mode
are imposed at n check points t_s + φh, φ = j/(n + 1), each one partial RK4 step from the
recorded sub-step start (:func:`sqp_robust.tubes.continuous.between_points`), with the
point's own Θ.

They are *screened*: most of them are far from binding, and their exact z-derivatives (the
partial steps' second-order tangents) are most of a linearisation's cost.  So value and radius
are evaluated at every point (x and Θ alone: first derivatives of the dynamics), exact
derivatives only at the points the solver asks for (:mod:`sqp_robust.solver.screening`), and
the others' derivatives are interpolated from the plan points' rows of the same constraint
at the sub-step's two ends, (1 − φ) ∂r(t_s)/∂z + φ ∂r(t_s + h)/∂z — an approximation the
QP uses only while the row is not active there (the solver makes every row it finds active
exact and solves the QP again).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from sqp_robust.tubes.continuous import between_points, evaluate_check_points
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.plan_points import _untightened_at_start
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass, causal_intervals


class BetweenPoints(RowKind):
    """c − ρ_c ≥ 0 at ``tube.between_points`` check points inside every sub-step (c ≥ 0 in
    the nominal formulation: a plan that violates its constraints between its points is not a
    valid nominal plan either, and with Δ = 0 the two formulations are one problem)."""

    name = "between"
    result_key = "check_points"
    screened = True

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        options = ctx.problem.tube_options
        if not options.between_points:
            return []
        per = ctx.problem.substeps * options.between_points
        robust = ctx.robust_names
        return [RowBlock(i, c, self.name, causal_intervals(mode.intervals, per), ctx.tightened)
                for i, mode in enumerate(ctx.problem.modes) for c in robust[mode.name]
                if (i, c) not in ctx.clearance]

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        fractions = ctx.problem.tube_options.between_fractions
        out = []
        for mt in rows.traj.modes:
            names = [b.name for b in blocks if b.mode_index == mt.index]
            if not names:
                continue
            if rows.derivatives == "none" or rows.exact is None:
                cp = between_points(rows.model, rows.traj, mt, fractions)
                out += evaluate_check_points(rows.model, rows.traj, cp, names,
                                             rows.uncertainty, rows.derivatives)
                continue
            out += self._screened(ctx, rows, mt, names, fractions)
        if ctx.tightened and ctx.vanishing:
            out = [_untightened_at_start(c, len(fractions))
                   if (c.mode_index, c.name) in ctx.vanishing else c for c in out]
        return out

    def _screened(self, ctx, rows: RowPass, mt, names, fractions) -> list[PathConstraint]:
        """Values and radii everywhere, exact derivatives at ``rows.exact`` points."""
        cheap = between_points(rows.model, rows.traj, mt, fractions, tangents=False)
        found = evaluate_check_points(rows.model, rows.traj, cheap, names, rows.uncertainty)
        exact = np.asarray(sorted(rows.exact.get((mt.index, self.name), ())), dtype=np.int64)
        out = []
        for c in found:
            plan = rows.found[(mt.index, c.name, "constraint")]
            value_z = _interpolated(plan.value_z, ctx.problem.substeps, fractions)
            radius_z = _interpolated(plan.radius_z, ctx.problem.substeps, fractions)
            out.append(replace(c, value_z=value_z, radius_z=radius_z,
                               exact=np.zeros(c.value.size, dtype=bool)))
        if exact.size:
            out = [self.refine(ctx, rows, c, exact) for c in out]
        return out

    def refine(self, ctx: RowContext, rows: RowPass, constraint: PathConstraint,
               points: np.ndarray) -> PathConstraint:
        mt = rows.traj.modes[constraint.mode_index]
        points = np.asarray(points, dtype=np.int64)
        # one batch for every constraint of the mode: the points the pass refines in this
        # mode (``refine_batch``, set by PlanningNLP.refine) when they hold ``points``
        batch = rows.cache.get(refine_batch_key(mt.index, self.name))
        if batch is None or not np.isin(points, batch).all():
            batch = points
        key = ("between-exact", mt.index, batch.tobytes())
        if key not in rows.cache:
            names = [b for b in ctx.robust_names[mt.name] if (mt.index, b) not in ctx.clearance]
            cp = between_points(rows.model, rows.traj, mt,
                                ctx.problem.tube_options.between_fractions, batch)
            rows.cache[key] = {c.name: c for c in evaluate_check_points(
                rows.model, rows.traj, cp, names, rows.uncertainty, rows.derivatives)}
        got = rows.cache[key][constraint.name]
        order = np.argsort(batch, kind="stable")
        at = order[np.searchsorted(batch[order], points)]
        value_z, radius_z = constraint.value_z.copy(), constraint.radius_z.copy()
        value_z[points], radius_z[points] = got.value_z[at], got.radius_z[at]
        if ctx.tightened and (constraint.mode_index, constraint.name) in ctx.vanishing:
            radius_z[:len(ctx.problem.tube_options.between_fractions)] = 0.0
        exact = constraint.exact.copy()
        exact[points] = True
        return replace(constraint, value_z=value_z, radius_z=radius_z, exact=exact)

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        fractions = np.asarray(ctx.problem.tube_options.between_fractions)
        idx = (fine * np.arange(substeps)[:, None]
               + np.round(fine * fractions)[None, :]).astype(int).ravel()
        beta = grid_beta[:, idx].reshape(-1)
        if (block.mode_index, block.name) in ctx.vanishing:
            beta = beta.copy()
            beta[:fractions.size] = 0.0          # the first sub-step: untightened (evaluate)
        return beta


def refine_batch_key(mode_index: int, kind: str) -> tuple:
    """The :attr:`RowPass.cache` key of the points a refining pass makes exact in one mode
    and kind (every constraint's), so that a screened kind evaluates them in one batch: each
    point's partial step and rows are computed point by point, the same numbers in any
    batch (tests/solver/test_screening.py)."""
    return ("refine-batch", mode_index, kind)


def _interpolated(plan_z: Optional[np.ndarray], S: int, fractions) -> Optional[np.ndarray]:
    """(1 − φ) a(t_s) + φ a(t_s + h) at every check point from a plan row's derivative a
    (N·(S+1), n_z), in the check points' (k, s, φ) order."""
    if plan_z is None:
        return None
    a = plan_z.reshape(-1, S + 1, plan_z.shape[-1])
    phi = np.asarray(fractions, dtype=float)[None, None, :, None]
    out = (1.0 - phi) * a[:, :S, None, :] + phi * a[:, 1:, None, :]
    return out.reshape(-1, plan_z.shape[-1])
