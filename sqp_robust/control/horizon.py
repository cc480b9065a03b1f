"""The shrinking horizon over the fixed mode sequence: the problem that remains from a measured
state, the plan the controller holds, and the shifted previous plan as the warm start.

At time t in planned mode m (entered at its actual switch time τ_m), the remaining problem
keeps the modes m … M−1 with their interval counts; its x₀ is the measured state and the
current mode's δt bound is the part of the mode's duration bound N_m·[δt_lo, δt_hi] not yet
used: δt ∈ [max(δt_lo − e/N_m, δt_min), max(δt_hi − e/N_m, δt_min)] with e = t − τ_m, so the
mode's total duration stays within the original bound (the later modes keep theirs).  The
cost Σ w‖u_k‖² counts intervals, not seconds: the current mode's input weights are scaled by
δt'/δt₀ (δt' the warm start's, δt₀ the initial plan's), the same cost per second of input as
the initial plan, so that the tail of a plan is (to the re-gridding) the re-solve's optimum
at the planned state.  Within
a phase the NLP structure is the same from period to period (only x₀, the first δt bound and
the guess change); a problem with fewer modes (after a switch) is another NLP.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import decision_bounds, plan_layout
from sqp_robust.replays.plan import ReplayPlan

MIN_DT = 1e-4      # s: the smallest δt of a re-solved mode (a mode at the end of its bound)


def remaining_problem(problem: Problem, first_mode: int, elapsed: float, x0,
                      weight_scale: float = 1.0) -> Problem:
    """The problem from planned mode ``first_mode`` on, from state ``x0``, ``elapsed`` s after
    the mode was entered, the mode's input weights × ``weight_scale`` (module docstring).
    ``first_mode`` = 0, ``elapsed`` = 0, scale 1 and the problem's x₀ give the problem
    itself."""
    if not 0 <= first_mode < len(problem.modes):
        raise ValueError(f"first_mode {first_mode} is not a planned mode of {problem.name}")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != problem.x0.shape or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0: expected {problem.x0.size} finite numbers, got {x0.tolist()!r}")
    modes = list(problem.modes[first_mode:])
    if elapsed > 0:
        first = modes[0]
        lo, hi = first.dt_bounds
        used = float(elapsed) / first.intervals
        bounds = (max(lo - used, MIN_DT), max(hi - used, MIN_DT * (1 + 1e-6)))
        modes[0] = replace(first, dt_bounds=bounds,
                           guess_dt=float(np.clip(first.guess_dt, *bounds)))
    if weight_scale != 1.0:
        if not weight_scale > 0:
            raise ValueError(f"weight_scale must be positive, got {weight_scale!r}")
        modes[0] = replace(modes[0], input_weights=modes[0].input_weights * weight_scale)
    kept = {m.name for m in modes}
    constraints = tuple(c for c in problem.constraints if c.mode in kept)
    return replace(problem, modes=tuple(modes), x0=x0, constraints=constraints)


def rekeyed_backoff(backoff: Optional[dict], first_mode: int) -> Optional[dict]:
    """A back-off {(mode index, constraint, kind): β} of the whole problem, keyed for the
    problem from ``first_mode`` on (the earlier modes' entries dropped)."""
    if backoff is None:
        return None
    return {(i - first_mode, *rest): np.asarray(b, dtype=float)
            for (i, *rest), b in backoff.items() if i >= first_mode}


@dataclass(frozen=True, eq=False)
class HeldPlan:
    """The plan the controller holds: solved at time ``t0`` from planned mode ``first_mode`` on
    (global indices of the original problem's mode sequence), its decision vector ``z`` on the
    remaining problem's layout and the plan to replay."""

    first_mode: int
    t0: float
    z: np.ndarray
    problem: Problem
    replay_plan: ReplayPlan

    @classmethod
    def of(cls, problem: Problem, first_mode: int, t0: float, z) -> "HeldPlan":
        """The plan of decision vector z of ``problem`` (a remaining problem) starting at t0."""
        z = np.asarray(z, dtype=float).copy()
        plan = ReplayPlan.from_decision(problem, plan_layout(problem), z, t0)
        return cls(int(first_mode), float(t0), z, problem, plan)

    @property
    def end(self) -> float:
        """The planned horizon end."""
        return float(self.replay_plan.mode_starts[-1])

    def segment(self, mode: int, start: float, stop: float) -> ReplayPlan:
        """The replay of this plan from global mode ``mode`` over [start, stop]."""
        return self.replay_plan.segment(mode - self.first_mode, start, stop)


def shifted_guess(held: HeldPlan, problem: Problem, mode: int, t: float) -> np.ndarray:
    """The warm start of the re-solve at time t in global mode ``mode`` (``problem``: the
    remaining problem from ``mode``): the held plan shifted to t.

    The current mode's N intervals cover what the held plan has left of it, from t to its
    planned end (δt = that / N, clipped to the new bounds), each with the held input at its
    midpoint (held before the mode's planned start and past its end, as the replay does); the
    later modes keep the held plan's inputs and δt.  Clipped to the bounds."""
    plan = held.replay_plan
    local = mode - held.first_mode
    layout = plan_layout(problem)
    lower, upper = decision_bounds(problem)
    inputs, dts = [], []
    for j in range(len(problem.modes)):
        i = local + j
        if j == 0:
            n = problem.modes[0].intervals
            left = plan.mode_starts[i + 1] - t
            dt = float(np.clip(left / n, *problem.modes[0].dt_bounds))
            mid = t + dt * (np.arange(n) + 0.5)
            k = np.clip(np.floor((mid - plan.mode_starts[i]) / plan.dts[i]), 0,
                        plan.intervals[i] - 1).astype(int)
            inputs.append(plan.inputs[i][k])
            dts.append(dt)
        else:
            inputs.append(plan.inputs[i])
            dts.append(plan.dts[i])
    return np.clip(layout.pack(inputs, dts), lower, upper)


def replanning(problem: Problem, held: HeldPlan, mode: int, t: float, elapsed: float, x,
               initial_dt: Optional[float]) -> tuple[Problem, np.ndarray]:
    """The remaining problem at time t in global ``mode`` (entered ``elapsed`` s ago) from the
    measured state x, and its warm start: the held plan shifted to t; the mode's weights
    scaled by δt'/``initial_dt`` (module docstring; None: not scaled)."""
    rem = remaining_problem(problem, mode, elapsed, x)
    z0 = shifted_guess(held, rem, mode, t)
    if initial_dt is None:
        return rem, z0
    scale = float(z0[plan_layout(rem).dt_index(0)]) / initial_dt
    return remaining_problem(problem, mode, elapsed, x, scale), z0
