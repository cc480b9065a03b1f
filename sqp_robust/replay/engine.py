"""Batched event-driven simulation of the true hybrid system along a plan (the replay).

A *replay* integrates B samples (perturbed p, and x₀) of the hybrid system under the plan's
inputs, vectorised over the samples, following PROBLEMS.md "Open-loop replay", "Failure" and
"Failure classification".  Shared by both integrators:

* a sample actually in mode m at time t gets the input of interval
  k = clip(⌊(t − T_m)/δt_m⌋, 0, N_m − 1) of mode m (its last input held past the planned end,
  its first input used before the planned start); a closed-loop plan samples its law
  u = u_ff + K (x_ref − x) at the mode's RK4 sub-step points and holds it over the sub-step
  (right after a switch from the state carried back to the sub-step start, as eq. 13 assumes);
* from mode m_i only the planned transition to m_{i+1} is watched.  **Guard arming rule:** the
  guard is *armed* once it has been > 0 since its mode was entered; an armed guard fires when it
  reaches ≤ 0 — at its located crossing, or at once when an input jump puts it there.  A guard
  that is ≤ 0 on entering its mode (the natural liftoff guard l0 − l is exactly 0 at touchdown)
  therefore does not fire until it has become positive.  The reset map is applied and the
  sample continues in the new mode;
* a sample fails at the first instant a checked constraint of its *current* mode is < 0,
  evaluated with that instant's input; crossings within ``TIE_TOLERANCE`` seconds are ties and
  go to the constraint listed first.  At the end of the horizon a sample that is not in the last
  planned mode fails with the problem's missed-contact label; a non-finite state (or a step size
  underflow) is the failure ``numerical``.  Each sample counts once, under its first failure,
  with its time, hybrid mode, constraint and the constraint's value there.

**Accurate replay** (``integrator="accurate"``, the default of Monte Carlo): independent of the
plan's discretisation.  Dormand–Prince 5(4) (:mod:`sqp_robust.replay.dopri5`) with a per-sample step
size under the error control atol + rtol·|x|, vectorised over the samples (each loop pass
attempts one step for every running sample, grouped by actual mode; rejected samples retry
with a smaller step, the others move on).  Steps never cross an input breakpoint of the
sample's current mode (interval ends; sub-step points for a closed-loop law), so each step
integrates a smooth field with a constant input.  On every accepted step the guard and every
checked constraint are evaluated on the quartic dense output at ``monitor_points`` + 1 equally
spaced points of the step (both ends included):

* a sampled sign change is bracketed and its first crossing located by Illinois regula falsi on
  the dense output (to ``ROOT_TOLERANCE`` s);
* every discrete local minimum of the samples before that (the ends included, one-sided)
  whose value lies within one neighbouring variation of zero is refined by golden-section
  search on the dense output over its two neighbouring sub-intervals; a minimum below zero is
  a crossing, located in [left sample, minimum]; the earliest crossing wins.  So a constraint
  that dips below zero and recovers inside a step fails at its first crossing.  What could
  still hide a dip: a minimum and a maximum within one monitor spacing (1/8 of an
  error-controlled step), so that no sample is a local minimum — a wiggle on a scale the
  step-size control does not resolve.

The guard's event truncates the step (the constraints count up to it); the state there is the
dense output.  Samples that have failed stop (unless ``follow`` asks for their trajectory).
With the compiled kernels the same loop runs per sample in compiled code
(:mod:`sqp_robust.replay._numba_replay`, :func:`_replay_accurate_compiled`); this NumPy loop is its
reference (``tests/test_kernels.py`` compares the two sample for sample).

**Plan-grid replay** (``integrator="plan"``, for diagnosis: what the plan itself can see):
RK4 on the plan's own sub-step grid (the union over modes of mode i's planned interval split
into N_i·substeps equal steps), input looked up at the step midpoint, guard and constraint
crossings located on the partial RK4 step from sign changes between step ends only — a dip
that recovers within one sub-step is not seen, as it is not by the plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.model import kernels as compiled_kernels
from sqp_robust.model.compiled import CompiledMode, CompiledModel, CompiledTransition
from sqp_robust.model.kernels import ModeKernels, mode_kernels
from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.replay import dopri5 as dopri5
from sqp_robust.simulation.planned import RK4_NODES, RK4_WEIGHTS, rk4

INTEGRATORS = ("accurate", "plan")
NUMERICAL_FAILURE = "numerical"
ROOT_TOLERANCE = 1e-13      # s: bracket width at which an event time is accepted
ROOT_ITERATIONS = 100
GOLDEN_ITERATIONS = 32      # golden-section shrink 0.618^32 ≈ 2e-7 of a monitor spacing
TIE_TOLERANCE = 1e-10       # s: constraint crossings closer than this are one instant
RECORD_BLOCK = 256          # samples per block of the recorded constraint values
RK4_TABLEAU = (np.asarray(RK4_NODES, dtype=float),                 # (nodes, A, weights)
               np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
               np.asarray(RK4_WEIGHTS, dtype=float) / 6.0)


@dataclass(frozen=True)
class IntegratorOptions:
    """How a replay integrates: ``accurate`` (error-controlled DOPRI5) or ``plan`` (RK4 grid).

    ``rtol``/``atol`` and ``monitor_points`` (constraint samples per step, refined between)
    apply to ``accurate``; ``max_steps`` bounds the accepted + rejected steps per sample.
    """

    integrator: str = "accurate"
    rtol: float = 1e-8
    atol: float = 1e-9
    monitor_points: int = 8
    max_steps: int = 100_000

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got "
                             f"{self.integrator!r}")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.monitor_points < 2 or self.max_steps < 1:
            raise ValueError("monitor_points must be ≥ 2 and max_steps ≥ 1")

    def tighter(self, factor: float = 10.0) -> "IntegratorOptions":
        """The same options with rtol and atol divided by ``factor``."""
        return IntegratorOptions(self.integrator, self.rtol / factor, self.atol / factor,
                                 self.monitor_points, self.max_steps * int(np.ceil(factor)))

    def to_json(self) -> dict:
        if self.integrator == "plan":
            return {"integrator": "plan"}
        return {"integrator": self.integrator, "rtol": self.rtol, "atol": self.atol,
                "monitor_points": self.monitor_points}


# ---------------------------------------------------------------------------------------
# the plan being replayed

def _problem_checks(problem: Problem) -> tuple[tuple[str, str, str], ...]:
    """(mode, constraint, failure label) of the problem's constraints that have a label."""
    return tuple((c.mode, c.name, c.failure) for c in problem.constraints if c.failure)


