"""Monte Carlo in chunks: a pure, picklable chunk function and an associative summary.

The contract (issue 11; issue 16 builds its executors on it):

* :class:`ChunkTask` carries everything one chunk needs and nothing that cannot travel to
  another process or machine: a :class:`ModelRef` (a built-in model by name, or a user model's
  *generated NumPy source* with its SHA1 — never pickled SymPy), the plan as plain arrays
  (:class:`~sqp_robust.montecarlo.ReplayPlan`), the planned tube (for coverage), the chunk's
  parameter (and x₀) samples and its global index and sample offset;
* :func:`run_chunk` ``(task) -> ChunkSummary`` is a pure function of the task;
* :meth:`ChunkSummary.merge` is associative and commutative: integer counts add, failure
  and trace lists are kept sorted by global sample index, and a chunk index that appears on
  both sides raises (nothing is ever counted twice);
* :func:`chunked_monte_carlo` draws the samples once, cuts them into chunks, maps
  :func:`run_chunk` over them with any map-like callable and folds the summaries as they
  arrive (memory O(chunk), plus the n_samples × n_p sample array).

Why the samples are drawn once, in the coordinator: for a seed, the draws must be exactly
those of :func:`~sqp_robust.montecarlo.sample_parameters` over all samples (the reference
counts of REFERENCE-COUNTS.md use them), and the ellipsoid draw takes all Gaussian directions
before all radii from one stream, so no per-chunk seed reproduces it.  Drawing once costs
8·n_p bytes per sample (10⁶ quadruped samples: 32 MB, well under a second) and makes the
answer independent of the chunk size, the worker count and the backend by construction: a
chunk's samples are a slice of one array, whoever replays them.
"""

from __future__ import annotations

import functools
import hashlib
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sqp_robust.compiled import CompiledModel, load_model
from sqp_robust.models import BUILTIN_MODELS
from sqp_robust.montecarlo import (NUMERICAL_FAILURE, ReplayPlan, coverage_counts, draw_samples,
                                   plan_constraints, replay, trial_json)
from sqp_robust.problem import Problem, load_problem

GENERATED_PACKAGE = "sqp_robust.models.generated."
CHUNK_BYTES = 64 * 2 ** 20        # target memory of one chunk's recorded replay
MAX_CHUNK = 20_000                # samples per chunk at most (vectorisation gains end earlier)
MIN_CHUNK = 64                    # and at least (per-chunk Python overhead)
CHUNKS_PER_WORKER = 4             # for load balance, when the memory bound allows


# ---------------------------------------------------------------------------------------
# the model, as it travels

@dataclass(frozen=True)
class ModelRef:
    """A compiled model by reference: a built-in by name, a user model by its generated source.

    ``source`` is the generated NumPy module text (codegen output, no SymPy) and ``sha1`` its
    digest; :meth:`load` rebuilds the model in any process and checks the digest.
    """

    name: str
    source: Optional[str] = None
    sha1: Optional[str] = None

    @classmethod
    def of(cls, model: CompiledModel) -> "ModelRef":
        module = model.module
        if module.__name__ == GENERATED_PACKAGE + model.name and model.name in BUILTIN_MODELS:
            return cls(model.name)
        source = getattr(module, "GENERATED_SOURCE", None)
        if source is None:
            raise ValueError(f"model {model.name} is neither built in nor loaded from generated "
                             "source, so it cannot be sent to a worker")
        return cls(model.name, source, hashlib.sha1(source.encode("utf-8")).hexdigest())

    def load(self) -> CompiledModel:
        return _load_model(self)


@functools.lru_cache(maxsize=8)
def _load_model(ref: ModelRef) -> CompiledModel:
    """Per-process memo of :meth:`ModelRef.load` (a worker compiles each model once)."""
    if ref.source is None:
        return load_model(ref.name)
    from sqp_robust.usermodel import module_from_source

    digest = hashlib.sha1(ref.source.encode("utf-8")).hexdigest()
    if digest != ref.sha1:
        raise ValueError(f"model {ref.name}: generated source SHA1 {digest} does not match the "
                         f"{ref.sha1} it was sent with")
    module = module_from_source(ref.source, f"sqp_robust_remote_{ref.name}_{digest[:12]}",
                                f"<generated code of model {ref.name}>")
    return CompiledModel(module)


# ---------------------------------------------------------------------------------------
# tasks and summaries

@dataclass(frozen=True, eq=False)
class ReplayJob:
    """What every chunk of one Monte Carlo run shares."""

    model: ModelRef
    plan: ReplayPlan
    planned: dict                  # plan_constraints(result): {mode: {name: (value, radius)}}
    max_traces: int = 100          # samples with global index below this keep their trace


@dataclass(frozen=True, eq=False)
class ChunkTask:
    """Chunk ``index``: samples ``offset`` … ``offset + len(p) − 1`` of the run."""

    job: ReplayJob
    index: int
    offset: int
    p: np.ndarray                  # (B, n_p)
    x0: Optional[np.ndarray] = None  # (B, n_x) initial states, or None (the plan's x0)


