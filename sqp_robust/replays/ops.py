"""One planned mode of a replay, batched over samples: its field, DOPRI5 and RK4 steps, guard,
reset and checked constraints (compiled where it can be); the input a sample gets on entering
a mode and the guard arming rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from sqp_robust import kernels as compiled_kernels
from sqp_robust.compiled.model import CompiledMode, CompiledModel, CompiledTransition
from sqp_robust.kernels import ModeKernels, mode_kernels
from sqp_robust.replays import dopri5
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.simulation.flow import RK4_NODES, RK4_TABLEAU, rk4


@dataclass(frozen=True, eq=False)
class ModeOps:
    """Batched flow, guard, reset and checked constraints of one mode of the plan."""

    model: CompiledModel
    mode: CompiledMode
    transition: Optional[CompiledTransition]   # to the next planned mode (None: last mode)
    check_index: np.ndarray                    # columns of mode.constraints(…) that are checked
    check_labels: np.ndarray                   # their failure labels (object array)
    check_names: np.ndarray                    # their constraint names (object array)
    check_slots: np.ndarray                    # their positions in ReplayPlan.checks
    kernels: Optional[ModeKernels] = None      # compiled field and constraints, or NumPy
    guard_point: Optional[object] = None       # the guard's jitted point function, or None
    impact_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    impact_labels: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    # ↑ the checked constraints of the transition out of this mode (its impact), their labels

    def field(self, x, u, p, t):
        """The mode's vector field ẋ at (x, u, p, t), batched."""
        y = self.model.stack(x, u, p, t)
        if self.kernels is not None:
            return self.kernels.field(y)[0]
        return self.mode.dynamics(y)[0].value

    def dopri5_step(self, x, u, p, t, h, k_first):
        """One DOPRI5 step of the batch (:func:`sqp_robust.replays.dopri5.step`), compiled if it can."""
        if self.kernels is not None:
            x_new, K = self.kernels.rk_step(dopri5.TABLEAU, x, u, p, t, h, k_first)
            return dopri5.finish(x, x_new, K, h)
        return dopri5.step(lambda xs, ts: self.field(xs, u, p, ts), x, t, h, k_first)

    def flow(self, x, u, p, t, h):
        """One RK4 step of per-sample length h (n,) from (x, t): the combinator of the
        planned simulation (:func:`sqp_robust.simulation.planned.rk4`) on the batched state (compiled,
        on the same tableau, when it can)."""
        if self.kernels is not None and x.ndim == 2 and np.ndim(u) == 2 and np.ndim(p) == 2:
            n = x.shape[0]
            shape = lambda a, k: np.broadcast_to(a, (n, k))  # noqa: E731
            return self.kernels.rk_step(RK4_TABLEAU, x, shape(u, u.shape[-1]),
                                        shape(p, p.shape[-1]), np.broadcast_to(t, (n,)),
                                        np.broadcast_to(h, (n,)))[0]
        hh = h[..., None]
        return rk4(x, lambda X, j: hh * self.field(X, u, p, t + RK4_NODES[j] * h))

    def guard(self, x, u, p, t):
        return self.transition.guard(self.model.stack(x, u, p, t)).value

    def reset(self, x, u, p, t):
        return self.transition.reset(self.model.stack(x, u, p, t)).value

    def impact_failures(self, x, u, p, t):
        """At the switch out of this mode: per sample the first checked impact constraint
        (its position in ``impact_index``) that is negative, −1 where none; and the values
        of all the transition's constraints (n, n_c)."""
        c = self.transition.constraints(self.model.stack(x, u, p, t)).value
        bad = c[:, self.impact_index] < 0
        return np.where(bad.any(axis=1), np.argmax(bad, axis=1), -1), c

    def checks(self, x, u, p, t):
        """Checked constraint values (…, n_checks)."""
        y = self.model.stack(x, u, p, t)
        if self.kernels is not None and self.kernels.constraints_point is not None:
            return self.kernels.constraints(y)[..., self.check_index]
        return self.mode.constraints(y).value[..., self.check_index]