@dataclass(frozen=True, eq=False)
class ReplayPlan:
    """What an open-loop replay needs of a plan: mode sequence, grid, inputs, checks.

    ``inputs[i]`` is (N_i, n_u); ``checks`` lists (mode, constraint name, failure label) in
    priority order (ties at one instant go to the one listed first).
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

    def __post_init__(self):
        inputs = tuple(np.atleast_2d(np.asarray(u, dtype=float)) for u in self.inputs)
        setter = object.__setattr__
        setter(self, "modes", tuple(self.modes))
        setter(self, "intervals", tuple(int(n) for n in self.intervals))
        setter(self, "dts", tuple(float(d) for d in self.dts))
        setter(self, "inputs", inputs)
        setter(self, "x0", np.asarray(self.x0, dtype=float).reshape(-1))
        setter(self, "checks", tuple(tuple(c) for c in self.checks))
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

    @classmethod
    def from_result(cls, result: dict, problem: Problem) -> "ReplayPlan":
        """The plan of a solve Result JSON (METHOD.md: ``modes`` = [{name, dt, t, x, u}])."""
        modes = result["modes"]
        names = tuple(m["name"] for m in modes)
        if names != problem.mode_names:
            raise ValueError(f"result modes {', '.join(names)} do not match problem "
                             f"{problem.name} ({', '.join(problem.mode_names)})")
        inputs = tuple(np.asarray(m["u"], dtype=float).reshape(len(m["u"]), -1) for m in modes)
        gains = reference = None
        feedback = result.get("feedback")
        if feedback:
            S = problem.substeps
            gains = tuple(np.asarray(K, dtype=float) for K in feedback["gains"])
            reference = tuple(np.asarray(m["x_points"], dtype=float).reshape(len(m["u"]), S + 1, -1)
                              for m in modes)
        return cls(names, tuple(len(u) for u in inputs), tuple(float(m["dt"]) for m in modes),
                   inputs, problem.x0, problem.substeps, float(modes[0]["t"][0]),
                   _problem_checks(problem), problem.missed_contact_failure, gains, reference)

    @classmethod
    def from_decision(cls, problem: Problem, layout: PlanLayout, z, t0: float = 0.0
                      ) -> "ReplayPlan":
        """The plan of a decision vector z = (inputs, δt per mode) laid out by ``layout``."""
        inputs, dts = layout.unpack(np.asarray(z, dtype=float))
        return cls(layout.modes, layout.intervals, tuple(dts), tuple(inputs), problem.x0,
                   layout.substeps, t0, _problem_checks(problem), problem.missed_contact_failure)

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
                          self.x0, 1, self.t0, self.checks, self.missed_contact_failure)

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
        T, end = self.mode_starts[i], self.mode_starts[-1]
        k = np.maximum(np.floor((t - T) / length + 1e-9) + 1, 1)
        return np.where(k < count, np.minimum(T + k * length, end), end)

    def inputs_at(self, t: float) -> np.ndarray:
        """(M, n_u): the input each mode applies at time t (held before/after its interval)."""
        T = self.mode_starts
        rows = [u[int(np.clip(np.floor((t - T[i]) / self.dts[i]), 0, len(u) - 1))]
                for i, u in enumerate(self.inputs)]
        return np.stack(rows)


# ---------------------------------------------------------------------------------------
# batched evaluation of one planned mode

@dataclass(frozen=True, eq=False)
class _ModeOps:
    """Batched flow, guard, reset and checked constraints of one mode of the plan."""

    model: CompiledModel
    mode: CompiledMode
    transition: Optional[CompiledTransition]   # to the next planned mode (None: last mode)
    check_index: np.ndarray                    # columns of mode.constraints(…) that are checked
    check_labels: np.ndarray                   # their failure labels (object array)
    check_names: np.ndarray                    # their constraint names (object array)
    kernels: Optional[ModeKernels] = None      # compiled field and constraints, or NumPy
    guard_point: Optional[object] = None       # the guard's jitted point function, or None

    def field(self, x, u, p, t):
        """The mode's vector field ẋ at (x, u, p, t), batched."""
        y = self.model.stack(x, u, p, t)
        if self.kernels is not None:
            return self.kernels.field(y)[0]
        return self.mode.dynamics(y)[0].value

    def dopri5_step(self, x, u, p, t, h, k_first):
        """One DOPRI5 step of the batch (:func:`sqp_robust.replay.dopri5.step`), compiled if it can."""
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

    def checks(self, x, u, p, t):
        """Checked constraint values (…, n_checks)."""
        y = self.model.stack(x, u, p, t)
        if self.kernels is not None and self.kernels.constraints_point is not None:
            return self.kernels.constraints(y)[..., self.check_index]
        return self.mode.constraints(y).value[..., self.check_index]


def _mode_ops(model: CompiledModel, plan: ReplayPlan) -> tuple[_ModeOps, ...]:
    unknown = [f"{m}.{c}" for m, c, _ in plan.checks
               if m not in plan.modes or c not in model.mode(m).constraint_names]
    if unknown:
        raise ValueError(f"checked constraints {', '.join(unknown)} are not constraints of a "
                         f"planned mode of model {model.name}")
    ops = []
    for i, name in enumerate(plan.modes):
        mode = model.mode(name)
        checks = [(mode.constraint_names.index(c), label) for m, c, label in plan.checks
                  if m == name]
        tr = model.transition(name, plan.modes[i + 1]) if i + 1 < plan.n_modes else None
        ops.append(_ModeOps(model, mode, tr, np.array([c for c, _ in checks], dtype=int),
                            np.array([label for _, label in checks], dtype=object),
                            np.array([mode.constraint_names[c] for c, _ in checks], dtype=object),
                            mode_kernels(model, mode), compiled_kernels.guard_point(model, tr)))
    return tuple(ops)


def _bracket_root(phi: Callable, lo, hi, f_lo, f_hi, crossed: Callable, tol) -> tuple:
    """Vectorised Illinois (regula falsi) on brackets [lo, hi] of step fractions.

    Invariant: ``crossed(f_hi)`` and not ``crossed(f_lo)``; ``phi(sel, theta)`` evaluates the
    event function of the brackets ``sel`` at ``theta``.  Iterates until hi − lo ≤ tol (per
    bracket).  Each secant point is kept at least tol/2 inside the bracket, so that once it
    lands on the root the next one closes the bracket from the other side; a non-finite one
    is replaced by the midpoint.  Returns (lo, hi).
    """
    lo, hi, f_lo, f_hi = (np.array(a, dtype=float) for a in (lo, hi, f_lo, f_hi))
    last = np.zeros(lo.shape, dtype=np.int8)          # +1: hi moved last, −1: lo moved last
    active = np.nonzero(hi - lo > tol)[0]
    for _ in range(ROOT_ITERATIONS):
        if not active.size:
            break
        a = active
        width = hi[a] - lo[a]
        theta = lo[a] + width * f_lo[a] / (f_lo[a] - f_hi[a])
        theta = np.where(np.isfinite(theta), theta, lo[a] + 0.5 * width)
        theta = np.clip(theta, lo[a] + 0.5 * tol[a], hi[a] - 0.5 * tol[a])
        f = phi(a, theta)
        c = crossed(f)
        up, down = a[c], a[~c]
        f_lo[up[last[up] == 1]] *= 0.5
        hi[up], f_hi[up], last[up] = theta[c], f[c], 1
        f_hi[down[last[down] == -1]] *= 0.5
        lo[down], f_lo[down], last[down] = theta[~c], f[~c], -1
        active = a[hi[a] - lo[a] > tol[a]]
    return lo, hi