@dataclass(frozen=True)
class FailedSample:
    index: int                     # global sample index
    failure: str
    time: Optional[float]
    p: tuple[float, ...]
    x0: Optional[tuple[float, ...]] = None

    def to_json(self) -> dict:
        out = {"index": self.index, "failure": self.failure, "time": self.time,
               "p": list(self.p)}
        if self.x0 is not None:
            out["x0"] = list(self.x0)
        return out


@dataclass(frozen=True)
class ChunkSummary:
    """The aggregate of a set of chunks; :meth:`merge` is associative and commutative."""

    chunks: frozenset = frozenset()
    samples: int = 0
    counts: tuple = ()             # sorted ((label, count), …)
    inside: int = 0                # coverage numerator and denominator
    total: int = 0
    failures: tuple = ()           # FailedSample, sorted by index
    traces: tuple = ()             # (index, trial JSON), sorted by index
    replay_s: float = 0.0          # summed replay time of the chunks (a timing, not a result)

    @property
    def failed(self) -> int:
        return len(self.failures)

    def count(self, label: str) -> int:
        return dict(self.counts).get(label, 0)

    def merge(self, other: "ChunkSummary") -> "ChunkSummary":
        twice = self.chunks & other.chunks
        if twice:
            raise ValueError(f"chunk(s) {sorted(twice)} would be counted twice")
        counts = dict(self.counts)
        for label, n in other.counts:
            counts[label] = counts.get(label, 0) + n
        return ChunkSummary(self.chunks | other.chunks, self.samples + other.samples,
                            tuple(sorted(counts.items())), self.inside + other.inside,
                            self.total + other.total,
                            tuple(sorted(self.failures + other.failures, key=lambda f: f.index)),
                            tuple(sorted(self.traces + other.traces, key=lambda t: t[0])),
                            self.replay_s + other.replay_s)


def _optional_float(v) -> Optional[float]:
    return float(v) if np.isfinite(v) else None


def run_chunk(task: ChunkTask) -> ChunkSummary:
    """Replay one chunk and summarise it (a pure function of ``task``)."""
    job = task.job
    model = job.model.load()
    start = time.perf_counter()
    rep = replay(model, job.plan, task.p, record=True, x0_samples=task.x0)
    labels = [label for _, _, label in job.plan.checks]
    labels += [job.plan.missed_contact_failure, NUMERICAL_FAILURE]
    counts = {label: int(np.sum(rep.failure == label)) for label in dict.fromkeys(labels)}
    inside, total = coverage_counts(rep, job.planned)
    failures = tuple(
        FailedSample(task.offset + int(b), str(rep.failure[b]),
                     _optional_float(rep.failure_time[b]), tuple(task.p[b].tolist()),
                     None if task.x0 is None else tuple(task.x0[b].tolist()))
        for b in np.nonzero(rep.failed)[0])
    keep = range(max(0, min(job.max_traces - task.offset, rep.samples)))
    traces = tuple((task.offset + b, trial_json(rep, b, None if task.x0 is None else task.x0[b]))
                   for b in keep)
    return ChunkSummary(frozenset([task.index]), rep.samples, tuple(sorted(counts.items())),
                        inside, total, failures, traces, time.perf_counter() - start)


# ---------------------------------------------------------------------------------------
# the driver

