"""Rows that are not finite, named: which row, where, and why (issue 33).

A linearised row with a NaN/Inf value, radius or derivative makes the SQP subproblem
meaningless (the QP refuses it as ``non_finite_data``).  The user must learn which row it is
and why, in one line: :func:`describe_non_finite` names the first such block — its kind,
mode, constraint and the times of its bad points — and, for the rows of a planned switch's
event-timing window (kinds ``ante``, ``post``, ``crossing``, ``transversality``), the
switch, its ρ_τ = ‖(∂τ/∂θ) D‖ (eq. 15), the window [τ − ρ_τ, τ + κρ_τ] against the ante
mode's extent, the guard rate ġ = g_t + g_x fᵃ (eq. 10) and the first time on the extended
ante branch where the mode's dynamics stop being finite (a Lagrangian mode's contact KKT
system singular there, :func:`branch_breakdown`).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.simulation.trajectory import PlannedTrajectory, SimulationError
from sqp_robust.tubes.continuous import (_switch_side, branch_substeps, partial_steps,
                                          switch_time_tube)
from sqp_robust.tubes.guard_crossing import STEPS as CROSSING_STEPS
from sqp_robust.tubes.guard_crossing import WINDOW_FACTOR as CROSSING_FACTOR
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.transversality import guard_rate_tube

WINDOW_KINDS = ("ante", "post", "crossing", "transversality")


class NonFiniteRowError(SimulationError):
    """A row of the NLP (or its derivative) is NaN/Inf; the message names it and why."""


def _bad_points(c: PathConstraint) -> tuple[np.ndarray, str]:
    """Indices of c's points with a non-finite value, radius or derivative, and which."""
    parts = [("value", c.value), ("tube radius", c.radius), ("derivative", c.value_z),
             ("radius derivative", c.radius_z)]
    bad, what = np.zeros(np.size(c.value), dtype=bool), []
    for name, a in parts:
        if a is None:
            continue
        flat = np.asarray(a, dtype=float).reshape(bad.size, -1)
        here = ~np.all(np.isfinite(flat), axis=1)
        if np.any(here):
            what.append(name)
        bad |= here
    return np.flatnonzero(bad), " and ".join(what)


def non_finite_blocks(constraints: Sequence[PathConstraint]) -> list[str]:
    """One line per constraint block with non-finite points: kind, mode, name, times."""
    out = []
    for c in constraints:
        idx, what = _bad_points(c)
        if idx.size:
            times = ", ".join(f"{t:.4g}" for t in np.asarray(c.t, dtype=float)[idx][:6])
            out.append(f"{c.kind} row {c.name!r} of mode {c.mode!r} ({what} at t = {times} s"
                       f"{', …' if idx.size > 6 else ''})")
    return out


def branch_breakdown(model: CompiledModel, traj: PlannedTrajectory, j: int, length: float,
                     post: bool = False) -> Optional[float]:
    """The first time on switch j's extended ante branch (post: the post branch backwards)
    within ``length`` of τ where the state or the mode's dynamics are not finite, in plan
    sub-steps with the held input (x alone); None when the branch is finite to its end."""
    mt, _, start = _switch_side(model, traj, j, post)
    if not np.isfinite(length) or length <= 0.0:
        return None
    h = float(mt.dt) / traj.layout.substeps
    steps = int(min(100000, np.ceil(length / h)))
    sign = -1.0 if post else 1.0
    x, t = start.x, start.t.astype(float)
    dynamics = model.mode(mt.name).dynamics
    with np.errstate(all="ignore"):
        for _ in range(steps):
            f = dynamics(model.stack(x[0], start.u[0], traj.p, float(t[0])), 0)[0].value
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(f))):
                return float(t[0])
            x = partial_steps(model, mt.name, type(start)(x, None, start.u, t), traj.p, None,
                              np.array([sign * h]))[0]
            t = t + sign * h
    return None if np.all(np.isfinite(x)) else float(t[0])


def _window_reason(model: CompiledModel, traj: PlannedTrajectory, j: int,
                   uncertainty: UncertaintySet, kind: str) -> str:
    """Why the rows of switch j's window are not finite (module docstring)."""
    ante, post = traj.layout.modes[j], traj.layout.modes[j + 1]
    mt = traj.modes[j]
    tau, begin = float(mt.t[-1, -1]), float(mt.t[0, 0])
    with np.errstate(all="ignore"):
        _, rho, _, _ = switch_time_tube(model, traj, j, uncertainty)
        rate = guard_rate_tube(model, traj, j, uncertainty)[0]
    far = CROSSING_FACTOR * rho
    text = (f"the {ante} → {post} switch at τ = {tau:.4g} s: ġ = {rate:.3g}, ρ_τ = {rho:.3g} s, "
            f"window [τ − ρ_τ, τ + {CROSSING_FACTOR:g}ρ_τ] = [{tau - rho:.4g}, {tau + far:.4g}] s "
            f"against the {ante} mode's [{begin:.4g}, {tau:.4g}] s")
    side_post = kind == "post"
    mode = traj.modes[j + 1] if side_post else mt
    h_plan = float(mode.dt) / traj.layout.substeps
    longest = far if kind == "crossing" else rho
    M = CROSSING_STEPS if kind == "crossing" else branch_substeps(longest, h_plan)
    if np.isfinite(longest) and longest / M > h_plan * (1 + 1e-9):
        text += (f"; the {mode.name} branch is integrated with {M} RK4 sub-steps of "
                 f"{longest / M:.3g} s, {longest / M / h_plan:.3g}× the plan's {h_plan:.3g} s")
    broke = branch_breakdown(model, traj, j, longest, post=side_post)
    if broke is not None:
        text += (f"; the extended {post if side_post else ante} branch stops being finite at "
                 f"t = {broke:.4g} s (the mode's dynamics are not defined there: a contact "
                 f"KKT system singular, a state its coordinates cannot hold)")
    if not np.isfinite(rho):
        text += "; ρ_τ itself is not finite (ġ = 0: a grazing switch)"
    return text + ("; a window wider than the mode can hold is a nearly grazing switch "
                   "(|ġ| small against ‖g_θ D‖): the plan is not robust there, start from a "
                   "guess whose switch is transversal")


def describe_non_finite(model: CompiledModel, traj: PlannedTrajectory,
                        uncertainty: UncertaintySet, constraints: Sequence[PathConstraint]
                        ) -> Optional[str]:
    """One line naming the first non-finite row block and why; None when all are finite."""
    for c in constraints:
        idx, _ = _bad_points(c)
        if not idx.size:
            continue
        line = non_finite_blocks([c])[0]
        rest = sum(1 for d in constraints if _bad_points(d)[0].size) - 1
        if rest:
            line += f" and {rest} more block{'s' if rest > 1 else ''}"
        if c.kind in WINDOW_KINDS and traj.sensitivity is not None:
            j = c.mode_index - 1 if c.kind == "post" else c.mode_index
            line += ": " + _window_reason(model, traj, j, uncertainty, c.kind)
        return "not finite: " + line
    return None


__all__ = ["NonFiniteRowError", "branch_breakdown", "describe_non_finite", "non_finite_blocks"]
