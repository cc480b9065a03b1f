"""The plant: the true hybrid system at one sample's own parameters, advanced one period at a
time from its state by the accurate replay (error-controlled DOPRI5 with event location,
:mod:`sqp_robust.replays`) of the plan the controller holds — a segment replay
(:meth:`~sqp_robust.replays.plan.ReplayPlan.segment`) with the replay's rules: guard arming,
the first failure of a checked constraint with its label, a missed contact at the plan's end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.control.horizon import HeldPlan
from sqp_robust.compiled.model import CompiledModel
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions


@dataclass(frozen=True)
class PlantStep:
    """The plant after one period: state, global mode and time at the period's end, the
    switches in the period (global mode left, time), the failure if any (label, time, global
    mode, constraint, value) and ∫ Σ w u² dt of the applied inputs over the period."""

    x: np.ndarray
    mode: int
    t: float
    switches: tuple[tuple[int, float], ...]
    failure: Optional[tuple[str, float, int, Optional[str], float]]
    effort: float


def advance(model: CompiledModel, held: HeldPlan, p, x, mode: int, t: float, stop: float,
            options: IntegratorOptions, weights) -> PlantStep:
    """The true system at parameters p from (x, global mode, t) to ``stop`` (clipped to the
    held plan's end) under the held plan's inputs; ``weights`` per global mode (n_u,)."""
    seg = held.segment(mode, t, stop)
    run = replay(model, seg, np.asarray(p, dtype=float)[None], record=False,
                 x0_samples=np.asarray(x, dtype=float)[None], options=options)
    switch_times = run.switch_times[0]
    switches = tuple((mode + j, float(s)) for j, s in enumerate(switch_times) if np.isfinite(s))
    failure = None
    if run.failure[0] is not None:
        failure = (str(run.failure[0]), float(run.failure_time[0]),
                   mode + int(run.failure_mode[0]),
                   None if run.failure_constraint[0] is None else str(run.failure_constraint[0]),
                   float(run.failure_value[0]))
    end = seg.replay_end if failure is None else failure[1]
    effort = input_effort(seg, t, end, switch_times, [weights[mode + j]
                                                       for j in range(seg.n_modes)])
    return PlantStep(np.array(run.final_x[0]), mode + int(run.final_mode[0]),
                     float(end), switches, failure, effort)


def input_effort(seg, start: float, stop: float, switch_times, weights) -> float:
    """∫ Σ_a w_a u_a² dt over [start, stop] of a segment's open-loop inputs, each planned mode's
    input applied while the sample is in it (between its switch times): exact for the
    piecewise-constant inputs (every interval end is a breakpoint)."""
    if seg.closed_loop:
        raise ValueError("input effort of a closed-loop (feedback) plan is not computed")
    bounds = [start] + [float(s) for s in switch_times if np.isfinite(s)]
    total = 0.0
    for j in range(len(bounds)):
        a, b = bounds[j], (bounds[j + 1] if j + 1 < len(bounds) else stop)
        b = min(b, stop)
        if b <= a:
            continue
        T, dt, u = seg.mode_starts[j], seg.dts[j], seg.inputs[j]
        grid = T + dt * np.arange(1, len(u))
        cuts = np.concatenate([[a], grid[(grid > a) & (grid < b)], [b]])
        mid = 0.5 * (cuts[:-1] + cuts[1:])
        k = np.clip(np.floor((mid - T) / dt), 0, len(u) - 1).astype(int)
        total += float(np.sum((u[k] ** 2 @ np.asarray(weights[j])) * np.diff(cuts)))
    return total


def checked_values(model: CompiledModel, held: HeldPlan, p, x, mode: int, t: float) -> dict:
    """{constraint: value} of the checked constraints of global ``mode`` at (x, t), with the
    input the held plan applies there (for traces and figures)."""
    from sqp_robust.replays.ops import mode_ops

    seg = held.segment(mode, t, min(t + 1e-9, held.end)) if t < held.end else \
        held.segment(mode, held.end - 1e-9, held.end)
    op = mode_ops(model, seg)[0]
    if not op.check_index.size:
        return {}
    x, p = np.asarray(x, dtype=float)[None], np.asarray(p, dtype=float)[None]
    u = seg.applied_inputs(0, np.array([t]), x)
    values = op.checks(x, u, p, np.array([t]))[0]
    return {str(name): float(v) for name, v in zip(op.check_names, values)}
