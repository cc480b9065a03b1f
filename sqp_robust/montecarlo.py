"""Monte Carlo replay of a plan on the true hybrid system under perturbed parameters.

Implements the shared conventions of PROBLEMS.md — uncertainty set and sampling, open-loop
replay, failure, failure classification — and the Monte Carlo JSON of METHOD.md.

Open-loop replay (PROBLEMS.md "Open-loop replay"), vectorised over the samples:

* the integration grid is the plan's RK4 sub-step grid, the union over modes of mode i's
  planned interval [T_i, T_{i+1}] split into N_i·substeps equal steps;
* a sample that is actually in mode m at time t gets the input of interval
  k = clip(⌊(t − T_m)/δt_m⌋, 0, N_m − 1) of mode m (its last input held past the planned end,
  its first input used before the planned start), looked up at the step midpoint;
* from mode m_i only the planned transition to m_{i+1} is watched; it fires when the guard
  g(x, u, p, t) crosses zero from above (event detection by a bracketing root finder on the
  partial RK4 step), or at once when the guard is already ≤ 0 at the start of a step or right
  after a switch (an input jump or a reset can put it there).  The reset map is applied and the
  rest of the step is integrated in the new mode, so several switches may happen in one step;
* a sample fails (PROBLEMS.md "Failure", "Failure classification") at the first instant a
  checked constraint of its *current* mode is < 0, evaluated with that instant's input: at
  every step start (this covers input jumps and the instant after a reset) and at every step
  end, with the crossing inside a step located by the same root finder; crossings within
  ``TIE_TOLERANCE`` seconds are ties and go to the constraint listed first.  At the end of the
  horizon a sample that is not in the last planned mode fails with the problem's
  missed-contact label; a non-finite state is the failure ``numerical``.  Each sample counts
  once, under its first failure; failed samples are integrated on (for plots).

Limitation: a constraint (or guard) that dips below zero and recovers within one RK4 sub-step
is not seen, as it is not by the plan, whose constraints are imposed at the same points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from sqp_robust.compiled import CompiledMode, CompiledModel, CompiledTransition
from sqp_robust.problem import Problem, load_problem
from sqp_robust.simulate import RK4_NODES, RK4_WEIGHTS, PlanLayout

SAMPLINGS = ("ellipsoid", "box", "grid")
NUMERICAL_FAILURE = "numerical"
ROOT_TOLERANCE = 1e-13      # s: bracket width at which an event time is accepted
ROOT_ITERATIONS = 100
TIE_TOLERANCE = 1e-10       # s: constraint crossings closer than this are one instant
X0_SEED_OFFSET = 1_000_003  # seed of the initial-state draws = seed + this


# ---------------------------------------------------------------------------------------
# sampling

def sample_parameters(p_nominal, delta_max, samples: int, sampling: str = "ellipsoid",
                      seed: Optional[int] = 0) -> np.ndarray:
    """Draw ``samples`` parameter vectors (samples, n_p) (PROBLEMS.md "Sampling").

    ``ellipsoid``: uniform in E = {Σ((p − p_n)/Δ)² ≤ 1} (Gaussian direction, radius U^(1/n));
    ``box``: uniform in |p_i − p_n,i| ≤ Δ_i; ``grid``: n points per parameter,
    np.linspace(−1, 1, n) scaled by Δ, so ``samples`` must be n^n_p.  Parameters with Δ_i = 0
    are certain: they stay at p_n,i, and E, the box and the grid live in the remaining n
    dimensions (n = number of Δ_i > 0).  Seeded with ``numpy.random.default_rng(seed)``.
    """
    p_n = np.asarray(p_nominal, dtype=float).reshape(-1)
    delta = np.asarray(delta_max, dtype=float).reshape(-1)
    if p_n.shape != delta.shape:
        raise ValueError(f"p_nominal has {p_n.size} entries but delta_max has {delta.size}")
    if np.any(delta < 0) or not np.all(np.isfinite(delta)):
        raise ValueError("delta_max must be finite and non-negative")
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    if sampling not in SAMPLINGS:
        raise ValueError(f"unknown sampling {sampling!r}; expected one of {', '.join(SAMPLINGS)}")
    samples = int(samples)
    uncertain = np.nonzero(delta > 0)[0]
    n = uncertain.size
    rng = np.random.default_rng(seed)
    if not n:
        unit = np.zeros((samples, 0))
    elif sampling == "grid":
        per_axis = int(round(samples ** (1.0 / n)))
        if per_axis ** n != samples:
            raise ValueError(f"grid sampling needs samples = n^{n} (n points per uncertain "
                             f"parameter, {n} uncertain), got {samples}; e.g. "
                             f"{max(per_axis, 2) ** n}")
        axes = np.meshgrid(*[np.linspace(-1.0, 1.0, per_axis)] * n, indexing="ij")
        unit = np.stack([a.reshape(-1) for a in axes], axis=-1).reshape(samples, n)
    elif sampling == "box":
        unit = rng.uniform(-1.0, 1.0, size=(samples, n))
    else:
        direction = rng.standard_normal((samples, n))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        unit = direction * rng.uniform(size=(samples, 1)) ** (1.0 / n)
    p = np.tile(p_n, (samples, 1))
    p[:, uncertain] += unit * delta[uncertain]
    return p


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

    def _field(self, x, u, p, t):
        return self.mode.dynamics(self.model.stack(x, u, p, t))[0].value

    def flow(self, x, u, p, t, h):
        """One RK4 step of per-sample length h (n,) from (x, t), as in simulate.rk4_step."""
        hh = h[..., None]
        x_new, k = x.copy(), None
        for c, b in zip(RK4_NODES, RK4_WEIGHTS):
            k = self._field(x if k is None else x + c * hh * k, u, p, t + c * h)
            x_new += (b / 6.0) * hh * k
        return x_new

    def guard(self, x, u, p, t):
        return self.transition.guard(self.model.stack(x, u, p, t)).value

    def reset(self, x, u, p, t):
        return self.transition.reset(self.model.stack(x, u, p, t)).value

    def checks(self, x, u, p, t):
        """Checked constraint values (…, n_checks)."""
        return self.mode.constraints(self.model.stack(x, u, p, t)).value[..., self.check_index]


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
                            np.array([label for _, label in checks], dtype=object)))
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
class _ReplayState:
    """Mutable per-sample state of a replay in progress (internal)."""

    x: np.ndarray               # (B, n_x)
    mode: np.ndarray            # (B,) index into the planned sequence
    p: np.ndarray               # (B, n_p)
    failure: np.ndarray         # (B,) object: label or None
    failure_time: np.ndarray    # (B,)
    switch_times: np.ndarray    # (B, M − 1)
    U: np.ndarray = None        # (M, B, n_u) input each planned mode applies to each sample
    plan: "ReplayPlan" = None

    def fail(self, samples, labels, times) -> None:
        """Record a failure for those of ``samples`` that have not failed yet."""
        samples = np.asarray(samples, dtype=int)
        new = self.failure[samples] == None  # noqa: E711 (element-wise on an object array)
        labels = np.broadcast_to(np.asarray(labels, dtype=object), samples.shape)
        times = np.broadcast_to(times, samples.shape)
        self.failure[samples[new]] = labels[new]
        self.failure_time[samples[new]] = times[new]

    @property
    def alive(self) -> np.ndarray:
        return self.failure == None  # noqa: E711


def _switch(ops: Sequence[_ModeOps], st: _ReplayState, samples, i: int, x_minus, t):
    """Switch ``samples`` from planned mode i to i+1 at time(s) t: x⁺ = T(x⁻, u⁻, p, t).

    Closed loop, the new mode's input is sampled at once from x⁺.
    """
    if not samples.size:
        return
    st.x[samples] = ops[i].reset(x_minus, st.U[i, samples], st.p[samples], t)
    st.mode[samples] = i + 1
    st.switch_times[samples, i] = t
    if st.plan.closed_loop:
        # sample the law as the plan does: at the sub-step start t_s, with the state carried
        # back to t_s along the new mode's field (a late switch gets the input eq. 13 assumes)
        plan = st.plan
        T, h = plan.mode_starts[i + 1], plan.dts[i + 1] / plan.substeps
        t = np.broadcast_to(np.asarray(t, dtype=float), samples.shape)
        last = T + h * (plan.intervals[i + 1] * plan.substeps - 1)
        t_s = np.clip(T + h * np.floor((t - T) / h + 1e-9), T, last)
        k = np.clip(((t_s - T) / plan.dts[i + 1] + 1e-9).astype(int), 0,
                    plan.intervals[i + 1] - 1)
        x = st.x[samples]
        f = ops[i + 1]._field(x, plan.inputs[i + 1][k], st.p[samples], t)
        st.U[i + 1, samples] = plan.applied_inputs(i + 1, t_s, x - f * (t - t_s)[:, None])


def _check_instant(ops, st: _ReplayState, idx, t) -> None:
    """Fail live samples whose current mode has a checked constraint < 0 at time t (n,)."""
    for i, op in enumerate(ops):
        pos = np.nonzero((st.mode[idx] == i) & st.alive[idx])[0]
        if not pos.size or not op.check_index.size:
            continue
        s = idx[pos]
        bad = op.checks(st.x[s], st.U[i, s], st.p[s], t[pos]) < 0
        hit = np.nonzero(bad.any(axis=1))[0]
        st.fail(s[hit], op.check_labels[np.argmax(bad[hit], axis=1)], t[pos][hit])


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
    hit = np.unique(rows)
    first = np.argmax(times[hit] <= times[hit].min(axis=1, keepdims=True) + TIE_TOLERANCE, axis=1)
    st.fail(s[hit], op.check_labels[first], times[hit, first])


def _advance(ops, st: _ReplayState, idx, t0, H) -> None:
    """Advance samples idx from times t0 (n,) by H (n,) in their actual modes.

    At t0: switch samples whose watched guard is already ≤ 0 (in sequence, so simultaneous
    contacts chain), then check constraints.  Over the step: RK4 per mode group; a guard
    crossing from above is located, the constraints are checked up to just before it, the
    reset applied, and the rest of the step advanced recursively in the new mode.
    """
    for i, op in enumerate(ops[:-1]):
        pos = np.nonzero(st.mode[idx] == i)[0]
        if pos.size:
            s = idx[pos]
            now = np.nonzero(op.guard(st.x[s], st.U[i, s], st.p[s], t0[pos]) <= 0)[0]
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
            cross = np.nonzero(g_end <= 0)[0]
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

    @property
    def failed(self) -> np.ndarray:
        return self.failure != None  # noqa: E711

    @property
    def samples(self) -> int:
        return len(self.p)


def replay(model: CompiledModel, plan: ReplayPlan, p_samples, record: bool = True,
           progress: Optional[Callable[[float], None]] = None, x0_samples=None) -> Replay:
    """Replay of ``plan`` under each parameter vector of ``p_samples`` (B, n_p).

    Follows PROBLEMS.md "Open-loop replay" and "Failure classification" (see the module
    docstring), vectorised over the samples.  A closed-loop plan applies its tracking law
    u = u_ff + K (x_ref − x) at every step start (and right after a switch) to each sample.
    ``x0_samples`` (B, n_x) perturbs the initial state too.  ``progress`` is called with the
    completed fraction of the time steps.
    """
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
    st = _ReplayState(X0, np.zeros(B, dtype=int), P,
                      np.full(B, None, dtype=object), np.full(B, np.nan),
                      np.full((B, M - 1), np.nan), np.zeros((M, B, model.n_u)), plan)
    grid = plan.grid
    steps = len(grid) - 1
    hist_x = np.empty((steps + 1, B, model.n_x)) if record else None
    hist_mode = np.empty((steps + 1, B), dtype=int) if record else None
    everyone = np.arange(B)
    with np.errstate(all="ignore"):
        if record:
            hist_x[0], hist_mode[0] = st.x, st.mode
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
            st.fail(np.nonzero(~np.isfinite(st.x).all(axis=1))[0], NUMERICAL_FAILURE, grid[j + 1])
            if record:
                hist_x[j + 1], hist_mode[j + 1] = st.x, st.mode
            if progress is not None:
                progress((j + 1) / steps)
        st.fail(np.nonzero(st.mode != M - 1)[0], plan.missed_contact_failure, grid[-1])
        records = tuple(_record(ops[i], plan, i, grid, hist_x, hist_mode, P)
                        for i in range(M)) if record else ()
    return Replay(plan, P, st.failure, st.failure_time, st.switch_times, st.mode, st.x, records)


def _record(op: _ModeOps, plan: ReplayPlan, i: int, grid, hist_x, hist_mode, P) -> ModeRecord:
    """States and checked constraints at planned mode i's sub-step points, for every sample."""
    index = plan.point_index(i)                                   # (N, S+1)
    x = np.moveaxis(hist_x[index], 2, 0)                          # (B, N, S+1, n_x)
    u = np.broadcast_to(plan.inputs[i][:, None, :], index.shape + plan.inputs[i].shape[1:])[None]
    if plan.closed_loop:
        # the input held over sub-step s was sampled at point s; the interval's end point
        # carries the input of its last sub-step (as in the plan's tubes)
        held = np.minimum(np.arange(plan.substeps + 1), plan.substeps - 1)
        x_held = x[:, :, held]
        ref = plan.reference[i][:, held]
        K = plan.gains[i][:, held]
        u = u + np.einsum("kspa,bksa->bksp", K, ref[None] - x_held)
    c = op.checks(x, u, P[:, None, None, :], grid[index][None])
    names = tuple(op.mode.constraint_names[k] for k in op.check_index)
    return ModeRecord(plan.modes[i], plan.dts[i], grid[index], x, names, c,
                      np.moveaxis(hist_mode[index], 2, 0) == i)