def default_chunk_size(plan: ReplayPlan, model: CompiledModel, samples: int,
                       workers: int = 1) -> int:
    """Samples per chunk: the recorded replay of one chunk within ``CHUNK_BYTES``, and at
    least ``CHUNKS_PER_WORKER`` chunks per worker when that leaves ≥ ``MIN_CHUNK`` samples."""
    steps = len(plan.grid)
    checks = len(plan.checks)
    per_sample = 8.0 * steps * (2 * model.n_x + 2 + checks) * 1.5
    by_memory = max(1, int(CHUNK_BYTES // per_sample))
    balanced = samples if workers <= 1 else \
        max(MIN_CHUNK, math.ceil(samples / (CHUNKS_PER_WORKER * workers)))
    return max(1, min(by_memory, MAX_CHUNK, balanced, samples))


def chunk_tasks(job: ReplayJob, P: np.ndarray, X0: Optional[np.ndarray], chunk_size: int):
    """The chunk tasks of a run, lazily (each holds a view of its slice of the samples)."""
    for index, offset in enumerate(range(0, len(P), chunk_size)):
        stop = offset + chunk_size
        yield ChunkTask(job, index, offset, P[offset:stop],
                        None if X0 is None else X0[offset:stop])


@dataclass
class ChunkProgress:
    """One combined progress line on stderr (a TTY only): samples done, failures, ETA."""

    samples: int
    chunks: int
    stream: object = field(default_factory=lambda: sys.stderr)
    start: float = field(default_factory=time.perf_counter)

    def __call__(self, summary: ChunkSummary) -> None:
        stream = self.stream
        if not (hasattr(stream, "isatty") and stream.isatty()):
            return
        done = summary.samples / self.samples
        elapsed = time.perf_counter() - self.start
        eta = elapsed * (1 - done) / done if done > 0 else math.nan
        stream.write(f"\r  {summary.samples}/{self.samples} samples "
                     f"({len(summary.chunks)}/{self.chunks} chunks), {summary.failed} failed, "
                     f"{elapsed:.0f} s, ETA {eta:.0f} s   ")
        if summary.samples >= self.samples:
            stream.write("\n")
        stream.flush()


def fold(summaries, progress: Optional[Callable[[ChunkSummary], None]] = None) -> ChunkSummary:
    """Merge summaries as they arrive (streaming: only the running total is kept)."""
    total = ChunkSummary()
    for summary in summaries:
        total = total.merge(summary)
        if progress is not None:
            progress(total)
    return total


def failure_table(plan: ReplayPlan, summary: ChunkSummary) -> dict[str, int]:
    """{label: count} in the order of :func:`~sqp_robust.montecarlo.failure_counts`: every
    checked label (zeros included), then missed-contact and numerical failures if any."""
    labels = list(dict.fromkeys(label for _, _, label in plan.checks))
    table = {label: summary.count(label) for label in labels}
    for label in (plan.missed_contact_failure, NUMERICAL_FAILURE):
        if summary.count(label) and label not in table:
            table[label] = summary.count(label)
    return table


def monte_carlo_report(problem: Problem, result_json: dict, model: CompiledModel,
                       plan: ReplayPlan, sampling: str, seed, summary: ChunkSummary,
                       elapsed: float) -> dict:
    """The Monte Carlo JSON of METHOD.md from the merged summary of all chunks."""
    samples = summary.samples
    return {
        "problem": result_json.get("problem", problem.name),
        "robust": result_json.get("robust"),
        "samples": int(samples), "sampling": sampling, "seed": seed,
        "parameters": {"names": list(model.parameter_names),
                       "nominal": problem.p_nominal.tolist(),
                       "delta_max": problem.delta_max.tolist()},
        "failures": failure_table(plan, summary), "failed": summary.failed,
        "failure_rate": summary.failed / samples,
        "coverage": summary.inside / summary.total if summary.total else None,
        "time_s": elapsed,
        "failed_samples": [f.to_json() for f in summary.failures],
        "trial_modes": [{"name": name, "t": plan.grid[plan.point_index(i)].reshape(-1).tolist(),
                         "constraints": [c for m, c, _ in plan.checks if m == name]}
                        for i, name in enumerate(plan.modes)],
        "trials": [trace for _, trace in summary.traces],
    }


def chunked_monte_carlo(problem, result_json: dict, samples: int = 100,
                        sampling: str = "ellipsoid", seed: Optional[int] = 0,
                        progress: bool = True, max_traces: int = 100, workers=1,
                        chunk_size: Optional[int] = None) -> dict:
    """:func:`sqp_robust.montecarlo.monte_carlo` (see there) over chunks on any backend."""
    from sqp_robust.parallel import executor, worker_count
    from sqp_robust.results import as_result_json

    problem = load_problem(problem)
    result_json = as_result_json(result_json)
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(result_json, problem)
    P, X0 = draw_samples(problem, samples, sampling, seed)
    n_workers = worker_count(workers)
    if chunk_size is None:
        chunk_size = default_chunk_size(plan, model, samples, n_workers)
    elif isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    job = ReplayJob(ModelRef.of(model), plan, plan_constraints(result_json), max_traces)
    n_chunks = math.ceil(samples / int(chunk_size))
    log = sys.stderr
    if progress:
        log.write(f"montecarlo: replaying {problem.name} with {samples} {sampling} samples "
                  f"(seed {seed}), {len(plan.grid) - 1} steps, {n_chunks} chunks of "
                  f"{int(chunk_size)} on {_describe(workers, n_workers)}\n")
    start = time.perf_counter()
    with executor(workers) as mapper:
        summary = fold(mapper(run_chunk, chunk_tasks(job, P, X0, int(chunk_size))),
                       ChunkProgress(samples, n_chunks, log) if progress else None)
    elapsed = time.perf_counter() - start
    if summary.chunks != frozenset(range(n_chunks)):
        raise RuntimeError(f"the map returned {len(summary.chunks)} of {n_chunks} chunks")
    if progress:
        log.write(f"montecarlo: {summary.failed}/{samples} failed, replay {elapsed:.3f} s\n")
    return monte_carlo_report(problem, result_json, model, plan, sampling, seed, summary,
                              elapsed)


def _describe(workers, n: int) -> str:
    if callable(workers):
        return getattr(workers, "description", "the given map")
    return "this process" if n == 1 else f"{n} worker processes"
