"""No unplanned switch inside a mode: the guard's valleys kept clear by their tube (issue 33).

A planned mode j ends when the guard g of its transition j → j+1 falls through 0 at τ.  The
event-timing window (eq. 15, :mod:`sqp_robust.tubes.event_windows`) covers a system of the
set that switches a little early or late, near τ.  It does not cover a guard that dips
towards 0 *earlier* in the mode and rises again — a swing foot that scuffs the ground at
mid-stance (examples/biped_step.py, first-order plan: the swing foot's height is 0 — its row
active — at t = 0.18 s, its tube 6.6 mm, and half of the set touches down there, 0.3 s before
the planned touchdown; every such sample then fails).  There the nominal plan meets g ≥ 0 (the guard's
own constraint is imposed without a tube: 0 at the switch by construction) but a system of
the set switches where no switch is planned.

So the contact-robust tube imposes the guard's constraint — a constraint of mode j equal to
the guard of j → j+1 (:func:`~sqp_robust.tubes.continuous.guard_constraints`) that the user
marks robust (the zero-at-switch check refused that until now; non-robust, it keeps g ≥ 0
without a tube, as before) — with its tube, g − ρ_g − β ≥ 0 (eqs. 6–7; β the
second-order back-off of the other rows, :mod:`sqp_robust.solver.backoff`, from the plan
re-simulated at the stencil's samples, :func:`clearance_samples`), at the plan points of the
guard's *valleys*: every point after the initial stretch where the nominal g does not fall
(the departure, e.g. a foot rising after liftoff from g = 0) and before the final stretch
where it does not rise (the approach to the planned switch, which the window covers; there
g − ρ_g ≈ |ġ|(τ − t − ρ_τ) < 0 inside the window by construction).  On a guard without a
valley — it rises, then falls to its switch, as a hopper's foot in flight — no point is
tightened.  The first-order tube (no event-timing window) gives it no tube at all, and it
has no between-point rows.  (On for every exit guard, it moved two_mass_hopper, whose
valleys are harmless, from solved to failed: so it is the user's choice per guard.)  The stretches are taken from the current plan
at each evaluation (a point changes side at a local maximum of g, where its clearance is
largest).

Not covered (measured on the biped, docs/notes/2026-12-25-biped-step.md): a *shoulder* on
the approach — g nearly flat a few millimetres above 0, then falling to the switch — where
systems of the set that sink lower touch down far earlier than eq. 15's ρ_τ says (0.15 s
against ρ_τ ≈ 6 ms).  Tightening the approach up to τ − 2ρ_τ as well removed those, but
its solve then stalled in the tube check's re-solve (100 iterations); not kept.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sqp_robust.problem.layout import plan_layout
from sqp_robust.tubes.continuous import PointStates, guard_constraints, partial_steps
from sqp_robust.tubes.path import PathConstraint

# the guard's relative wiggle ignored when finding where it rises or falls
MONOTONE_TOLERANCE = 1e-9


def guard_valley(values: np.ndarray) -> np.ndarray:
    """Mask of the points of a guard's sequence of values ``values`` (the plan points of its
    mode, in time order) that lie strictly between the initial stretch where it does not
    fall and the final stretch where it does not rise (module docstring); all False for a
    guard that rises, then falls."""
    g = np.asarray(values, dtype=float)
    n = g.size
    mask = np.zeros(n, dtype=bool)
    if n < 3:
        return mask
    tol = MONOTONE_TOLERANCE * (1.0 + float(np.max(np.abs(g))))
    step = np.diff(g)
    falls = np.flatnonzero(step < -tol)          # steps where g falls
    rises = np.flatnonzero(step > tol)           # steps where g rises
    if not len(falls) or not len(rises):
        return mask
    first = int(falls[0])                        # last point of the departure
    last = int(rises[-1]) + 1                    # first point of the approach
    if last > first + 1:
        mask[first + 1:last] = True
    return mask


def with_clearance(c: PathConstraint, valleys: bool = True) -> PathConstraint:
    """The guard's constraint with its tube only at its valley's points (:func:`guard_valley`);
    none elsewhere: c ≥ 0 there.  ``valleys`` False (a tube without the event-timing
    window: the first-order tube): no tube at any point."""
    keep = guard_valley(c.value) if valleys else np.zeros(c.value.size, dtype=bool)
    radius = np.where(keep, c.radius, 0.0)
    radius_z = None if c.radius_z is None else np.where(keep[:, None], c.radius_z, 0.0)
    return replace(c, radius=radius, radius_z=radius_z)


def guard_clearance_constraints(problem, model, y_ref: np.ndarray) -> frozenset:
    """(mode index, name) of every robust constraint of a mode that is the guard of its
    planned exit (:func:`~sqp_robust.tubes.continuous.guard_constraints`, at points
    scattered around ``y_ref``): the rows that keep the guard's valleys clear."""
    names = problem.mode_names
    out = set()
    for j in range(len(names) - 1):
        robust = [c.name for c in problem.constraints if c.mode == names[j] and c.tightened]
        out.update((j, n) for n in guard_constraints(model, names[j], names[j + 1], robust,
                                                     y_ref))
    return frozenset(out)