# ---------------------------------------------------------------------------------------
# summaries

def failure_counts(rep: Replay) -> dict[str, int]:
    """{label: count}: every checked label (zeros included), then missed-contact and
    ``numerical`` failures if any occurred."""
    labels = list(dict.fromkeys(label for _, _, label in rep.plan.checks))
    counts = {label: int(np.sum(rep.failure == label)) for label in labels}
    for label in (rep.plan.missed_contact_failure, NUMERICAL_FAILURE):
        n = int(np.sum(rep.failure == label))
        if n and label not in counts:
            counts[label] = n
    return counts


def plan_constraints(result: dict) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """{mode: {constraint: (value, radius)}} from a Result JSON's ``constraints`` list, each
    array over the mode's sub-step points, interval-major (N·(substeps+1) entries)."""
    out: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for entry in result.get("constraints", []):
        out.setdefault(entry["mode"], {}).setdefault(
            entry["name"], (np.asarray(entry["value"], dtype=float),
                            np.asarray(entry["radius"], dtype=float)))
    return out


def coverage_counts(rep: Replay, planned: dict, away_intervals: float = 2.0,
                    atol: float = 1e-9) -> tuple[int, int]:
    """(inside, total): replayed constraint values within the planned tube value ± radius.

    ``planned`` is :func:`plan_constraints` of the result.  Counted: every checked constraint
    present in both, at every sub-step point of its mode that lies more than
    ``away_intervals`` intervals (δt of that mode) from every planned switch, for every sample
    that is actually in that mode there.  None when no point qualifies.  A mode that occurs
    more than once in the sequence is compared on its first occurrence only.  Integer counts,
    so that chunks of samples add up exactly (:func:`coverage` is their ratio).
    """
    switches = rep.plan.mode_starts[1:-1]
    inside = total = 0
    for i, rec in enumerate(rep.modes):
        if rec.name in rep.plan.modes[:i]:
            continue
        far = np.ones(rec.t.shape, dtype=bool)
        if switches.size:
            far = np.abs(rec.t[..., None] - switches).min(axis=-1) > away_intervals * rec.dt
        mask = rec.in_mode & far
        for j, name in enumerate(rec.constraint_names):
            if name not in planned.get(rec.name, {}):
                continue
            value, radius = planned[rec.name][name]
            if value.size != rec.t.size or radius.size != rec.t.size:
                raise ValueError(f"planned {rec.name}.{name} has {value.size} points; the plan "
                                 f"has {rec.t.size} sub-step points in that mode")
            ok = np.abs(rec.constraints[..., j] - value.reshape(rec.t.shape)) \
                <= radius.reshape(rec.t.shape) + atol
            inside += int(np.sum(ok & mask))
            total += int(np.sum(mask))
    return inside, total