def mode_ops(model: CompiledModel, plan: ReplayPlan) -> tuple[ModeOps, ...]:
    unknown = [f"{m}.{c}" for m, c, _ in plan.checks
               if m not in plan.modes or c not in model.mode(m).constraint_names]
    unknown += [f"switch {j}: {c}" for j, c, _ in plan.impacts
                if not 0 <= j < plan.n_modes - 1
                or c not in model.transition(plan.modes[j], plan.modes[j + 1]).constraint_names]
    if unknown:
        raise ValueError(f"checked constraints {', '.join(unknown)} are not constraints of a "
                         f"planned mode or impact of model {model.name}")
    ops = []
    for i, name in enumerate(plan.modes):
        mode = model.mode(name)
        checks = [(mode.constraint_names.index(c), label) for m, c, label in plan.checks
                  if m == name]
        slots = [j for j, (m, _, _) in enumerate(plan.checks) if m == name]
        tr = model.transition(name, plan.modes[i + 1]) if i + 1 < plan.n_modes else None
        impacts = [(tr.constraint_names.index(c), label) for j, c, label in plan.impacts
                   if j == i]
        ops.append(ModeOps(model, mode, tr, np.array([c for c, _ in checks], dtype=int),
                            np.array([label for _, label in checks], dtype=object),
                            np.array([mode.constraint_names[c] for c, _ in checks], dtype=object),
                            np.array(slots, dtype=np.int64), mode_kernels(model, mode),
                            compiled_kernels.guard_point(model, tr),
                            np.array([c for c, _ in impacts], dtype=int),
                            np.array([label for _, label in impacts], dtype=object)))
    return tuple(ops)


def check_impact(op: ModeOps, outcome, samples, i: int, x, u, p, t) -> None:
    """Samples ``samples`` switching out of planned mode i at (x⁻, u⁻, p, t): a negative
    checked impact constraint (the impulse outside its cone) is their failure at t; the
    values are recorded in ``outcome.impact_values[i]``."""
    if not op.impact_index.size or not len(samples):
        return
    samples = np.asarray(samples)
    first, c = op.impact_failures(x, u, p, t)
    if outcome.impact_values is None:
        outcome.impact_values = {}
    outcome.impact_values.setdefault(i, np.full((len(outcome.failure), c.shape[1]), np.nan))
    outcome.impact_values[i][samples] = c
    bad = first >= 0
    if bad.any():
        names = np.array(op.transition.constraint_names, dtype=object)[op.impact_index]
        rows = np.nonzero(bad)[0]
        outcome.fail(samples[rows], op.impact_labels[first[rows]],
                     np.broadcast_to(t, first.shape)[rows], i, names[first[rows]],
                     c[rows, op.impact_index[first[rows]]])


def entry_input(ops: Sequence[ModeOps], plan: "ReplayPlan", i: int, x, p, t) -> np.ndarray:
    """The input of planned mode i for samples entering it at t (n,) in state x.

    Open loop: the interval's feed-forward.  Closed loop: the law sampled as the plan does, at
    the sub-step start t_s with the state carried back to t_s along the mode's field (a late
    switch gets the input eq. 13 assumes).
    """
    t = np.broadcast_to(np.asarray(t, dtype=float), (len(x),))
    if not plan.closed_loop:
        return plan.applied_inputs(i, t, x)
    T, h = plan.mode_starts[i], plan.dts[i] / plan.substeps
    last = T + h * (plan.intervals[i] * plan.substeps - 1)
    t_s = np.clip(T + h * np.floor((t - T) / h + 1e-9), T, last)
    k = np.clip(((t_s - T) / plan.dts[i] + 1e-9).astype(int), 0, plan.intervals[i] - 1)
    f = ops[i].field(x, plan.inputs[i][k], p, t)
    return plan.applied_inputs(i, t_s, x - f * (t - t_s)[:, None])


def guard_armed(op: ModeOps, x, u, p, t) -> np.ndarray:
    """Whether the mode's watched guard is > 0 at (x, u, p, t) (the last mode has none)."""
    if op.transition is None:
        return np.zeros(len(x), dtype=bool)
    return op.guard(x, u, p, t) > 0
