"""Monte Carlo: a plan replayed on the true hybrid system under sampled parameters.

Chunk contract (for parallel and distributed runs, issue 16)
-------------------------------------------------------------
The samples are processed in chunks and aggregated as a stream, so memory is O(chunk):

* ``run_chunk(task: ChunkTask) -> ChunkSummary`` is a pure, picklable, module-level function.
  A :class:`ChunkTask` carries plain data only: the model reference (:class:`ModelRef`: a
  built-in name, or a model-file path with the SHA1 of its generated code, checked on load),
  the plan (:class:`~sqp_robust.replays.plan.ReplayPlan`, arrays), the chunk's parameter
  samples ``p`` (and initial states ``x0``), their global sample ``offset``, the integrator
  options, how many leading samples keep traces, and the planned tube for coverage.
* ``ChunkSummary.merge(other)`` is associative; merging the summaries of consecutive chunks in
  chunk order gives the same result (counts, the list of every failure, traces, coverage
  counts) for any chunking, as each sample's replay depends on that sample alone.
* :func:`monte_carlo` draws the samples (:mod:`sqp_robust.analysis.sampling`, unchanged draws), builds
  the tasks (:func:`chunk_tasks`), applies ``map(run_chunk, tasks)`` — the builtin ``map`` by
  default, or any map-like callable (``executor.map``, a Dask wrapper) — and merges in order.

Implements PROBLEMS.md's failure rules through :mod:`sqp_robust.replays.engine` (the accurate
replay by default; ``integrator="plan"`` replays on the plan's own grid, for diagnosis) and
METHOD.md's Monte Carlo JSON (:class:`MonteCarloResult`).  Statistics: the failure probability
with its 95 % Clopper–Pearson interval, overall and per failure label; ``certify=P`` chooses
n = ⌈ln 0.05 / ln(1 − P)⌉ samples, the fewest with which zero failures show p_fail ≤ P at 95 %
confidence (one-sided Clopper–Pearson bound), and reports whether it was shown.  A self-check
replays a bounded subset (every failure up to a cap, plus as many successes) at a 10× tighter
tolerance and reports whether the counts agree.

Coverage is the fraction of replayed constraint values within the planned tube value ± radius
at the plan's sub-step points away from switches (METHOD.md), counted per sample up to its
failure (a failed trajectory is not the system the tube describes)."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from sqp_robust.common.progress import progress_stream
from sqp_robust.analysis.chunks import (
    ChunkSummary,
    ChunkTask,
    FailureTable,
    aggregate,
    chunk_tasks,
    default_chunk_size,
    run_chunk,
)
from sqp_robust.analysis.coverage import midpoint_tube, plan_constraints
from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)
from sqp_robust.analysis.statistics import (
    CONFIDENCE,
    certification_samples,
    probability_json,
    upper_bound,
)
from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import INTEGRATORS, IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.results.solve_result import as_solve_result

SELF_CHECK_FAILURES = 200        # at most this many failures re-run by the self-check …


SELF_CHECK_SUCCESSES = 100       # … plus this many successes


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


def failure_text(failed: int, samples: int, counts: dict) -> str:
    """``689/1000 failed (overload 535, bottom_out 154)``: the labels that occurred with
    their counts, most frequent first (ties in the problem's order); none: ``0/1000 failed``."""
    seen = [(label, int(n)) for label, n in counts.items() if n]
    seen.sort(key=lambda item: -item[1])
    labels = ", ".join(f"{label} {n}" for label, n in seen)
    return f"{failed}/{samples} failed" + (f" ({labels})" if labels else "")


def _duration(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}"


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

    def failure_text(self) -> str:
        """``689/1000 failed (overload 535, bottom_out 154)``: the failed count and every
        label that occurred, most frequent first (:func:`failure_text`)."""
        return failure_text(self.failed, self.samples, self.failures)

    def to_json(self) -> dict:
        s = self.summary
        return {
            "schema_version": SCHEMA_VERSION,
            "problem": self.problem, "robust": self.robust,
            "samples": self.samples, "sampling": self.sampling, "seed": self.seed,
            "parameters": self.parameters,
            "failures": self.failures, "failed": self.failed, "failure_rate": self.failure_rate,
            "coverage": self.coverage, "time_s": self.time_s,
            "chunk_time_s": s.time_s,           # the chunks' own replay time, summed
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
                               int(cov.get("between_total", 0)),
                               float(d.get("chunk_time_s", d.get("time_s", 0.0))))
        integ = d.get("integrator", {"integrator": "plan"})
        foreign = integ.get("integrator") not in INTEGRATORS      # another engine: MuJoCo
        options = IntegratorOptions() if foreign else IntegratorOptions(
            **{k: integ[k] for k in ("integrator", "rtol", "atol", "monitor_points") if k in integ})
        empty = ChunkSummary(1, {}, FailureTable.empty(0, None))
        known = set(cls(None, None, 1, "", None, {}, options, empty, 0.0).to_json())
        extra = {k: v for k, v in d.items() if k not in known}
        if foreign:
            extra["integrator"] = integ                   # written back as it was read
        return cls(d.get("problem"), d.get("robust"), int(d["samples"]), d["sampling"],
                   d.get("seed"), d.get("parameters", {}), options, summary,
                   float(d.get("time_s", 0.0)), tuple(d.get("trial_modes", [])),
                   d.get("self_check"), d.get("certify"), extra)


@limited_blas_threads
def monte_carlo(problem, result, samples: int = 100, sampling: str = "ellipsoid",
                seed: Optional[int] = 0, progress=True, max_traces: int = 100,
                options: Optional[IntegratorOptions] = None, chunk_size: Optional[int] = None,
                certify: Optional[float] = None, self_check: bool = True,
                map: Optional[Callable] = None, model_file: Optional[str] = None,
                workers=1) -> MonteCarloResult:
    """Replay a solve result under sampled parameters (module docstring).

    ``problem`` is a Problem (or a name or path for :func:`load_problem`): its uncertainty set
    is sampled, its model replays; ``result`` a :class:`~sqp_robust.results.solve_result.
    SolveResult` (or its JSON, read with :meth:`SolveResult.from_json`).  ``options`` picks the integrator
    (default: the accurate replay at its default tolerance).  ``certify=P`` overrides
    ``samples`` with :func:`certification_samples`.  ``max_traces`` leading samples keep their
    trajectories (``trials``, the plot layout).  ``workers`` runs the chunks: 1 (this
    process), a number of worker processes (−1: every core), or a map-like callable
    ``workers(func, tasks)`` yielding results in order (SciPy's convention; e.g.
    :class:`sqp_robust.common.parallel.DaskMap`); ``map`` is the same as a callable ``workers``.
    ``chunk_size`` defaults to :func:`default_chunk_size`; the result depends on neither.
    """
    from sqp_robust.common.parallel import describe, executor, worker_count
    problem = load_problem(problem)
    result = as_solve_result(result, problem)
    options = IntegratorOptions() if options is None else options
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(result, problem)
    if certify is not None:
        samples = certification_samples(certify)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, sampling, seed)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, samples, sampling, seed)
    ref = ModelRef.of(model, model_file or result.model_file)
    workers = map or workers
    chunk_size = chunk_size or default_chunk_size(samples, worker_count(workers))
    between = midpoint_tube(problem, plan) if options.is_dopri5 else None
    tasks = chunk_tasks(ref, plan, P, X0, options, max_traces, plan_constraints(result),
                        chunk_size, between)
    log = progress_stream(progress)
    if log is not None:
        log.write(f"montecarlo: replaying {problem.name} with {samples} {sampling} samples "
                  f"(seed {seed}), {_integrator_text(options)}, {len(tasks)} chunks of "
                  f"{min(chunk_size, samples)} on {describe(workers)}\n")
    warm_up = compile_replay(model, tasks[0], log)
    if log is not None and warm_up > WARM_UP_SHOWN:
        log.write(f"montecarlo: replay kernels compiled in {warm_up:.1f} s (not counted in the "
                  "replay time or the rate)\n")
    bar = Progress(log, samples, log is not None)
    start = time.perf_counter()
    with executor(workers) as mapper:
        summary = aggregate(mapper(run_chunk, tasks), lambda total: bar(total.samples,
                                                                        total.failed))
    elapsed = time.perf_counter() - start
    check = _self_check(ref, plan, P, X0, options, summary) if self_check else None
    if log is not None:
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
        result.problem.name, result.robust, int(samples),
        sampling, seed, {"names": list(model.parameter_names),
                         "nominal": problem.p_nominal.tolist(),
                         "delta_max": problem.delta_max.tolist()},
        options, summary, elapsed, tuple(_trial_modes(plan, model)), check, cert)