def coverage(rep: Replay, planned: dict, away_intervals: float = 2.0,
             atol: float = 1e-9) -> Optional[float]:
    """Fraction of replayed constraint values within the planned tube value ± radius (see
    :func:`coverage_counts`); None when no point qualifies."""
    inside, total = coverage_counts(rep, planned, away_intervals, atol)
    return inside / total if total else None


def _json_array(a: np.ndarray) -> list:
    """A float array as nested lists with non-finite entries as null."""
    a = np.asarray(a, dtype=float)
    out = a.astype(object)
    out[~np.isfinite(a)] = None
    return out.tolist()


def _json_float(v) -> Optional[float]:
    return float(v) if np.isfinite(v) else None


def trial_json(rep: Replay, b: int, x0=None) -> dict:
    """The ``trials`` entry of sample b of a replay (``x0``: its initial state, if drawn)."""
    plan = rep.plan
    return {
        "p": rep.p[b].tolist(), "failure": rep.failure[b],
        **({"x0": np.asarray(x0).tolist()} if x0 is not None else {}),
        "failure_time": _json_float(rep.failure_time[b]),
        "switch_times": [_json_float(v) for v in rep.switch_times[b]],
        "final_mode": plan.modes[int(rep.final_mode[b])],
        "modes": [{"x": _json_array(rec.x[b].reshape(-1, rec.x.shape[-1])),
                   "constraints": {name: _json_array(rec.constraints[b, ..., j].reshape(-1))
                                   for j, name in enumerate(rec.constraint_names)},
                   "in_mode": rec.in_mode[b].reshape(-1).tolist()} for rec in rep.modes],
    }