def clearance_samples(problem, z: np.ndarray, offsets: np.ndarray, keys) -> dict:
    """{(mode index, name): (n_samples, N·(S+1))}: the guard's constraint at every plan point
    of its mode on the plan re-simulated at p_n + s·Δp for every row s of ``offsets`` —
    the plan's RK4 sub-steps batched over the samples (the planned simulation's arithmetic),
    each mode continued to its planned end whatever its guard does (a sample whose value
    falls below 0 in a valley switches there in the replay) and the planned resets between
    modes.  ``keys``: the (mode index, name) wanted."""
    keys = sorted(keys)
    if not keys:
        return {}
    model = problem.compiled_model()
    layout = plan_layout(problem)
    inputs, dts = layout.unpack(z)
    P = problem.p_nominal + np.asarray(offsets, dtype=float) * problem.delta_max
    n, S = len(P), layout.substeps
    x, t = np.repeat(np.asarray(problem.x0, dtype=float)[None], n, axis=0), np.zeros(n)
    out = {}
    for i in range(max(k[0] for k in keys) + 1):
        names = [name for j, name in keys if j == i]
        mode = model.mode(layout.modes[i])
        index = [list(mode.constraint_names).index(name) for name in names]
        h = np.full(n, dts[i] / S)
        points = []
        for u_k in inputs[i]:
            u = np.repeat(u_k[None], n, axis=0)
            for s in range(S + 1):
                if names:
                    points.append(mode.constraints(model.stack(x, u, P, t), 0).value[:, index])
                if s < S:
                    x = partial_steps(model, layout.modes[i], PointStates(x, None, u, t), P,
                                      None, h)[0]
                    t = t + h
        for k, name in enumerate(names):
            out[(i, name)] = np.stack([v[:, k] for v in points], axis=1)
        if i + 1 < len(layout.modes):
            tr = model.transition(layout.modes[i], layout.modes[i + 1])
            x = tr.reset(model.stack(x, u, P, t), 0).value
    return out


def clearance_backoff(problem, z: np.ndarray, offsets: np.ndarray, keys, rule) -> dict:
    """β {(mode index, name, "constraint"): (N·(S+1),)} of the clearance rows: ``rule``
    (values (n_samples, n_points) → β (n_points,), the back-off's rule of the other rows,
    :mod:`sqp_robust.solver.backoff`) at the valley's points of the nominal sample (the first
    row of ``offsets`` must be s = 0), 0 elsewhere (no tube there)."""
    out = {}
    for (i, name), values in clearance_samples(problem, z, offsets, keys).items():
        beta = np.where(guard_valley(values[0]), rule(values), 0.0)
        out[(i, name, "constraint")] = np.nan_to_num(beta, nan=0.0)
    return out


__all__ = ["guard_valley", "with_clearance", "guard_clearance_constraints",
           "clearance_samples", "clearance_backoff", "MONOTONE_TOLERANCE"]
