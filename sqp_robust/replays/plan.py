"""The plan being replayed: mode sequence, grid, inputs (and a feedback law), the checked
constraints and their failure labels."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.results.solve_result import as_solve_result


IMPACT_FAILURE = "impact_slip"


def problem_checks(problem: Problem) -> tuple[tuple[str, str, str], ...]:
    """(mode, constraint, failure label) of the problem's constraints that have a label."""
    return tuple((c.mode, c.name, c.failure) for c in problem.constraints if c.failure)


def problem_impact_checks(problem: Problem) -> tuple[tuple[int, str, str], ...]:
    """(switch j, constraint, failure label) of every planned impact's own constraints (its
    impulse cone, issue 37) when the problem's tube imposes them (``tube.impact_cone``)."""
    if not problem.tube_options.impact_cone:
        return ()
    model = problem.compiled_model()
    names = problem.mode_names
    return tuple((j, c, IMPACT_FAILURE) for j in range(len(names) - 1)
                 for c in model.transition(names[j], names[j + 1]).constraint_names)


@dataclass(frozen=True, eq=False)
class ReplayPlan:
    """What an open-loop replay needs of a plan: mode sequence, grid, inputs, checks.

    ``inputs[i]`` is (N_i, n_u); ``checks`` lists (mode, constraint name, failure label) in
    priority order (ties at one instant go to the one listed first); ``impacts`` lists
    (switch j, constraint of its transition, failure label): checked on the impact impulse
    at every sample's switch out of planned mode j.  ``window`` (start, stop): the replay
    covers only [start, stop] ⊆ the planned horizon [T_0, T_M] — a segment from a measured
    state, mode 0 of this plan the sample's mode at ``start`` (:meth:`segment`;
    model-predictive control, :mod:`sqp_robust.control`); None: the whole horizon.
    """

    modes: tuple[str, ...]
    intervals: tuple[int, ...]
    dts: tuple[float, ...]
    inputs: tuple[np.ndarray, ...]
    x0: np.ndarray
    substeps: int = 4
    t0: float = 0.0
    checks: tuple[tuple[str, str, str], ...] = ()
    missed_contact_failure: str = "missed_touchdown"
    gains: Optional[tuple[np.ndarray, ...]] = None       # per mode (N, S, n_u, n_x)
    reference: Optional[tuple[np.ndarray, ...]] = None   # per mode (N, S+1, n_x): planned x
    impacts: tuple[tuple[int, str, str], ...] = ()
    window: Optional[tuple[float, float]] = None         # (start, stop) of a segment replay

    def __post_init__(self):
        inputs = tuple(np.atleast_2d(np.asarray(u, dtype=float)) for u in self.inputs)
        setter = object.__setattr__
        setter(self, "modes", tuple(self.modes))
        setter(self, "intervals", tuple(int(n) for n in self.intervals))
        setter(self, "dts", tuple(float(d) for d in self.dts))
        setter(self, "inputs", inputs)
        setter(self, "x0", np.asarray(self.x0, dtype=float).reshape(-1))
        setter(self, "checks", tuple(tuple(c) for c in self.checks))
        setter(self, "impacts", tuple((int(j), c, label) for j, c, label in self.impacts))
        M = len(self.modes)
        if not M or len(self.intervals) != M or len(self.dts) != M or len(inputs) != M:
            raise ValueError(f"plan needs one entry per mode in intervals, dts and inputs; got "
                             f"{M} modes, {len(self.intervals)} intervals, {len(self.dts)} dts, "
                             f"{len(inputs)} input arrays")
        for name, n, dt, u in zip(self.modes, self.intervals, self.dts, inputs):
            if n < 1 or u.shape[0] != n:
                raise ValueError(f"mode {name}: {u.shape[0]} input rows for {n} intervals")
            if not dt > 0:
                raise ValueError(f"mode {name}: dt must be positive, got {dt}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {self.substeps}")
        if (self.gains is None) != (self.reference is None):
            raise ValueError("a closed-loop plan needs both gains and the reference trajectory")
        if self.gains is not None:
            setter(self, "gains", tuple(np.asarray(K, dtype=float) for K in self.gains))
            setter(self, "reference", tuple(np.asarray(r, dtype=float) for r in self.reference))
            for name, n, K, r in zip(self.modes, self.intervals, self.gains, self.reference):
                if K.shape[:2] != (n, self.substeps) or r.shape[:2] != (n, self.substeps + 1):
                    raise ValueError(f"mode {name}: gains {K.shape} / reference {r.shape} do "
                                     f"not match {n} intervals of {self.substeps} sub-steps")
        if self.window is not None:
            start, stop = (float(v) for v in self.window)
            if not (np.isfinite(start) and start < stop <= self.mode_starts[-1] + 1e-12):
                raise ValueError(f"window ({start}, {stop}) must be an interval ending by the "
                                 f"planned horizon end {self.mode_starts[-1]}")
            setter(self, "window", (start, stop))

    @classmethod
    def from_result(cls, result, problem: Optional[Problem] = None) -> "ReplayPlan":
        """The plan of a solve result (a :class:`~sqp_robust.results.solve_result.SolveResult`,
        or its JSON: read with the model of ``problem`` when that is a user's model).

        Replayed from the problem's x₀ with its checked constraints (``problem``, or the
        result's own problem); a closed-loop plan carries its gains and reference states."""
        result = as_solve_result(result, problem)
        problem = result.problem if problem is None else problem
        if result.problem.mode_names != problem.mode_names:
            raise ValueError(f"result modes {', '.join(result.problem.mode_names)} do not match "
                             f"problem {problem.name} ({', '.join(problem.mode_names)})")
        if getattr(problem, "feedback", None) is not None and result.gains is None:
            raise ValueError(f"feedback: the result holds no gains, but problem {problem.name} "
                             "plans a closed-loop tracking law; its inputs replayed open loop "
                             "would not be that plan (solve it again: the result records its "
                             "gains)")
        inputs, dts = result.inputs_and_dts()
        reference = None
        if result.gains is not None:
            if result.trajectory is None:
                raise ValueError("a closed-loop result needs its recorded states (x_points)")
            reference = tuple(m.x for m in result.trajectory.modes)
        return cls(problem.mode_names, tuple(len(u) for u in inputs), tuple(dts), tuple(inputs),
                   problem.x0, problem.substeps, 0.0, problem_checks(problem),
                   problem.missed_contact_failure,
                   None if result.gains is None else tuple(result.gains), reference,
                   problem_impact_checks(problem))

    @classmethod
    def from_decision(cls, problem: Problem, layout: PlanLayout, z, t0: float = 0.0
                      ) -> "ReplayPlan":
        """The plan of a decision vector z = (inputs, δt per mode) laid out by ``layout``."""
        inputs, dts = layout.unpack(np.asarray(z, dtype=float))
        return cls(layout.modes, layout.intervals, tuple(dts), tuple(inputs), problem.x0,
                   layout.substeps, t0, problem_checks(problem), problem.missed_contact_failure,
                   impacts=problem_impact_checks(problem))

    def refined(self, max_step: float) -> "ReplayPlan":
        """The same open-loop input schedule on a finer grid: every interval of mode i split
        into ⌈δt_i/max_step⌉ pieces (inputs repeated), one RK4 step each — so that the
        plan-grid replay of it is a fixed-step check with h ≤ max_step."""
        if self.closed_loop:
            raise ValueError("a refined plan needs an open-loop plan (its law is per sub-step)")
        split = [int(np.ceil(dt / max_step - 1e-9)) for dt in self.dts]
        return ReplayPlan(self.modes, tuple(n * r for n, r in zip(self.intervals, split)),
                          tuple(dt / r for dt, r in zip(self.dts, split)),
                          tuple(np.repeat(u, r, axis=0) for u, r in zip(self.inputs, split)),
                          self.x0, 1, self.t0, self.checks, self.missed_contact_failure,
                          impacts=self.impacts, window=self.window)

    def segment(self, first_mode: int, start: float, stop: float) -> "ReplayPlan":
        """This plan from planned mode ``first_mode`` on, replayed over [start, stop] only
        (``window``; the mode's inputs are looked up on its planned grid, as in the whole
        replay: held before its planned start and past its planned end).  ``stop`` is
        clipped to the planned horizon end; ``x0`` stays (the replay's ``x0_samples`` give
        the measured states)."""
        if not 0 <= first_mode < self.n_modes:
            raise ValueError(f"first_mode {first_mode} is not a planned mode (0…{self.n_modes - 1})")
        i = int(first_mode)
        kept = set(self.modes[i:])
        pick = (lambda seq: None if seq is None else tuple(seq[i:]))
        return ReplayPlan(self.modes[i:], self.intervals[i:], self.dts[i:], self.inputs[i:],
                          self.x0, self.substeps, float(self.mode_starts[i]),
                          tuple(c for c in self.checks if c[0] in kept),
                          self.missed_contact_failure, pick(self.gains), pick(self.reference),
                          impacts=tuple((j - i, c, label) for j, c, label in self.impacts
                                        if j >= i),
                          window=(float(start), float(min(stop, self.mode_starts[-1]))))

    @property
    def replay_start(self) -> float:
        """When the replay starts: T_0, or the window's start."""
        return self.mode_starts[0] if self.window is None else self.window[0]

    @property
    def replay_end(self) -> float:
        """When the replay ends: the planned horizon end T_M, or the window's stop."""
        return self.mode_starts[-1] if self.window is None else self.window[1]

    @property
    def reaches_horizon_end(self) -> bool:
        """Whether the replay runs to the planned horizon end (where a sample not in the last
        planned mode has missed its contact)."""
        return self.replay_end >= self.mode_starts[-1] - 1e-12

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def mode_starts(self) -> np.ndarray:
        """T_0 … T_M: planned start of every mode and the end of the horizon."""
        durations = np.asarray(self.intervals) * np.asarray(self.dts)
        return self.t0 + np.concatenate([[0.0], np.cumsum(durations)])

    @property
    def grid(self) -> np.ndarray:
        """The integration grid: every planned RK4 sub-step time, both horizon ends included."""
        T = self.mode_starts
        parts = [T[i] + (self.dts[i] / self.substeps) * np.arange(n * self.substeps)
                 for i, n in enumerate(self.intervals)]
        return np.concatenate(parts + [T[-1:]])

    def point_index(self, mode: int) -> np.ndarray:
        """Grid indices (N_i, substeps + 1) of mode i's sub-step points, interval-major."""
        S = self.substeps
        offset = S * sum(self.intervals[:mode])
        return offset + S * np.arange(self.intervals[mode])[:, None] + np.arange(S + 1)

    @property
    def closed_loop(self) -> bool:
        return self.gains is not None

    def applied_inputs(self, i: int, t, x) -> np.ndarray:
        """Input of planned mode i applied at time(s) t (n,) to states x (n, n_x).

        Open loop: the feed-forward input of the interval holding t (clipped to the mode's
        span).  Closed loop: u_ff + K_{k,s}(x_ref,{k,s} − x) with (k, s) the sub-step holding
        t; before the mode's planned start the first sub-step's law, past its planned end the
        last one's gain with the planned end state as reference (so that at nominal
        parameters the input is the plan's up to the switch).
        """
        t = np.broadcast_to(np.asarray(t, dtype=float), (len(x),))
        T, S, N = self.mode_starts[i], self.substeps, self.intervals[i]
        raw = np.floor((t - T) / (self.dts[i] / S) + 1e-9)
        step = np.clip(raw, 0, N * S - 1).astype(int)
        k, sub = step // S, step % S
        u = self.inputs[i][k]
        if self.gains is not None:
            ref_sub = np.where(raw >= N * S, S, sub)
            u = u + np.einsum("nua,na->nu", self.gains[i][k, sub],
                              self.reference[i][k, ref_sub] - x)
        return u

    def input_step(self, i: int) -> tuple[float, int]:
        """(length, count) of mode i's input pieces: intervals, or sub-steps in closed loop."""
        if self.closed_loop:
            return self.dts[i] / self.substeps, self.intervals[i] * self.substeps
        return self.dts[i], self.intervals[i]

    def next_break(self, i: int, t) -> np.ndarray:
        """The next time (n,) after t at which mode i's input may change (else the horizon end).

        Past the mode's planned end its input is held, so no break remains there.
        """
        t = np.asarray(t, dtype=float)
        length, count = self.input_step(i)
        T, end = self.mode_starts[i], self.replay_end
        k = np.maximum(np.floor((t - T) / length + 1e-9) + 1, 1)
        return np.where(k < count, np.minimum(T + k * length, end), end)

    def inputs_at(self, t: float) -> np.ndarray:
        """(M, n_u): the input each mode applies at time t (held before/after its interval)."""
        T = self.mode_starts
        rows = [u[int(np.clip(np.floor((t - T[i]) / self.dts[i]), 0, len(u) - 1))]
                for i, u in enumerate(self.inputs)]
        return np.stack(rows)
