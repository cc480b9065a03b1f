"""The rate of a constraint that vanishes at its mode's start, robustly positive (issue 33, lever 4).

A robust constraint c of mode j + 1 that is 0 on the guard surface after the reset for every
parameter (``RowContext.vanishing``: a leg force F = k(ℓ₀ − z) + a at touchdown with the leg
at rest length and the actuator unloaded, examples/clutched_leg_hopper.py) cannot carry a
tube at the switch instant: every system of the set has c = 0 at its own switch.  What keeps
such a system's c ≥ 0 right after its switch is the rate: c(τ_s + σ) ≈ ċ_s σ ≥ 0 for σ ≥ 0
when ċ_s > 0, whatever its switch time τ_s.  So this kind imposes, at the post mode's first
point (the reset state x⁺ with the mode's first input, eq. 13's Θ⁺ with the saltation),

    ċ − ρ_ċ ≥ 0,   ċ = c_t + c_x f⁺,   ρ_ċ = ‖ċ_θ D‖        (eqs. 6–7 on ċ, eq. 10's rate)

— every system of the first-order set enters the mode with c increasing — and the fixed-time
rows c − ρ_c − β ≥ 0 of the constraint start after the mode's first sub-step
(:mod:`sqp_robust.tubes.plan_points`, :mod:`sqp_robust.tubes.between_points`): inside it a
system that switched late is compared at a fixed time with one that switched early, and the
first-order tube (and the stencil's curvature) of c measures their different switch times,
not a violation.  The accurate replay of the tube check (:mod:`sqp_robust.solver.tube_check`)
still checks c on the samples over the whole mode.

The derivatives are those of the transversality rows (:func:`~sqp_robust.tubes.
transversality.rate_tube`: ∂ċ/∂z exact, ∂ρ_ċ/∂z with central differences of the exact ċ_y).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.tubes.continuous import _switch_side
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass
from sqp_robust.tubes.transversality import rate_tube

SUFFIX = ":rate"               # the rows' constraint name: the constraint's, with this suffix


def entry_rate_tube(model, traj, mode_index: int, name: str, uncertainty,
                    derivatives: str = "none"):
    """ċ of constraint ``name`` at mode ``mode_index``'s first point (after the reset of the
    switch before it), its tube ρ_ċ and, as asked, their z-derivatives."""
    mt, _, st = _switch_side(model, traj, mode_index - 1, post=True)
    mode = model.mode(mt.name)
    index = list(mode.constraint_names).index(name)

    def scalar(y, order):
        ev = mode.constraints(y, order)
        return type(ev)(ev.value[..., index], None if ev.jac is None else ev.jac[..., index, :],
                        None if ev.hess is None else ev.hess[..., index, :, :])

    return rate_tube(model, traj, st, mt.name, scalar, uncertainty, derivatives)


class EntryRate(RowKind):
    """ċ − ρ_ċ ≥ 0 at the start of the mode of every constraint that vanishes there
    (module docstring)."""

    name = "entry_rate"
    result_key = "check_points"
    scales_radius = False

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        if not ctx.tightened:
            return []
        return [RowBlock(i, c + SUFFIX, self.name, (0,), True)
                for i, c in sorted(ctx.vanishing)]

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        out = []
        for b in blocks:
            rate, rho, rate_z, rho_z = entry_rate_tube(
                rows.model, rows.traj, b.mode_index, b.name[:-len(SUFFIX)], rows.uncertainty,
                rows.derivatives)
            mt = rows.traj.modes[b.mode_index]
            out.append(PathConstraint(
                mt.name, b.mode_index, b.name, np.array([mt.t[0, 0]]), np.array([rate]),
                np.array([rho]), None if rate_z is None else rate_z[None],
                None if rho_z is None else rho_z[None], kind=self.name,
                intervals=np.array([0])))
        return out


__all__ = ["EntryRate", "entry_rate_tube", "SUFFIX"]