# ---------------------------------------------------------------------------------------
# the replay

@dataclass
class _Outcome:
    """Per-sample outcome of a replay in progress (internal): first failure and switch times."""

    failure: np.ndarray               # (B,) object: label or None
    failure_time: np.ndarray          # (B,)
    failure_mode: np.ndarray          # (B,) planned-mode index at the failure, −1 if none
    failure_constraint: np.ndarray    # (B,) object: constraint name or None
    failure_value: np.ndarray         # (B,) its value at the failure instant
    switch_times: np.ndarray          # (B, M − 1)

    @classmethod
    def empty(cls, B: int, M: int) -> dict:
        return dict(failure=np.full(B, None, dtype=object), failure_time=np.full(B, np.nan),
                    failure_mode=np.full(B, -1), failure_constraint=np.full(B, None, dtype=object),
                    failure_value=np.full(B, np.nan), switch_times=np.full((B, M - 1), np.nan))

    def fail(self, samples, labels, times, modes, constraints=None, values=np.nan) -> None:
        """Record a failure for those of ``samples`` that have not failed yet."""
        samples = np.asarray(samples, dtype=int)
        new = self.failure[samples] == None  # noqa: E711 (element-wise on an object array)
        shape = samples.shape
        labels = np.broadcast_to(np.asarray(labels, dtype=object), shape)
        names = np.broadcast_to(np.asarray(constraints, dtype=object), shape)
        self.failure[samples[new]] = labels[new]
        self.failure_time[samples[new]] = np.broadcast_to(times, shape)[new]
        self.failure_mode[samples[new]] = np.broadcast_to(modes, shape)[new]
        self.failure_constraint[samples[new]] = names[new]
        self.failure_value[samples[new]] = np.broadcast_to(values, shape)[new]

    @property
    def alive(self) -> np.ndarray:
        return self.failure == None  # noqa: E711


@dataclass
class _ReplayState(_Outcome):
    """Mutable per-sample state of a plan-grid replay in progress (internal)."""

    x: np.ndarray = None        # (B, n_x)
    mode: np.ndarray = None     # (B,) index into the planned sequence
    p: np.ndarray = None        # (B, n_p)
    armed: np.ndarray = None    # (B,) the current mode's guard has been > 0 since entry
    U: np.ndarray = None        # (M, B, n_u) input each planned mode applies to each sample
    plan: "ReplayPlan" = None


def _entry_input(ops: Sequence[_ModeOps], plan: "ReplayPlan", i: int, x, p, t) -> np.ndarray:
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


def _armed(op: _ModeOps, x, u, p, t) -> np.ndarray:
    """Whether the mode's watched guard is > 0 at (x, u, p, t) (the last mode has none)."""
    if op.transition is None:
        return np.zeros(len(x), dtype=bool)
    return op.guard(x, u, p, t) > 0


def _switch(ops: Sequence[_ModeOps], st: _ReplayState, samples, i: int, x_minus, t):
    """Switch ``samples`` from planned mode i to i+1 at time(s) t: x⁺ = T(x⁻, u⁻, p, t).

    Closed loop, the new mode's input is sampled at once from x⁺; the new guard is armed if
    it is > 0 at x⁺.
    """
    if not samples.size:
        return
    st.x[samples] = ops[i].reset(x_minus, st.U[i, samples], st.p[samples], t)
    st.mode[samples] = i + 1
    st.switch_times[samples, i] = t
    if st.plan.closed_loop:
        st.U[i + 1, samples] = _entry_input(ops, st.plan, i + 1, st.x[samples], st.p[samples], t)
    st.armed[samples] = _armed(ops[i + 1], st.x[samples], st.U[i + 1, samples], st.p[samples],
                               np.broadcast_to(t, samples.shape))


def _check_instant(ops, st: _ReplayState, idx, t) -> None:
    """Fail live samples whose current mode has a checked constraint < 0 at time t (n,)."""
    for i, op in enumerate(ops):
        pos = np.nonzero((st.mode[idx] == i) & st.alive[idx])[0]
        if not pos.size or not op.check_index.size:
            continue
        s = idx[pos]
        bad = op.checks(st.x[s], st.U[i, s], st.p[s], t[pos]) < 0
        hit = np.nonzero(bad.any(axis=1))[0]
        col = np.argmax(bad[hit], axis=1)
        values = op.checks(st.x[s[hit]], st.U[i, s[hit]], st.p[s[hit]], t[pos][hit])
        st.fail(s[hit], op.check_labels[col], t[pos][hit], i, op.check_names[col],
                values[np.arange(hit.size), col])


def _check_segment(op: _ModeOps, st: _ReplayState, u, s, x0, t0, H, theta_end, x_end):
    """Locate the first checked-constraint crossing in [t0, t0 + θ_end·H] of live samples s.

    Constraints were ≥ 0 at t0 (checked there); each constraint < 0 at the segment end is
    bracketed and its crossing located on the partial RK4 step; the earliest wins, with
    crossings within TIE_TOLERANCE going to the constraint listed first.
    """
    live = st.alive[s]
    if not op.check_index.size or not live.any():
        return
    c_end = op.checks(x_end, u, st.p[s], t0 + theta_end * H)
    rows, cols = np.nonzero((c_end < 0) & live[:, None])
    if not rows.size:
        return
    c_start = op.checks(x0[rows], u[rows], st.p[s[rows]], t0[rows])[np.arange(rows.size), cols]

    def phi(sel, theta):
        r = rows[sel]
        h = theta * H[r]
        x = op.flow(x0[r], u[r], st.p[s[r]], t0[r], h)
        return op.checks(x, u[r], st.p[s[r]], t0[r] + h)[np.arange(sel.size), cols[sel]]

    _, hi = _bracket_root(phi, np.zeros(rows.size), theta_end[rows], c_start,
                          c_end[rows, cols], lambda f: f < 0, ROOT_TOLERANCE / H[rows])
    times = np.full(c_end.shape, np.inf)
    times[rows, cols] = t0[rows] + hi * H[rows]
    values = np.full(c_end.shape, np.nan)
    values[rows, cols] = phi(np.arange(rows.size), hi)
    hit = np.unique(rows)
    first = np.argmax(times[hit] <= times[hit].min(axis=1, keepdims=True) + TIE_TOLERANCE, axis=1)
    st.fail(s[hit], op.check_labels[first], times[hit, first], st.mode[s[hit]],
            op.check_names[first], values[hit, first])


