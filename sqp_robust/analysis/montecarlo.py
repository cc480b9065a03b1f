"""Monte Carlo: a plan replayed on the true hybrid system under sampled parameters.

Chunk contract (for parallel and distributed runs, issue 16)
-------------------------------------------------------------
The samples are processed in chunks and aggregated as a stream, so memory is O(chunk):

* ``run_chunk(task: ChunkTask) -> ChunkSummary`` is a pure, picklable, module-level function.
  A :class:`ChunkTask` carries plain data only: the model reference (:class:`ModelRef`: a
  built-in name, or a model-file path with the SHA1 of its generated code, checked on load),
  the plan (:class:`~sqp_robust.replay.engine.ReplayPlan`, arrays), the chunk's parameter
  samples ``p`` (and initial states ``x0``), their global sample ``offset``, the integrator
  options, how many leading samples keep traces, and the planned tube for coverage.
* ``ChunkSummary.merge(other)`` is associative; merging the summaries of consecutive chunks in
  chunk order gives the same result (counts, the list of every failure, traces, coverage
  counts) for any chunking, as each sample's replay depends on that sample alone.
* :func:`monte_carlo` draws the samples (:mod:`sqp_robust.analysis.sampling`, unchanged draws), builds
  the tasks (:func:`chunk_tasks`), applies ``map(run_chunk, tasks)`` — the builtin ``map`` by
  default, or any map-like callable (``executor.map``, a Dask wrapper) — and merges in order.

Implements PROBLEMS.md's failure rules through :mod:`sqp_robust.replay.engine` (the accurate
replay by default; ``integrator="plan"`` replays on the plan's own grid, for diagnosis) and
METHOD.md's Monte Carlo JSON (:class:`MonteCarloResult`).  Statistics: the failure probability
with its 95 % Clopper–Pearson interval, overall and per failure label; ``certify=P`` chooses
n = ⌈ln 0.05 / ln(1 − P)⌉ samples, the fewest with which zero failures show p_fail ≤ P at 95 %
confidence (one-sided Clopper–Pearson bound), and reports whether it was shown.  A self-check
replays a bounded subset (every failure up to a cap, plus as many successes) at a 10× tighter
tolerance and reports whether the counts agree.

Coverage is the fraction of replayed constraint values within the planned tube value ± radius
at the plan's sub-step points away from switches (METHOD.md), counted per sample up to its
failure (a failed trajectory is not the system the tube describes).
"""

from __future__ import annotations

import functools
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from scipy.stats import beta

from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)
from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.model.compiled import CompiledModel, load_model
from sqp_robust.problem.description import Problem
from sqp_robust.problem.loading import load_problem
from sqp_robust.replay.engine import (  # noqa: F401
    NUMERICAL_FAILURE,
    IntegratorOptions,
    ModeRecord,
    Replay,
    ReplayPlan,
    replay,
)

CHUNK_SIZE = 4096
MIN_CHUNK = 64                   # samples per chunk at least, with several workers …
CHUNKS_PER_WORKER = 4            # … that each get this many chunks for load balance
CONFIDENCE = 0.95
SELF_CHECK_FAILURES = 200        # at most this many failures re-run by the self-check …
SELF_CHECK_SUCCESSES = 100       # … plus this many successes


# ---------------------------------------------------------------------------------------
# statistics

