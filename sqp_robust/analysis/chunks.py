"""Monte Carlo in chunks (the chunk contract of :mod:`sqp_robust.analysis.montecarlo`): a task
of plain data, :func:`run_chunk`, and summaries that merge associatively in chunk order."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sqp_robust.analysis.coverage import coverage_counts
from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)
from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.outcome import NUMERICAL_FAILURE, Replay
from sqp_robust.replays.plan import ReplayPlan

CHUNK_SIZE = 4096


MIN_CHUNK = 64                   # samples per chunk at least, with several workers …


CHUNKS_PER_WORKER = 4            # … that each get this many chunks for load balance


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
        out = {name: json_list(getattr(self, name)) for name in self.COLUMNS[:-1]}
        if self.x0_offset is not None:
            out["x0_offset"] = json_list(self.x0_offset)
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
    labels = list(dict.fromkeys([label for _, _, label in plan.checks]
                                + [label for _, _, label in plan.impacts]))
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
    traces = tuple(trace_json(rep, b, task.x0) for b in np.nonzero(traced)[0])
    return ChunkSummary(n, counts, failures, traces, inside, total, *between,
                        time.perf_counter() - start)


def trace_json(rep: Replay, b: int, X0) -> dict:
    """Sample b's replay in the plot layout (``trials`` of the Monte Carlo JSON)."""
    modes = rep.plan.modes
    return {
        "p": rep.p[b].tolist(), "failure": rep.failure[b],
        **({"x0": X0[b].tolist()} if X0 is not None else {}),
        "failure_time": json_float(rep.failure_time[b]),
        "switch_times": [json_float(v) for v in rep.switch_times[b]],
        "final_mode": modes[int(rep.final_mode[b])],
        "modes": [{"x": json_list(rec.x[b].reshape(-1, rec.x.shape[-1])),
                   "constraints": {name: json_list(rec.constraints[b, ..., j].reshape(-1))
                                   for j, name in enumerate(rec.constraint_names)},
                   "in_mode": rec.in_mode[b].reshape(-1).tolist()} for rec in rep.modes],
    }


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


def json_list(a) -> list:
    """An array as nested lists with non-finite floats as null."""
    a = np.asarray(a)
    if a.dtype == object:
        return a.tolist()
    if a.dtype.kind in "iub":
        return a.tolist()
    out = a.astype(object)
    out[~np.isfinite(a)] = None
    return out.tolist()


def json_float(v) -> Optional[float]:
    return float(v) if np.isfinite(v) else None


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


def aggregate(summaries, on_chunk: Optional[Callable[[ChunkSummary], None]] = None
              ) -> ChunkSummary:
    """Merge chunk summaries in the order given (a stream: one chunk held at a time)."""
    total = None
    for part in summaries:
        total = part if total is None else total.merge(part)
        if on_chunk is not None:
            on_chunk(total)
    return total