WARM_UP_SHOWN = 1.0       # s: a kernel warm-up longer than this is reported


WARM_UP_NOTICE = 3.0      # s: a warm-up still running after this is compiling: say so


def compile_replay(model: CompiledModel, task: ChunkTask, log=None) -> float:
    """Run the first chunk's work on its first sample before the clock starts, so that the
    compiled replay loop and the model's kernels are compiled (or loaded from numba's cache)
    here and not inside the first chunk, whose time would otherwise turn into a rate of a few
    samples per second; returns the seconds it took (≈ 0 without the compiled loop, or once
    compiled in this process).  ``log``: a stream told, if the warm-up is still running after
    :data:`WARM_UP_NOTICE` s and no cold-cache notice was given, that it is compiling (the
    loop for a kind of mode — Lagrangian after explicit — is compiled on its first use)."""
    import threading

    from sqp_robust.replays.compiled_loop import compiled_replay_usable, replay_cache_was_cold
    from sqp_robust.replays.ops import mode_ops

    if task.options.integrator != "accurate" or \
            not compiled_replay_usable(mode_ops(model, task.plan)):
        return 0.0
    notice = None
    if log is not None and not replay_cache_was_cold():
        notice = threading.Timer(WARM_UP_NOTICE, _write_line, (log, (
            "montecarlo: compiling the replay loop for this model's kind of modes with numba "
            "— its first run on this machine or after an update, up to a minute, once")))
        notice.daemon = True
        notice.start()
    start = time.perf_counter()
    try:
        run_chunk(replace(task, p=task.p[:1], x0=None if task.x0 is None else task.x0[:1]))
    finally:
        if notice is not None:
            notice.cancel()
    elapsed = time.perf_counter() - start
    if elapsed > WARM_UP_SHOWN:       # compiled: collect the compiler's garbage now, too
        import gc

        gc.collect()
        elapsed = time.perf_counter() - start
    return elapsed


def _write_line(stream, text: str) -> None:
    try:
        stream.write(text + "\n")
        stream.flush()
    except (OSError, ValueError):
        pass


def _integrator_text(options: IntegratorOptions) -> str:
    if not options.is_dopri5:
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
    if not options.is_dopri5:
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