def _advance(ops, st: _ReplayState, idx, t0, H) -> None:
    """Advance samples idx from times t0 (n,) by H (n,) in their actual modes.

    At t0: switch samples whose watched guard is armed and already ≤ 0 (an input jump put it
    there), then check constraints.  Over the step: RK4 per mode group; an armed guard's
    crossing from above is located, the constraints are checked up to just before it, the
    reset applied, and the rest of the step advanced recursively in the new mode.
    """
    for i, op in enumerate(ops[:-1]):
        pos = np.nonzero(st.mode[idx] == i)[0]
        if pos.size:
            s = idx[pos]
            g = op.guard(st.x[s], st.U[i, s], st.p[s], t0[pos])
            now = np.nonzero((g <= 0) & st.armed[s])[0]
            _switch(ops, st, s[now], i, st.x[s[now]], t0[pos][now])
    _check_instant(ops, st, idx, t0)
    rest = []
    groups = [(i, np.nonzero(st.mode[idx] == i)[0]) for i in range(len(ops))]
    for i, pos in groups:
        if not pos.size:
            continue
        op, s, ts, Hs = ops[i], idx[pos], t0[pos], H[pos]
        x_start, p, u = st.x[s], st.p[s], st.U[i, s]
        x_end = op.flow(x_start, u, p, ts, Hs)
        theta_end, x_check = np.ones(pos.size), x_end.copy()
        cross = np.zeros(0, dtype=int)
        if op.transition is not None:
            g_end = op.guard(x_end, u, p, ts + Hs)
            cross = np.nonzero((g_end <= 0) & st.armed[s])[0]
            st.armed[s] |= g_end > 0
        if cross.size:
            g_start = op.guard(x_start[cross], u[cross], p[cross], ts[cross])

            def phi(sel, theta):
                r = cross[sel]
                h = theta * Hs[r]
                return op.guard(op.flow(x_start[r], u[r], p[r], ts[r], h), u[r], p[r], ts[r] + h)

            lo, hi = _bracket_root(phi, np.zeros(cross.size), np.ones(cross.size), g_start,
                                   g_end[cross], lambda f: f <= 0, ROOT_TOLERANCE / Hs[cross])
            theta_end[cross] = lo
            x_check[cross] = op.flow(x_start[cross], u[cross], p[cross], ts[cross], lo * Hs[cross])
        _check_segment(op, st, u, s, x_start, ts, Hs, theta_end, x_check)
        st.x[s] = x_end
        if cross.size:
            h_switch = hi * Hs[cross]
            x_minus = op.flow(x_start[cross], u[cross], p[cross], ts[cross], h_switch)
            _switch(ops, st, s[cross], i, x_minus, ts[cross] + h_switch)
            rest.append((s[cross], ts[cross] + h_switch, Hs[cross] - h_switch))
    if rest:
        samples, times, lengths = (np.concatenate(a) for a in zip(*rest))
        _advance(ops, st, samples, times, lengths)


@dataclass(frozen=True, eq=False)
class ModeRecord:
    """A planned mode's sub-step points (interval k, sub-step s = 0…S) in the replay.

    ``x`` (B, N, S+1, n_x) is the replayed state at the planned point times ``t`` (N, S+1);
    ``constraints`` (B, N, S+1, n_c) the checked constraints of this mode there, each with its
    interval's input; both are meaningful only where ``in_mode`` (B, N, S+1) is true, i.e.
    where the sample is actually in this mode at that time.
    """

    name: str
    dt: float
    t: np.ndarray
    x: np.ndarray
    constraint_names: tuple[str, ...]
    constraints: np.ndarray
    in_mode: np.ndarray


@dataclass(frozen=True, eq=False)
class Replay:
    """Outcome of :func:`replay` for B samples.

    ``failure`` (B,) object: the label of each sample's first failure, or None;
    ``failure_time`` (B,) NaN if none; ``switch_times`` (B, M − 1) time of the switch out of
    planned mode i, NaN if it never happened; ``final_mode`` (B,) index into the planned
    sequence; ``final_x`` (B, n_x) at the end of the horizon; ``modes``: one
    :class:`ModeRecord` per planned mode (empty without ``record``).
    """

    plan: ReplayPlan
    p: np.ndarray
    failure: np.ndarray
    failure_time: np.ndarray
    switch_times: np.ndarray
    final_mode: np.ndarray
    final_x: np.ndarray
    modes: tuple[ModeRecord, ...] = field(default=())
    failure_mode: Optional[np.ndarray] = None         # (B,) planned-mode index, −1 if none
    failure_constraint: Optional[np.ndarray] = None   # (B,) object: constraint name or None
    failure_value: Optional[np.ndarray] = None        # (B,) its value at the failure instant
    options: IntegratorOptions = IntegratorOptions("plan")
    midpoints: tuple[ModeRecord, ...] = ()            # at sub-step midpoints (``midpoints``)

    @property
    def failed(self) -> np.ndarray:
        return self.failure != None  # noqa: E711

    @property
    def samples(self) -> int:
        return len(self.p)