def clopper_pearson(failed: int, samples: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided Clopper–Pearson interval for a binomial proportion (failed of samples)."""
    alpha = 1.0 - level
    lo = 0.0 if failed == 0 else float(beta.ppf(alpha / 2, failed, samples - failed + 1))
    hi = 1.0 if failed == samples else float(beta.ppf(1 - alpha / 2, failed + 1, samples - failed))
    return lo, hi


def upper_bound(failed: int, samples: int, level: float = CONFIDENCE) -> float:
    """One-sided Clopper–Pearson upper confidence bound on p_fail."""
    return 1.0 if failed == samples else float(beta.ppf(level, failed + 1, samples - failed))


def certification_samples(target: float, level: float = CONFIDENCE) -> int:
    """Fewest samples with which zero failures show p_fail ≤ target at ``level`` confidence."""
    if not 0.0 < target < 1.0:
        raise ValueError(f"certify target must lie in (0, 1), got {target!r}")
    return int(math.ceil(math.log(1.0 - level) / math.log1p(-target)))


def probability_json(failed: int, samples: int) -> dict:
    lo, hi = clopper_pearson(failed, samples)
    return {"estimate": failed / samples, "ci95": [lo, hi], "method": "clopper-pearson"}


# ---------------------------------------------------------------------------------------
# the model a chunk replays on

@dataclass(frozen=True)
class ModelRef:
    """How a worker finds the model: a built-in ``name``; or a user model's generated NumPy
    ``source`` (what travels to other processes and machines: no SymPy, and the model file is
    not executed there) with its SHA1 ``code_sha1``, checked on load; or, without source, a
    ``model_file`` whose generated code must have that SHA1.  ``compiled`` (not pickled)
    short-cuts the load in the process that built the reference."""

    name: str
    model_file: Optional[str] = None
    code_sha1: Optional[str] = None
    compiled: Optional[CompiledModel] = field(default=None, compare=False, repr=False)
    source: Optional[str] = field(default=None, compare=False, repr=False)

    @classmethod
    def of(cls, model: CompiledModel, model_file: Optional[str] = None) -> "ModelRef":
        builtin = model.module.__name__ == f"sqp_robust.models.generated.{model.name}"
        source = None if builtin else getattr(model.module, "GENERATED_SOURCE", None)
        return cls(model.name, model_file, getattr(model.module, "SOURCE_SHA1", None), model,
                   source)

    @property
    def builtin(self) -> bool:
        return self.model_file is None and self.source is None

    def load(self) -> CompiledModel:
        if self.compiled is not None:
            return self.compiled
        if self.source is not None:
            return _load_source(self.name, self.source, self.code_sha1)
        if self.builtin:
            return load_model(self.name)
        return _load_model_file(self.model_file, self.code_sha1)

    def __getstate__(self):
        if self.compiled is not None and self.builtin and \
                self.compiled.module.__name__ != f"sqp_robust.models.generated.{self.name}":
            raise TypeError(f"model {self.name} is neither built in nor from a model file; it "
                            "cannot be sent to another process")
        return {"name": self.name, "model_file": self.model_file, "code_sha1": self.code_sha1,
                "compiled": None, "source": self.source}

    def __setstate__(self, state):
        for key, value in state.items():
            object.__setattr__(self, key, value)


@functools.lru_cache(maxsize=8)
def _load_model_file(path: str, code_sha1: Optional[str]) -> CompiledModel:
    from sqp_robust.model.usermodel import load_model_file

    model = load_model_file(path)
    found = getattr(model.module, "SOURCE_SHA1", None)
    if code_sha1 is not None and found != code_sha1:
        raise ValueError(f"model file {path}: its generated code has SHA1 {found}, the plan "
                         f"was made with {code_sha1}")
    return model


@functools.lru_cache(maxsize=8)
def _load_source(name: str, source: str, code_sha1: Optional[str]) -> CompiledModel:
    """A user model from its generated source (per-process memo: compiled once per worker)."""
    import hashlib

    from sqp_robust.model.usermodel import module_from_source

    found = hashlib.sha1(source.encode("utf-8")).hexdigest()
    if code_sha1 is not None and found != code_sha1:
        raise ValueError(f"model {name}: the generated source received has SHA1 {found}, the "
                         f"plan was made with {code_sha1}")
    return CompiledModel(module_from_source(source, f"sqp_robust_remote_{name}_{found[:12]}",
                                            f"<generated code of model {name}>"))


# ---------------------------------------------------------------------------------------
# one chunk

@dataclass(frozen=True, eq=False)
class ChunkTask:
    """Everything :func:`run_chunk` needs, as plain (picklable) data."""

    model: ModelRef
    plan: ReplayPlan
    p: np.ndarray                     # (n, n_p)
    offset: int                       # global index of p[0]
    options: IntegratorOptions
    x0: Optional[np.ndarray] = None   # (n, n_x)
    traces: int = 0                   # samples with global index < traces keep traces
    planned: dict = field(default_factory=dict)   # plan_constraints(result), for coverage
    between: Optional[dict] = None    # midpoint_tube(…): the tube at sub-step midpoints


@dataclass(frozen=True, eq=False)
class FailureTable:
    """Every failed sample, columnar: global index, label, time, hybrid mode, constraint,
    its value at the failure instant, p and the x₀ offset (x₀ − planned x₀)."""

    index: np.ndarray
    label: np.ndarray                 # object
    time: np.ndarray
    mode: np.ndarray                  # object: hybrid mode name
    constraint: np.ndarray            # object: constraint name or None
    value: np.ndarray
    p: np.ndarray                     # (k, n_p)
    x0_offset: Optional[np.ndarray]   # (k, n_x) or None

    COLUMNS = ("index", "label", "time", "mode", "constraint", "value", "p", "x0_offset")

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def concatenate(cls, a: "FailureTable", b: "FailureTable") -> "FailureTable":
        cols = {}
        for name in cls.COLUMNS:
            u, v = getattr(a, name), getattr(b, name)
            cols[name] = None if u is None or v is None else np.concatenate([u, v])
        return cls(**cols)

    def to_json(self) -> dict:
        out = {name: _json_list(getattr(self, name)) for name in self.COLUMNS[:-1]}
        if self.x0_offset is not None:
            out["x0_offset"] = _json_list(self.x0_offset)
        return out

    @classmethod
    def from_json(cls, d: dict, n_p: int) -> "FailureTable":
        def floats(key):
            return np.array([np.nan if v is None else v for v in d.get(key, [])], dtype=float)

        x0 = d.get("x0_offset")
        return cls(np.asarray(d.get("index", []), dtype=int),
                   np.asarray(d.get("label", []), dtype=object), floats("time"),
                   np.asarray(d.get("mode", []), dtype=object),
                   np.asarray(d.get("constraint", []), dtype=object), floats("value"),
                   np.asarray(d.get("p", []), dtype=float).reshape(-1, n_p),
                   None if x0 is None else np.asarray(x0, dtype=float).reshape(len(x0), -1))

    @classmethod
    def empty(cls, n_p: int, n_x: Optional[int]) -> "FailureTable":
        none = np.zeros(0, dtype=object)
        return cls(np.zeros(0, dtype=int), none, np.zeros(0), none, none, np.zeros(0),
                   np.zeros((0, n_p)), None if n_x is None else np.zeros((0, n_x)))


@dataclass(frozen=True, eq=False)
class ChunkSummary:
    """What a chunk contributes: sample count, failures by label, every failure, traces,
    coverage counts and compute time.  :meth:`merge` is associative."""

    samples: int
    counts: dict                      # label → count, every label present
    failures: FailureTable
    traces: tuple = ()                # JSON-ready trial dicts (the plot layout)
    coverage_inside: int = 0
    coverage_total: int = 0
    between_inside: int = 0
    between_total: int = 0
    time_s: float = 0.0

    def merge(self, other: "ChunkSummary") -> "ChunkSummary":
        counts = {k: self.counts.get(k, 0) + other.counts.get(k, 0)
                  for k in dict.fromkeys([*self.counts, *other.counts])}
        return ChunkSummary(self.samples + other.samples, counts,
                            FailureTable.concatenate(self.failures, other.failures),
                            self.traces + other.traces,
                            self.coverage_inside + other.coverage_inside,
                            self.coverage_total + other.coverage_total,
                            self.between_inside + other.between_inside,
                            self.between_total + other.between_total, self.time_s + other.time_s)

    @property
    def failed(self) -> int:
        return len(self.failures)

    @property
    def coverage(self) -> Optional[float]:
        return self.coverage_inside / self.coverage_total if self.coverage_total else None

    @property
    def coverage_between(self) -> Optional[float]:
        return self.between_inside / self.between_total if self.between_total else None


def failure_labels(plan: ReplayPlan) -> list[str]:
    """Every failure label a replay of ``plan`` can report, in priority order."""
    labels = list(dict.fromkeys(label for _, _, label in plan.checks))
    return labels + [x for x in (plan.missed_contact_failure, NUMERICAL_FAILURE) if x not in labels]


@limited_blas_threads
def run_chunk(task: ChunkTask) -> ChunkSummary:
    """Replay one chunk of samples and summarise it (the picklable unit of work)."""
    start = time.perf_counter()
    model = task.model.load()
    n = len(task.p)
    traced = task.offset + np.arange(n) < task.traces
    rep = replay(model, task.plan, task.p, record=True, x0_samples=task.x0,
                 options=task.options, follow=traced, midpoints=task.between is not None)
    bad = np.nonzero(rep.failed)[0]
    mode_names = np.asarray(task.plan.modes, dtype=object)
    failures = FailureTable(
        task.offset + bad, rep.failure[bad], rep.failure_time[bad],
        mode_names[rep.failure_mode[bad]], rep.failure_constraint[bad], rep.failure_value[bad],
        rep.p[bad], None if task.x0 is None else task.x0[bad] - task.plan.x0)
    counts = {label: int(np.sum(rep.failure == label)) for label in failure_labels(task.plan)}
    inside, total = coverage_counts(rep, task.planned)
    between = coverage_counts(rep, task.between, records=rep.midpoints) if rep.midpoints \
        else (0, 0)
    traces = tuple(_trace(rep, b, task.x0) for b in np.nonzero(traced)[0])
    return ChunkSummary(n, counts, failures, traces, inside, total, *between,
                        time.perf_counter() - start)


def _trace(rep: Replay, b: int, X0) -> dict:
    """Sample b's replay in the plot layout (``trials`` of the Monte Carlo JSON)."""
    modes = rep.plan.modes
    return {
        "p": rep.p[b].tolist(), "failure": rep.failure[b],
        **({"x0": X0[b].tolist()} if X0 is not None else {}),
        "failure_time": _json_float(rep.failure_time[b]),
        "switch_times": [_json_float(v) for v in rep.switch_times[b]],
        "final_mode": modes[int(rep.final_mode[b])],
        "modes": [{"x": _json_list(rec.x[b].reshape(-1, rec.x.shape[-1])),
                   "constraints": {name: _json_list(rec.constraints[b, ..., j].reshape(-1))
                                   for j, name in enumerate(rec.constraint_names)},
                   "in_mode": rec.in_mode[b].reshape(-1).tolist()} for rec in rep.modes],
    }


# ---------------------------------------------------------------------------------------
# summaries of one replay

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


def midpoint_tube(problem: Problem, plan: ReplayPlan) -> Optional[dict]:
    """{mode: {constraint: (value, radius)}} of the planned nominal at every sub-step midpoint.

    The tube between the plan's points: the plan's inputs and δt simulated with Θ (eqs. 4,
    12–13) on 2·substeps RK4 sub-steps per interval, whose odd points are the plan's sub-step
    midpoints, and ρ = ‖Π_c D‖ there (eqs. 6–7) — the same first-order tube the planner
    imposes at its points, evaluated where it does not look.  None for a closed-loop plan
    (its law is held per planned sub-step, which a finer grid would resample).
    """
    from sqp_robust.problem.layout import PlanLayout
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.tubes.path import evaluate_path_constraints

    if plan.closed_loop:
        return None
    model = problem.compiled_model()
    layout = PlanLayout(plan.modes, plan.intervals, model.n_u, 2 * plan.substeps)
    spec, uncertainty = uncertainty_of(problem, model)
    traj = simulate_plan(model, layout, plan.x0, problem.p_nominal,
                         layout.pack(plan.inputs, plan.dts), spec)
    selected = [(m, c) for m, c, _ in plan.checks]
    out: dict = {}
    for pc in evaluate_path_constraints(model, traj, selected, uncertainty):
        odd = np.arange(pc.value.size).reshape(plan.intervals[pc.mode_index], -1)[:, 1::2]
        out.setdefault(pc.mode, {}).setdefault(pc.name, (pc.value[odd].reshape(-1),
                                                         pc.radius[odd].reshape(-1)))
    return out


def coverage_counts(rep: Replay, planned: dict, away_intervals: float = 2.0,
                    atol: float = 1e-9, records=None) -> tuple[int, int]:
    """(inside, total) replayed constraint values within the planned value ± radius.

    Counted: every checked constraint present in both, at every sub-step point of its mode
    more than ``away_intervals`` intervals (δt of that mode) from every planned switch, for
    every sample actually in that mode there and not failed before.  A mode that occurs more
    than once in the sequence is compared on its first occurrence only.  ``records`` (default
    ``rep.modes``) may be ``rep.midpoints``, with ``planned`` from :func:`midpoint_tube`.
    """
    switches = rep.plan.mode_starts[1:-1]
    inside = total = 0
    failed_at = np.where(np.isnan(rep.failure_time), np.inf, rep.failure_time)
    for i, rec in enumerate(rep.modes if records is None else records):
        if rec.name in rep.plan.modes[:i]:
            continue
        far = np.ones(rec.t.shape, dtype=bool)
        if switches.size:
            far = np.abs(rec.t[..., None] - switches).min(axis=-1) > away_intervals * rec.dt
        mask = rec.in_mode & far & (rec.t[None] <= failed_at[:, None, None])
        for j, name in enumerate(rec.constraint_names):
            if name not in planned.get(rec.name, {}):
                continue
            value, radius = planned[rec.name][name]
            if value.size != rec.t.size or radius.size != rec.t.size:
                raise ValueError(f"planned {rec.name}.{name} has {value.size} points; the "
                                 f"replay recorded {rec.t.size} points in that mode")
            ok = np.abs(rec.constraints[..., j] - value.reshape(rec.t.shape)) \
                <= radius.reshape(rec.t.shape) + atol
            inside += int(np.sum(ok & mask))
            total += int(np.sum(mask))
    return inside, total


def coverage(rep: Replay, planned: dict, away_intervals: float = 2.0,
             atol: float = 1e-9) -> Optional[float]:
    """:func:`coverage_counts` as a fraction; None when no point qualifies."""
    inside, total = coverage_counts(rep, planned, away_intervals, atol)
    return inside / total if total else None


def _json_list(a) -> list:
    """An array as nested lists with non-finite floats as null."""
    a = np.asarray(a)
    if a.dtype == object:
        return a.tolist()
    if a.dtype.kind in "iub":
        return a.tolist()
    out = a.astype(object)
    out[~np.isfinite(a)] = None
    return out.tolist()


def _json_float(v) -> Optional[float]:
    return float(v) if np.isfinite(v) else None


# ---------------------------------------------------------------------------------------
# the whole Monte Carlo

def default_chunk_size(samples: int, workers: int = 1) -> int:
    """CHUNK_SIZE samples per chunk, fewer (not under MIN_CHUNK) so that each of several
    workers gets at least CHUNKS_PER_WORKER chunks."""
    if workers <= 1:
        return CHUNK_SIZE
    return max(MIN_CHUNK, min(CHUNK_SIZE, math.ceil(samples / (CHUNKS_PER_WORKER * workers))))


def chunk_tasks(model: ModelRef, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                traces: int = 0, planned: Optional[dict] = None,
                chunk_size: int = CHUNK_SIZE, between: Optional[dict] = None
                ) -> list[ChunkTask]:
    """The samples (P, X0) cut into consecutive chunks of at most ``chunk_size``."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, got {chunk_size}")
    return [ChunkTask(model, plan, P[a:a + chunk_size], a, options,
                      None if X0 is None else X0[a:a + chunk_size], traces, planned or {},
                      between)
            for a in range(0, len(P), chunk_size)]


class Progress:
    """Samples done, failures and ETA on one stderr line (carriage return on a TTY; on a
    pipe a line at most every ~20 % of the run)."""

    def __init__(self, stream, total: int, enabled: bool = True):
        self.stream, self.total, self.enabled = stream, total, enabled
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start, self.shown = time.perf_counter(), 0.0

    def __call__(self, done: int, failed: int) -> None:
        if not self.enabled:
            return
        fraction = done / self.total
        if not self.tty and fraction < 1.0 and fraction - self.shown < 0.2:
            return
        self.shown = fraction
        elapsed = time.perf_counter() - self.start
        rate = done / elapsed if elapsed > 0 else float("inf")
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        line = (f"montecarlo: {done}/{self.total} samples ({100 * fraction:.1f} %), {failed} "
                f"failed, {rate:.0f} samples/s, ETA {_duration(eta)}")
        end = "\n" if not self.tty or fraction >= 1.0 else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


def _duration(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}"


def aggregate(summaries, on_chunk: Optional[Callable[[ChunkSummary], None]] = None
              ) -> ChunkSummary:
    """Merge chunk summaries in the order given (a stream: one chunk held at a time)."""
    total = None
    for part in summaries:
        total = part if total is None else total.merge(part)
        if on_chunk is not None:
            on_chunk(total)
    return total


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """A Monte Carlo run: METHOD.md's JSON keys and the full failure list
    (:meth:`to_json` / :meth:`from_json`); ``result["key"]`` reads the JSON view."""

    problem: str
    robust: Optional[bool]
    samples: int
    sampling: str
    seed: Optional[int]
    parameters: dict
    options: IntegratorOptions
    summary: ChunkSummary
    time_s: float
    trial_modes: tuple = ()
    self_check: Optional[dict] = None
    certify: Optional[dict] = None
    extra: dict = field(default_factory=dict)

    @property
    def failed(self) -> int:
        return self.summary.failed

    @property
    def failures(self) -> dict:
        return dict(self.summary.counts)

    @property
    def failure_rate(self) -> float:
        return self.failed / self.samples

    @property
    def coverage(self) -> Optional[float]:
        return self.summary.coverage

    def to_json(self) -> dict:
        s = self.summary
        return {
            "problem": self.problem, "robust": self.robust,
            "samples": self.samples, "sampling": self.sampling, "seed": self.seed,
            "parameters": self.parameters,
            "failures": self.failures, "failed": self.failed, "failure_rate": self.failure_rate,
            "coverage": self.coverage, "time_s": self.time_s,
            "integrator": self.options.to_json(),
            "failure_probability": probability_json(self.failed, self.samples),
            "failure_probability_by_mode": {k: probability_json(v, self.samples)
                                            for k, v in s.counts.items()},
            "coverage_between": s.coverage_between,
            "coverage_points": {"inside": s.coverage_inside, "total": s.coverage_total,
                                "between_inside": s.between_inside,
                                "between_total": s.between_total},
            "self_check": self.self_check, "certify": self.certify,
            "failure_samples": s.failures.to_json(),
            "traces": len(s.traces),
            "trial_modes": list(self.trial_modes), "trials": list(s.traces),
            **self.extra,
        }

    @functools.cached_property
    def _json(self) -> dict:
        return self.to_json()

    def __getitem__(self, key):
        return self._json[key]

    def get(self, key, default=None):
        return self._json.get(key, default)

    def keys(self):
        return self._json.keys()

    @classmethod
    def from_json(cls, d: dict) -> "MonteCarloResult":
        """Read a Monte Carlo JSON written by :meth:`to_json` (or by earlier versions)."""
        n_p = len(d.get("parameters", {}).get("names", [])) or None
        failures = FailureTable.from_json(d.get("failure_samples", {}), n_p or 0)
        cov = d.get("coverage_points", {})
        summary = ChunkSummary(int(d["samples"]), dict(d["failures"]), failures,
                               tuple(d.get("trials", [])), int(cov.get("inside", 0)),
                               int(cov.get("total", 0)), int(cov.get("between_inside", 0)),
                               int(cov.get("between_total", 0)), float(d.get("time_s", 0.0)))
        integ = d.get("integrator", {"integrator": "plan"})
        options = IntegratorOptions(**{k: integ[k] for k in ("integrator", "rtol", "atol",
                                                             "monitor_points") if k in integ})
        empty = ChunkSummary(1, {}, FailureTable.empty(0, None))
        known = set(cls(None, None, 1, "", None, {}, options, empty, 0.0).to_json())
        return cls(d.get("problem"), d.get("robust"), int(d["samples"]), d["sampling"],
                   d.get("seed"), d.get("parameters", {}), options, summary,
                   float(d.get("time_s", 0.0)), tuple(d.get("trial_modes", [])),
                   d.get("self_check"), d.get("certify"),
                   {k: v for k, v in d.items() if k not in known})


@limited_blas_threads
def monte_carlo(problem, result_json, samples: int = 100, sampling: str = "ellipsoid",
                seed: Optional[int] = 0, progress: bool = True, max_traces: int = 100,
                options: Optional[IntegratorOptions] = None, chunk_size: Optional[int] = None,
                certify: Optional[float] = None, self_check: bool = True,
                map: Optional[Callable] = None, model_file: Optional[str] = None,
                workers=1) -> MonteCarloResult:
    """Replay a solve result under sampled parameters (module docstring).

    ``problem`` is a Problem (or a name or path for :func:`load_problem`); ``result_json`` a
    :class:`~sqp_robust.results.solve_result.SolveResult` or its JSON.  ``options`` picks the integrator
    (default: the accurate replay at its default tolerance).  ``certify=P`` overrides
    ``samples`` with :func:`certification_samples`.  ``max_traces`` leading samples keep their
    trajectories (``trials``, the plot layout).  ``workers`` runs the chunks: 1 (this
    process), a number of worker processes (−1: every core), or a map-like callable
    ``workers(func, tasks)`` yielding results in order (SciPy's convention; e.g.
    :class:`sqp_robust.common.parallel.DaskMap`); ``map`` is the same as a callable ``workers``.
    ``chunk_size`` defaults to :func:`default_chunk_size`; the result depends on neither.
    """
    from sqp_robust.common.parallel import describe, executor, worker_count
    from sqp_robust.results.solve_result import as_result_json

    problem = load_problem(problem)
    result_json = as_result_json(result_json)
    options = IntegratorOptions() if options is None else options
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(result_json, problem)
    if certify is not None:
        samples = certification_samples(certify)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, sampling, seed)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, samples, sampling, seed)
    ref = ModelRef.of(model, model_file or result_json.get("model_file"))
    workers = map or workers
    chunk_size = chunk_size or default_chunk_size(samples, worker_count(workers))
    between = midpoint_tube(problem, plan) if options.integrator == "accurate" else None
    tasks = chunk_tasks(ref, plan, P, X0, options, max_traces, plan_constraints(result_json),
                        chunk_size, between)
    log = sys.stderr
    if progress:
        log.write(f"montecarlo: replaying {problem.name} with {samples} {sampling} samples "
                  f"(seed {seed}), {_integrator_text(options)}, {len(tasks)} chunks of "
                  f"{min(chunk_size, samples)} on {describe(workers)}\n")
    bar = Progress(log, samples, progress)
    start = time.perf_counter()
    with executor(workers) as mapper:
        summary = aggregate(mapper(run_chunk, tasks), lambda total: bar(total.samples,
                                                                        total.failed))
    elapsed = time.perf_counter() - start
    check = _self_check(ref, plan, P, X0, options, summary) if self_check else None
    if progress:
        log.write(f"montecarlo: {summary.failed}/{samples} failed, replay {elapsed:.3f} s\n")
        if check is not None:
            log.write(f"montecarlo: self-check at 10x tighter tolerance on {check['samples']} "
                      f"samples: {check['failed_tight']} vs {check['failed']} failed — "
                      f"{'agree' if check['agree'] else 'DISAGREE'}\n")
    cert = None
    if certify is not None:
        bound = upper_bound(summary.failed, samples)
        cert = {"target": certify, "confidence": CONFIDENCE, "samples": samples,
                "upper_bound": bound, "shown": bound <= certify}
    return MonteCarloResult(
        result_json.get("problem", problem.name), result_json.get("robust"), int(samples),
        sampling, seed, {"names": list(model.parameter_names),
                         "nominal": problem.p_nominal.tolist(),
                         "delta_max": problem.delta_max.tolist()},
        options, summary, elapsed, tuple(_trial_modes(plan, model)), check, cert)


def _integrator_text(options: IntegratorOptions) -> str:
    if options.integrator == "plan":
        return "plan-grid RK4 replay"
    return f"accurate replay (DOPRI5, rtol {options.rtol:g}, atol {options.atol:g})"


def _trial_modes(plan: ReplayPlan, model: CompiledModel) -> list[dict]:
    grid = plan.grid
    out = []
    for i, name in enumerate(plan.modes):
        mode = model.mode(name)
        names = [c for m, c, _ in plan.checks if m == name]
        out.append({"name": name, "t": grid[plan.point_index(i)].reshape(-1).tolist(),
                    "constraints": [c for c in mode.constraint_names if c in names]})
    return out


def _self_check(ref: ModelRef, plan: ReplayPlan, P, X0, options: IntegratorOptions,
                summary: ChunkSummary) -> Optional[dict]:
    """Re-run every failure (up to a cap) and some successes at a 10× tighter tolerance."""
    if options.integrator == "plan":
        return None
    failed = summary.failures.index[:SELF_CHECK_FAILURES]
    ok = np.setdiff1d(np.arange(len(P)), summary.failures.index)[:SELF_CHECK_SUCCESSES]
    subset = np.sort(np.concatenate([failed, ok])).astype(int)
    tight = options.tighter(10.0)
    rep = replay(ref.load(), plan, P[subset], record=False,
                 x0_samples=None if X0 is None else X0[subset], options=tight)
    before = np.isin(subset, summary.failures.index)
    after = rep.failed
    return {"rtol": tight.rtol, "atol": tight.atol, "samples": int(subset.size),
            "failed": int(before.sum()), "failed_tight": int(after.sum()),
            "changed": int(np.sum(before != after)), "agree": bool(before.sum() == after.sum())}
