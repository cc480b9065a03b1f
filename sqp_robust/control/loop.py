"""The closed loop: the controller re-plans at the nominal parameters from the state the true
system reaches, every period T, over the remaining modes (shrinking horizon); the plant is the
accurate replay at each sample's own parameters (:mod:`sqp_robust.control.plant`).

One sample's run, period k at time t_k = k·T (global mode m, entered at τ_m):

1. the plant advances from (x_k, m, t_k) to min(t_k + T, plan end) under the held plan's
   inputs; it may switch (earlier or later than planned) or fail (the replay's labels, the
   sample's run ends there);
2. the phase is re-identified from the true system (the mode it is in, entered when it
   switched), and the remaining problem from x_{k+1} is re-solved (full, or one RTI
   iteration) from the shifted held plan (:func:`~sqp_robust.control.horizon.shifted_guess`);
3. a solved plan is held from t_{k+1}; a re-solve that fails keeps the held plan's inputs
   (the period's record says ``kept``, and the log line says so).

The run ends at the held plan's end, where a sample not in the last planned mode has missed
its contact (the replay's rule).  With T ≥ the horizon the plant replays the initial plan in
one segment: the open-loop replay.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sqp_robust.control.horizon import HeldPlan, replanning
from sqp_robust.control.plant import advance, checked_values
from sqp_robust.control.replan import PlanSolvers, resolve
from sqp_robust.problem.description import Problem
from sqp_robust.replays.options import IntegratorOptions

END_TOLERANCE = 1e-9     # s: a period ending this close to the plan's end ends the run
MIN_LEFT = 1e-3          # s: no re-solve when less than this is left of the plan


@dataclass(frozen=True)
class PeriodRecord:
    """One period of a sample's run: its start time, the global mode the re-solve started in,
    the re-solve's wall and process CPU time, iterations and status, and whether its plan was
    taken."""

    t: float
    mode: int
    solve_s: float
    iterations: int
    status: str
    taken: bool
    solve_cpu_s: float = float("nan")
    rti_step: str = ""       # RTI: "full", or "line_search" when the safeguard fell back
    note: str = ""           # RTI: what the safeguard saw when it fell back

    def to_json(self) -> dict:
        out = {"t": self.t, "mode": self.mode, "solve_s": self.solve_s,
               "solve_cpu_s": self.solve_cpu_s, "iterations": self.iterations,
               "status": self.status, "taken": self.taken}
        if self.rti_step:
            out["rti_step"] = self.rti_step
        if self.note:
            out["note"] = self.note
        return out


@dataclass(frozen=True)
class SampleRun:
    """One sample's closed-loop run: its parameters, the executed trajectory at the period
    boundaries (t, x, global mode), the actual switch times, the failure (label, time, mode,
    constraint, value) or None, ∫ Σ w u² dt, the terminal cost at the run's end and the
    periods' re-solves."""

    p: np.ndarray
    t: np.ndarray
    x: np.ndarray
    mode: np.ndarray
    switch_times: np.ndarray
    failure: Optional[tuple]
    effort: float
    terminal_cost: float
    periods: tuple[PeriodRecord, ...] = field(default=())
    trace: tuple[dict, ...] = ()     # with ``trace``: (t, mode, x, checks) points

    @property
    def failed(self) -> bool:
        return self.failure is not None

    @property
    def kept(self) -> int:
        """Periods whose re-solve failed (the held plan's inputs kept)."""
        return sum(1 for r in self.periods if not r.taken)

    def to_json(self) -> dict:
        fail = None if self.failure is None else dict(zip(
            ("label", "time", "mode", "constraint", "value"), self.failure))
        return {"p": self.p.tolist(), "t": self.t.tolist(), "x": self.x.tolist(),
                "mode": self.mode.tolist(), "switch_times": self.switch_times.tolist(),
                "failure": fail, "effort": self.effort, "terminal_cost": self.terminal_cost,
                "periods": [r.to_json() for r in self.periods],
                **({"trace": list(self.trace)} if self.trace else {})}


@dataclass
class Controller:
    """What every sample's run shares: the problem, the plant's integrator, the solvers, and the
    initial plan (solved once at the nominal parameters from the problem's x₀)."""

    problem: Problem
    solvers: PlanSolvers
    initial: HeldPlan
    options: IntegratorOptions = field(default_factory=IntegratorOptions)
    log: Optional[Callable[[str], None]] = None

    @property
    def weights(self) -> list:
        return [m.input_weights for m in self.problem.modes]

    def terminal_cost(self, x) -> float:
        r = np.asarray(x, dtype=float) - self.problem.terminal_target
        return float(np.sum(self.problem.terminal_weights * r * r))


def run_sample(ctrl: Controller, p, period: float, sample: int = 0, trace: int = 0
               ) -> SampleRun:
    """One sample's closed loop at parameters p (module docstring).  ``trace`` > 0: each
    period is replayed in that many pieces (the same inputs; the step sequence of the error
    control changes, to its tolerance) and every piece's end recorded with its checked
    constraints — for figures."""
    problem, model = ctrl.problem, ctrl.problem.compiled_model()
    M = len(problem.modes)
    held, x, mode, t = ctrl.initial, problem.x0.copy(), 0, held_start(ctrl)
    entered = np.full(M, np.nan)
    entered[0] = t
    times, states, modes, periods = [t], [x.copy()], [0], []
    effort, failure, points = 0.0, None, []
    while True:
        stop, pieces = min(t + period, held.end), max(trace, 1)
        for end in [t + (stop - t) * (j + 1) / pieces for j in range(pieces - 1)] + [stop]:
            step = advance(model, held, p, x, mode, t, end, ctrl.options, ctrl.weights)
            effort += step.effort
            for left, when in step.switches:
                entered[left + 1] = when
            x, mode, t, failure = step.x, step.mode, step.t, step.failure
            if trace:
                points.append({"t": t, "mode": mode, "x": x.tolist(),
                               "checks": checked_values(model, held, p, x, mode, t)})
            if failure is not None:
                break
        times.append(t), states.append(x.copy()), modes.append(mode)
        if failure is not None or t >= held.end - END_TOLERANCE:
            break
        if held.end - t < MIN_LEFT:
            continue
        rem, z0 = replanning(problem, held, mode, t, t - entered[mode], x,
                             ctrl.initial.replay_plan.dts[mode])
        out = resolve(ctrl.solvers, rem, mode, z0)
        periods.append(PeriodRecord(t, mode, out.seconds, out.iterations, out.status,
                                    out.taken, out.cpu_seconds, out.rti_step, out.note))
        if out.note and ctrl.log is not None:
            ctrl.log(f"sample {sample}: RTI at t={t:.4f} s: {out.note}")
        if out.taken:
            held = HeldPlan.of(rem, mode, t, out.result.z)
        elif ctrl.log is not None:
            ctrl.log(f"sample {sample}: re-solve at t={t:.4f} s (mode "
                     f"{problem.modes[mode].name}) {out.status}; the previous plan's inputs "
                     "are kept")
    return SampleRun(np.asarray(p, dtype=float), np.array(times), np.array(states),
                     np.array(modes), entered[1:], failure, effort, ctrl.terminal_cost(x),
                     tuple(periods), tuple(points))


def held_start(ctrl: Controller) -> float:
    return ctrl.initial.t0