def replay(model: CompiledModel, plan: ReplayPlan, p_samples, record: bool = True,
           progress: Optional[Callable[[float], None]] = None, x0_samples=None,
           options: Optional[IntegratorOptions] = None, follow=None,
           midpoints: bool = False) -> Replay:
    """Replay of ``plan`` under each parameter vector of ``p_samples`` (B, n_p).

    Follows PROBLEMS.md "Open-loop replay" and "Failure classification" (see the module
    docstring), vectorised over the samples.  ``options`` chooses the integrator; without it
    the plan-grid replay of earlier versions (``IntegratorOptions("plan")``), kept as the
    default of this function so that existing callers see the same numbers; Monte Carlo and
    the predictions' truth use the accurate one.  ``x0_samples`` (B, n_x) perturbs the
    initial state too.  ``progress`` is called with the completed fraction.  ``follow`` (B,)
    bool: which failed samples the accurate replay integrates on to the horizon end (default:
    all of them when ``record``, none otherwise); the plan-grid replay integrates everyone.
    ``midpoints`` (accurate, open loop, with ``record``): also record every sub-step midpoint.
    """
    options = IntegratorOptions("plan") if options is None else options
    P = np.atleast_2d(np.asarray(p_samples, dtype=float))
    if P.ndim != 2 or P.shape[1] != model.n_p:
        raise ValueError(f"p_samples must be (samples, {model.n_p}), got {P.shape}")
    if plan.x0.shape != (model.n_x,):
        raise ValueError(f"plan x0 has {plan.x0.size} entries; model {model.name} has "
                         f"{model.n_x} states")
    if any(u.shape[1] != model.n_u for u in plan.inputs):
        raise ValueError(f"plan inputs must have {model.n_u} columns (model {model.name})")
    ops = _mode_ops(model, plan)
    B, M = len(P), plan.n_modes
    X0 = np.tile(plan.x0, (B, 1)) if x0_samples is None else \
        np.array(np.broadcast_to(np.asarray(x0_samples, dtype=float), (B, model.n_x)))
    midpoints = midpoints and record and options.integrator == "accurate" and not plan.closed_loop
    grid = (replace(plan, substeps=2 * plan.substeps) if midpoints else plan).grid
    hist = _History.empty(grid, B, model.n_x) if record else None
    with np.errstate(all="ignore"):
        if options.integrator == "plan":
            st = _replay_on_grid(ops, plan, P, X0, hist, progress)
        else:
            follow = np.full(B, record) if follow is None else np.asarray(follow, dtype=bool)
            accurate = (_replay_accurate_compiled if _compiled_replay_usable(ops)
                        else _replay_accurate)
            st = accurate(ops, plan, P, X0, options, hist, progress, follow)
        late = np.nonzero(st.mode != M - 1)[0]
        st.fail(late, plan.missed_contact_failure, grid[-1], st.mode[late])
        stride = 2 if midpoints else 1
        records = tuple(_record(ops[i], plan, i, hist, P, stride * plan.point_index(i))
                        for i in range(M)) if record else ()
        middle = tuple(_record(ops[i], plan, i, hist, P, 2 * plan.point_index(i)[:, :-1] + 1)
                       for i in range(M)) if midpoints else ()
    return Replay(plan, P, st.failure, st.failure_time, st.switch_times, st.mode, st.x, records,
                  st.failure_mode, st.failure_constraint, st.failure_value, options, middle)


@dataclass(frozen=True, eq=False)
class _History:
    """States (points, B, n_x) and actual modes (points, B) at the recording ``grid``."""

    grid: np.ndarray
    x: np.ndarray
    mode: np.ndarray

    @classmethod
    def empty(cls, grid: np.ndarray, B: int, n_x: int) -> "_History":
        points = len(grid)
        return cls(grid, np.full((points, B, n_x), np.nan), np.full((points, B), -1, dtype=int))


def _replay_on_grid(ops, plan: ReplayPlan, P, X0, hist: Optional[_History], progress
                    ) -> _ReplayState:
    """The plan-grid replay: RK4 over the plan's sub-step grid (module docstring)."""
    B, M = len(P), plan.n_modes
    st = _ReplayState(**_Outcome.empty(B, M), x=X0, mode=np.zeros(B, dtype=int), p=P,
                      U=np.zeros((M, B, ops[0].model.n_u)), plan=plan)
    grid = plan.grid
    steps = len(grid) - 1
    everyone = np.arange(B)
    st.U[0] = _entry_input(ops, plan, 0, st.x, P, grid[0])
    st.armed = _armed(ops[0], st.x, st.U[0], P, np.full(B, grid[0]))
    if hist is not None:
        hist.x[0], hist.mode[0] = st.x, st.mode
    for j in range(steps):
        if plan.closed_loop:
            # sample every mode's law on the grid; past a mode's planned end its last
            # applied input is held (PROBLEMS.md "Open-loop replay", per sample)
            ends = plan.mode_starts[1:]
            for i in range(M):
                if i == M - 1 or grid[j] < ends[i] - 1e-12:
                    st.U[i] = plan.applied_inputs(i, grid[j], st.x)
        else:
            st.U[:] = plan.inputs_at(0.5 * (grid[j] + grid[j + 1]))[:, None, :]
        _advance(ops, st, everyone, np.full(B, grid[j]), np.full(B, grid[j + 1] - grid[j]))
        bad = np.nonzero(~np.isfinite(st.x).all(axis=1))[0]
        st.fail(bad, NUMERICAL_FAILURE, grid[j + 1], st.mode[bad])
        if hist is not None:
            hist.x[j + 1], hist.mode[j + 1] = st.x, st.mode
        if progress is not None:
            progress((j + 1) / steps)
    return st


def _record(op: _ModeOps, plan: ReplayPlan, i: int, hist: _History, P, index) -> ModeRecord:
    """States and checked constraints of planned mode i at the recorded points ``index``
    (N, K) of ``hist`` — its sub-step points (K = S + 1) or midpoints (K = S) — per sample."""
    x = np.moveaxis(hist.x[index], 2, 0)                          # (B, N, K, n_x)
    u = np.broadcast_to(plan.inputs[i][:, None, :], index.shape + plan.inputs[i].shape[1:])[None]
    if plan.closed_loop:
        # the input held over sub-step s was sampled at point s; the interval's end point
        # carries the input of its last sub-step (as in the plan's tubes)
        held = np.minimum(np.arange(plan.substeps + 1), plan.substeps - 1)
        x_held = x[:, :, held]
        ref = plan.reference[i][:, held]
        K = plan.gains[i][:, held]
        u = u + np.einsum("kspa,bksa->bksp", K, ref[None] - x_held)
    t = hist.grid[index]
    # in blocks of samples: the stacked arguments of a whole chunk would not stay in cache
    c = np.empty(x.shape[:-1] + (op.check_index.size,))
    for lo in range(0, x.shape[0], RECORD_BLOCK):
        hi = lo + RECORD_BLOCK
        c[lo:hi] = op.checks(x[lo:hi], u if u.shape[0] == 1 else u[lo:hi],
                             P[lo:hi, None, None, :], t[None])
    names = tuple(op.mode.constraint_names[k] for k in op.check_index)
    return ModeRecord(plan.modes[i], plan.dts[i], t, x, names, c,
                      np.moveaxis(hist.mode[index], 2, 0) == i)



# ---------------------------------------------------------------------------------------
# the accurate replay: error-controlled DOPRI5, constraints monitored between steps