def draw_samples(problem: Problem, samples: int, sampling: str = "ellipsoid",
                 seed: Optional[int] = 0) -> tuple[np.ndarray, Optional[np.ndarray]]:
    """(P, X0): the parameter draws of :func:`sample_parameters` and, with initial-state
    uncertainty, an independent draw of x₀ (its own stream, seed + X0_SEED_OFFSET, so that
    the parameter samples stay the same with and without x₀ uncertainty; else None)."""
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, sampling, seed)
    X0 = None
    if problem.x0_delta is not None:
        X0 = sample_parameters(problem.x0, problem.x0_delta, samples, sampling,
                               None if seed is None else seed + X0_SEED_OFFSET)
    return P, X0


def monte_carlo(problem, result_json: dict, samples: int = 100, sampling: str = "ellipsoid",
                seed: Optional[int] = 0, progress: bool = True, max_traces: int = 100,
                workers=1, chunk_size: Optional[int] = None) -> dict:
    """Replay a solve result under sampled parameters: the Monte Carlo JSON of METHOD.md.

    ``problem`` is a Problem (or a name or path for :func:`load_problem`).  Beyond the
    contract's keys it holds ``failed_samples`` (index, failure, time, p [, x0] of every
    failing sample), ``trial_modes`` (per planned mode: name, sub-step point times, checked
    constraint names) and ``trials``: for the first ``max_traces`` samples, p, failure,
    failure time, switch times, final mode and per planned mode the replayed x, checked
    constraint values and the ``in_mode`` mask at those points (flattened interval-major).

    The samples are replayed in chunks of ``chunk_size`` and aggregated as a stream
    (:mod:`sqp_robust.chunks`); ``workers`` is 1 (in this process), a number of worker
    processes (−1: every core), or a map-like callable ``workers(func, tasks)`` such as
    ``multiprocessing.Pool.imap`` or :class:`sqp_robust.parallel.DaskMap` (SciPy's
    convention).  The report is the same for every chunk size and backend.
    """
    from sqp_robust.chunks import chunked_monte_carlo

    return chunked_monte_carlo(problem, result_json, samples, sampling, seed, progress,
                               max_traces, workers, chunk_size)