@dataclass
class _FlowState(_Outcome):
    """Mutable per-sample state of an accurate replay in progress (internal)."""

    x: np.ndarray = None          # (B, n_x)
    t: np.ndarray = None          # (B,)
    mode: np.ndarray = None       # (B,) index into the planned sequence
    p: np.ndarray = None          # (B, n_p)
    u: np.ndarray = None          # (B, n_u) input of the current mode over the current piece
    h: np.ndarray = None          # (B,) proposed step length
    k_first: np.ndarray = None    # (B, n_x) field at (x, t) with u (FSAL), where valid
    k_valid: np.ndarray = None    # (B,)
    armed: np.ndarray = None      # (B,)
    piece_end: np.ndarray = None  # (B,) next input breakpoint of the current mode
    running: np.ndarray = None    # (B,)
    steps: np.ndarray = None      # (B,) attempted steps
    next_out: np.ndarray = None   # (B,) next grid point to record


def _enter(ops, plan: ReplayPlan, st: _FlowState, s, i: int) -> None:
    """Samples s (at st.x, st.t) enter planned mode i: input, breakpoint, guard arming."""
    x, p, t = st.x[s], st.p[s], st.t[s]
    st.mode[s] = i
    st.u[s] = _entry_input(ops, plan, i, x, p, t)
    st.piece_end[s] = plan.next_break(i, t)
    st.armed[s] = _armed(ops[i], x, st.u[s], p, t)
    st.k_valid[s] = False


def _switch_flow(ops, plan: ReplayPlan, st: _FlowState, s, i: int) -> None:
    """Samples s, at their guard event (st.x, st.t) in planned mode i, switch to mode i+1:
    x⁺ = T(x⁻, u⁻, p, t), the switch time recorded, the new mode entered."""
    st.x[s] = ops[i].reset(st.x[s], st.u[s], st.p[s], st.t[s])
    st.switch_times[s, i] = st.t[s]
    _enter(ops, plan, st, s, i + 1)


def _new_piece(ops, plan: ReplayPlan, st: _FlowState, s, i: int) -> None:
    """Samples s of mode i at an input breakpoint: the next piece's input (closed loop: the law
    at this sub-step point, unless past the mode's planned end, where it is held)."""
    t = st.t[s]
    if plan.closed_loop:
        sampled = np.nonzero((t < plan.mode_starts[i + 1] - 1e-12) | (i == plan.n_modes - 1))[0]
        st.u[s[sampled]] = plan.applied_inputs(i, t[sampled], st.x[s[sampled]])
    else:
        st.u[s] = plan.applied_inputs(i, t, st.x[s])
    st.piece_end[s] = plan.next_break(i, t)
    st.k_valid[s] = False


def _replay_accurate(ops, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                     hist: Optional[_History], progress, follow) -> _FlowState:
    """The accurate replay (module docstring): one DOPRI5 attempt per running sample per pass."""
    M = plan.n_modes
    t0, t_end = plan.mode_starts[0], plan.mode_starts[-1]
    span = max(t_end - t0, 1e-300)
    st = _flow_start(ops, plan, P, X0, hist)
    while True:
        idx = np.nonzero(st.running)[0]
        if not idx.size:
            break
        h = np.minimum(st.h[idx], st.piece_end[idx] - st.t[idx])
        groups = [(i, np.nonzero(st.mode[idx] == i)[0]) for i in range(M)]
        for i, pos in groups:         # grouped before any sample switches in this pass
            if pos.size:
                _attempt(ops, plan, st, i, idx[pos], h[pos], options, hist, follow)
        if progress is not None:
            progress(float(np.mean(np.where(st.running, (st.t - t0) / span, 1.0))))
    return st


def _flow_start(ops, plan: ReplayPlan, P, X0, hist: Optional[_History]) -> _FlowState:
    """Every sample at the start of the horizon, entering planned mode 0."""
    B, M, n_x = len(P), plan.n_modes, X0.shape[1]
    t0, t_end = plan.mode_starts[0], plan.mode_starts[-1]
    span = max(t_end - t0, 1e-300)
    st = _FlowState(**_Outcome.empty(B, M), x=np.array(X0, dtype=float, order="C"),
                    t=np.full(B, t0), mode=np.zeros(B, dtype=np.int64),
                    p=np.ascontiguousarray(P, dtype=float), u=np.zeros((B, ops[0].model.n_u)),
                    h=np.full(B, min(1e-3, span) * 1e-2), k_first=np.zeros((B, n_x)),
                    k_valid=np.zeros(B, dtype=bool), armed=np.zeros(B, dtype=bool),
                    piece_end=np.zeros(B), running=np.ones(B, dtype=bool),
                    steps=np.zeros(B, dtype=np.int64), next_out=np.ones(B, dtype=np.int64))
    _enter(ops, plan, st, np.arange(B), 0)
    if hist is not None:
        hist.x[0], hist.mode[0] = st.x, 0
    return st


def _compiled_replay_usable(ops: Sequence[_ModeOps]) -> bool:
    """The compiled accurate replay can run: numba, and jitted field, checked constraints and
    guard functions for every planned mode (else the NumPy loop, the reference, runs)."""
    if compiled_kernels.replay_kernel() is None:
        return False
    return all(op.kernels is not None
               and (op.kernels.constraints_point is not None or not op.check_index.size)
               and (op.transition is None or op.guard_point is not None) for op in ops)


def _replay_accurate_compiled(ops, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                              hist: Optional[_History], progress, follow) -> _FlowState:
    """The accurate replay with every sample's steps in compiled code (:mod:`sqp_robust.
    _numba_replay`, the rules of :func:`_replay_accurate`): the planned modes one after the
    other, the reset and the entry into the next mode here."""
    nr = compiled_kernels.replay_kernel()
    B, M, n_x = len(P), plan.n_modes, X0.shape[1]
    st = _flow_start(ops, plan, P, X0, hist)
    status = np.where(st.running, nr.RUNNING, nr.STOPPED).astype(np.int64)
    over = np.zeros(B, dtype=bool)
    code, when = np.full(B, nr.NO_FAILURE, dtype=np.int64), np.full(B, np.nan)
    value, where_mode = np.full(B, np.nan), np.full(B, -1, dtype=np.int64)
    outcome = (code, when, value, where_mode)
    state = (st.x, st.t, st.p, st.u, st.h, st.k_first, st.k_valid, st.armed, st.piece_end,
             st.steps, st.next_out, np.ascontiguousarray(follow, dtype=bool), status, over)
    tableau = (dopri5.TABLEAU[0], np.ascontiguousarray(dopri5.TABLEAU[1]), dopri5.TABLEAU[2],
               dopri5.ERROR_WEIGHTS, np.ascontiguousarray(dopri5.DENSE),
               np.linspace(0.0, 1.0, options.monitor_points + 1))
    history = ((hist.grid, hist.x, hist.mode) if hist is not None else
               (np.zeros(1), np.zeros((1, 1, n_x)), np.zeros((1, 1), dtype=np.int64)))
    empty4, empty3 = np.zeros((0, 0, 0, 0)), np.zeros((0, 0, 0))
    starts, end = plan.mode_starts, plan.mode_starts[-1]

    def fail_numerical(samples, mode):
        new = samples[code[samples] == nr.NO_FAILURE]
        code[new], when[new], where_mode[new] = nr.NUMERICAL, st.t[new], mode
        status[samples] = nr.STOPPED

    for i, op in enumerate(ops):
        rows = np.nonzero((status == nr.RUNNING) & (st.mode == i))[0]
        if rows.size:
            k = op.kernels
            N, S = plan.intervals[i], plan.substeps
            dims = np.array([k.n_q, k.n_l, op.transition is not None, plan.closed_loop, N, S,
                             i == M - 1, options.monitor_points, options.max_steps,
                             hist is not None, i, ROOT_ITERATIONS, GOLDEN_ITERATIONS,
                             k.n_c], dtype=np.int64)
            reals = np.array([starts[i], starts[i + 1], plan.dts[i], end, options.rtol,
                              options.atol, ROOT_TOLERANCE, TIE_TOLERANCE])
            plan_arrays = ((np.ascontiguousarray(plan.inputs[i]),
                            np.ascontiguousarray(plan.gains[i]),
                            np.ascontiguousarray(plan.reference[i])) if plan.closed_loop else
                           (np.ascontiguousarray(plan.inputs[i]), empty4, empty3))
            unused = k.fns[0]                # a valid address where a mode has no such function
            nr.replay_mode(k.fns, unused if k.constraints_point is None else k.constraints_point,
                           unused if op.guard_point is None else int(op.guard_point.address),
                           dims, reals, plan_arrays, tableau,
                           np.ascontiguousarray(op.check_index, dtype=np.int64), rows, state,
                           outcome, history)
        ev = rows[status[rows] == nr.SWITCHED] if rows.size else rows
        if ev.size:
            _switch_flow(ops, plan, st, ev, i)
            status[ev] = nr.RUNNING
            fail_numerical(ev[~np.isfinite(st.x[ev]).all(axis=1)], i + 1)
            status[ev[st.t[ev] >= end]] = nr.STOPPED
            fail_numerical(ev[over[ev]], i + 1)
            status[ev[(code[ev] != nr.NO_FAILURE) & ~follow[ev]]] = nr.STOPPED
        if progress is not None:
            progress((i + 1) / M)
    numerical = np.nonzero(code == nr.NUMERICAL)[0]
    st.fail(numerical, NUMERICAL_FAILURE, when[numerical], where_mode[numerical])
    for i, op in enumerate(ops):
        s = np.nonzero((code >= 0) & (where_mode == i))[0]
        if s.size:
            st.fail(s, op.check_labels[code[s]], when[s], i, op.check_names[code[s]], value[s])
    st.running[:] = False
    return st


def _attempt(ops, plan, st: _FlowState, i: int, s, h, options, hist, follow) -> None:
    """One DOPRI5 attempt for samples s of mode i; accepted steps are monitored and applied."""
    op, x, u, p, t = ops[i], st.x[s], st.u[s], st.p[s], st.t[s]
    k0 = np.where(st.k_valid[s][:, None], st.k_first[s], 0.0)
    fresh = np.nonzero(~st.k_valid[s])[0]
    if fresh.size:
        k0[fresh] = op.field(x[fresh], u[fresh], p[fresh], t[fresh])
    x_new, error, K = op.dopri5_step(x, u, p, t, h, k0)
    norm = dopri5.error_norm(error, x, x_new, options.rtol, options.atol)
    tiny = h <= 1e-14 * np.maximum(1.0, np.abs(t))
    ok = (norm <= 1.0) | tiny
    clipped = h < st.h[s]
    proposal = h * dopri5.step_factor(norm, ok)
    st.h[s] = np.where(ok & clipped, np.maximum(st.h[s], proposal), proposal)
    st.k_first[s], st.k_valid[s] = k0, True
    st.steps[s] += 1
    done = np.nonzero(ok)[0]
    if done.size:
        _complete(ops, plan, st, i, s[done], x[done], x_new[done], K[done], h[done], hist,
                  options.monitor_points)
    over = s[(st.steps[s] >= options.max_steps) | ~np.isfinite(st.h[s])
             | (tiny & ~np.isfinite(norm))]
    st.fail(over, NUMERICAL_FAILURE, st.t[over], st.mode[over])
    st.running[over] = False
    stopped = s[~st.alive[s] & ~follow[s]]
    st.running[stopped] = False


def _complete(ops, plan: ReplayPlan, st: _FlowState, i: int, s, x0, x1, K, h, hist,
              monitor_points: int) -> None:
    """Samples s of mode i took an accepted step (x0 → x1 over h): monitor it, then apply it
    (up to the guard's event, where the reset is applied), record grid points, move on."""
    op, u, p, t0 = ops[i], st.u[s], st.p[s], st.t[s]
    n, thetas = len(s), np.linspace(0.0, 1.0, monitor_points + 1)
    Q = dopri5.dense_coefficients(K, h)
    X = dopri5.dense_grid(x0, Q, thetas)
    X[:, 0], X[:, -1] = x0, x1
    T = t0[:, None] + thetas[None] * h[:, None]
    tol = ROOT_TOLERANCE / np.maximum(h, 1e-300)

    def state_at(rows, theta):
        return dopri5.dense_state(x0[rows], Q[rows], theta)

    theta_end, event = np.ones(n), np.zeros(n, dtype=bool)
    if op.transition is not None:
        g = op.guard(X, u[:, None], p[:, None], T)
        positive = g > 0
        start = np.where(st.armed[s], 0, np.where(positive.any(axis=1),
                                                  np.argmax(positive, axis=1), thetas.size))

        def guard_at(rows, theta):
            return op.guard(state_at(rows, theta), u[rows], p[rows], t0[rows] + theta * h[rows])

        theta_g = _first_crossing(g, thetas, start, lambda v: v <= 0, guard_at, tol)
        event = np.isfinite(theta_g)
        theta_end = np.where(event, theta_g, 1.0)
        st.armed[s] |= positive.any(axis=1)
    live = np.nonzero(st.alive[s])[0]
    if op.check_index.size and live.size:
        _monitor_checks(op, st, i, s, live, X, T, thetas, state_at, theta_end, h, tol)
    if hist is not None:
        _record_points(st, hist, i, s, x0, Q, t0, h, t0 + theta_end * h, hist.grid)
    _apply_step(ops, plan, st, i, s, x1, K, h, state_at, theta_end, event)


def _apply_step(ops, plan, st: _FlowState, i: int, s, x1, K, h, state_at, theta_end, event):
    """Move samples s to the end of their accepted step (or its guard event)."""
    t0 = st.t[s]
    ev = np.nonzero(event)[0]
    x_end = x1.copy()
    if ev.size:
        x_end[ev] = state_at(ev, theta_end[ev])
    t_end = t0 + theta_end * h
    at_break = ~event & (t0 + h >= st.piece_end[s] - 1e-12 * np.maximum(1.0, np.abs(t0)))
    t_end[at_break] = st.piece_end[s[at_break]]
    st.x[s], st.t[s] = x_end, t_end
    st.k_first[s], st.k_valid[s] = K[:, 6], ~event
    if ev.size:
        _switch_flow(ops, plan, st, s[ev], i)
    br = s[at_break]
    if br.size:
        _new_piece(ops, plan, st, br, i)
    bad = s[~np.isfinite(st.x[s]).all(axis=1)]
    st.fail(bad, NUMERICAL_FAILURE, st.t[bad], st.mode[bad])
    st.running[bad] = False
    st.running[s[st.t[s] >= plan.mode_starts[-1]]] = False


def _monitor_checks(op, st: _FlowState, i: int, s, live, X, T, thetas, state_at, theta_end,
                    h, tol) -> None:
    """First crossing of any checked constraint over [0, θ_end] of the step, for live rows."""
    u, p, t0 = st.u[s], st.p[s], st.t[s]
    C = op.checks(X[live], u[live][:, None], p[live][:, None], T[live])     # (L, m, n_c)
    L, n_c = len(live), C.shape[-1]
    values = np.swapaxes(C, 1, 2).reshape(L * n_c, -1)
    row_s, row_c = np.repeat(live, n_c), np.tile(np.arange(n_c), L)

    def check_at(rows, theta):
        r = row_s[rows]
        c = op.checks(state_at(r, theta), u[r], p[r], t0[r] + theta * h[r])
        return c[np.arange(len(rows)), row_c[rows]]

    theta = _first_crossing(values, thetas, np.zeros(L * n_c, dtype=int), lambda v: v < 0,
                            check_at, tol[row_s]).reshape(L, n_c)
    theta[theta > theta_end[live][:, None]] = np.inf
    hit = np.nonzero(np.isfinite(theta).any(axis=1))[0]
    if not hit.size:
        return
    times = t0[live][:, None] + theta * h[live][:, None]
    first = np.argmax(times[hit] <= times[hit].min(axis=1, keepdims=True) + TIE_TOLERANCE, axis=1)
    value = check_at(hit * n_c + first, theta[hit, first])
    st.fail(s[live[hit]], op.check_labels[first], times[hit, first], i, op.check_names[first],
            value)


def _record_points(st: _FlowState, hist: _History, i: int, s, x0, Q, t0, h, t_stop, grid):
    """Dense-output states at the plan's grid points in (t0, t_stop] of samples s (mode i)."""
    rows = np.arange(len(s))
    last = len(grid) - 1
    while rows.size:
        j = st.next_out[s[rows]]
        rows = rows[(j <= last) & (grid[np.minimum(j, last)] <= t_stop[rows] + 1e-12)]
        if not rows.size:
            return
        j = st.next_out[s[rows]]
        theta = np.clip((grid[j] - t0[rows]) / h[rows], 0.0, 1.0)
        hist.x[j, s[rows]] = dopri5.dense_state(x0[rows], Q[rows], theta)
        hist.mode[j, s[rows]] = i
        st.next_out[s[rows]] += 1


def _first_crossing(values, thetas, start, crossed: Callable, evaluate: Callable, tol
                    ) -> np.ndarray:
    """First θ ≥ θ_start in [0, 1] where a function crosses (``crossed``), per row; inf if none.

    ``values`` (r, m) are the function at the monitor points ``thetas`` (m,); ``evaluate(rows,
    θ)`` evaluates it on the dense output.  A sampled crossing is bracketed and located; each
    near-zero local minimum of the samples before it is refined (golden section) and, if it
    crosses, its crossing located; the earliest wins (module docstring).
    """
    r, m = values.shape
    q = np.arange(m)
    eligible = q[None] >= start[:, None]
    hit = crossed(values) & eligible
    has = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    out = np.full(r, np.inf)
    now = np.nonzero(has & (first == start))[0]
    out[now] = thetas[first[now]]
    inner = np.nonzero(has & (first > start))[0]
    if inner.size:
        k = first[inner]
        _, out[inner] = _bracket_root(lambda sel, th: evaluate(inner[sel], th), thetas[k - 1],
                                      thetas[k], values[inner, k - 1], values[inner, k], crossed,
                                      tol[inner])
    inf = np.full((r, 1), np.inf)
    left = np.where(q[None] > start[:, None], np.hstack([inf, values[:, :-1]]), np.inf)
    right = np.hstack([values[:, 1:], inf])
    spread = np.maximum(np.where(np.isfinite(left), np.abs(left - values), 0.0),
                        np.where(np.isfinite(right), np.abs(right - values), 0.0))
    before = q[None] < np.where(has, first, m)[:, None]     # dips before a sampled crossing
    candidate = before & eligible & (values <= left) & (values <= right) & (values - spread <= 0)
    rows, k = np.nonzero(candidate)
    if rows.size:
        a, b = thetas[np.maximum(k - 1, start[rows])], thetas[np.minimum(k + 1, m - 1)]
        theta_min, f_min = _golden_min(lambda sel, th: evaluate(rows[sel], th), a, b)
        dip = np.nonzero(crossed(f_min))[0]
        if dip.size:
            d = rows[dip]
            f_a = evaluate(d, a[dip])
            _, th = _bracket_root(lambda sel, th: evaluate(d[sel], th), a[dip], theta_min[dip],
                                  f_a, f_min[dip], crossed, tol[d])
            np.minimum.at(out, d, th)
    return out


def _golden_min(f: Callable, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised golden-section search for the minimum of f(sel, θ) on [a, b] per row."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    everyone = np.arange(a.size)
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(everyone, c), f(everyone, d)
    for _ in range(GOLDEN_ITERATIONS):
        left = fc < fd
        b, a = np.where(left, d, b), np.where(left, a, c)
        new = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        f_new = f(everyone, new)
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, f_new, fd), np.where(left, fc, f_new))
    best = fc < fd
    return np.where(best, c, d), np.where(best, fc, fd)
