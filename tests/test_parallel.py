"""Chunked, parallel and distributed Monte Carlo (sqp_robust.chunks, sqp_robust.parallel).

The reference of every check is one plain :func:`replay` of all samples at once, which shares
no code with the chunking, the executors or the merging of summaries.
"""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.chunks import (ChunkSummary, ModelRef, ReplayJob, chunk_tasks, fold,
                               run_chunk)
from sqp_robust.montecarlo import (ReplayPlan, coverage, draw_samples, failure_counts,
                                   monte_carlo, plan_constraints, replay, trial_json)
from sqp_robust.parallel import BackendError, ProcessMap, ordered_stream, worker_count
from sqp_robust.problem import load_problem
from sqp_robust.sqp import solve

CLI = [sys.executable, "-m", "sqp_robust"]


def _strip(report: dict) -> dict:
    """The report without its timing (the only entry allowed to differ between backends)."""
    return {k: v for k, v in report.items() if k != "time_s"}


@pytest.fixture(scope="module")
def slip():
    """(problem, nominal result JSON) of the SLIP: about half its samples fail."""
    problem = load_problem("slip_hopper")
    return problem, solve(problem, "nominal").to_json()


@pytest.fixture(scope="module")
def slip_closed_loop():
    """A closed-loop SLIP with initial-state uncertainty (x₀ samples are chunked too)."""
    data = load_problem("slip_closed_loop").to_json()
    data["initial_state_uncertainty"] = {"delta_max": [0.01, 0.05]}
    problem = load_problem(data)
    return problem, solve(problem, "nominal").to_json()


def _job(problem, result, max_traces=5):
    plan = ReplayPlan.from_result(result, problem)
    return ReplayJob(ModelRef.of(problem.compiled_model()), plan, plan_constraints(result),
                     max_traces)


# ---------------------------------------------------------------------------------------
# the chunk contract against one replay of everything

@pytest.mark.parametrize("case", ["slip", "slip_closed_loop"])
def test_chunked_report_equals_one_replay_of_all_samples(case, request):
    problem, result = request.getfixturevalue(case)
    samples = 150
    mc = monte_carlo(problem, result, samples=samples, seed=4, progress=False, max_traces=5,
                     chunk_size=17)
    P, X0 = draw_samples(problem, samples, "ellipsoid", 4)
    assert (X0 is not None) == (case == "slip_closed_loop")
    plan = ReplayPlan.from_result(result, problem)
    rep = replay(problem.compiled_model(), plan, P, x0_samples=X0)
    assert 0 < int(rep.failed.sum()) < samples
    assert mc["failures"] == failure_counts(rep)
    assert mc["failed"] == int(rep.failed.sum())
    assert mc["coverage"] == coverage(rep, plan_constraints(result))
    assert [f["index"] for f in mc["failed_samples"]] == np.nonzero(rep.failed)[0].tolist()
    for f in mc["failed_samples"]:
        assert f["failure"] == rep.failure[f["index"]]
        assert f["p"] == P[f["index"]].tolist()
        assert ("x0" in f) == (X0 is not None)
    traces = [trial_json(rep, b, None if X0 is None else X0[b]) for b in range(5)]
    assert json.dumps(mc["trials"]) == json.dumps(traces)


def test_chunk_size_does_not_change_the_report(slip):
    problem, result = slip
    reports = [_strip(monte_carlo(problem, result, samples=200, seed=1, progress=False,
                                  chunk_size=size)) for size in (1000, 64, 13)]
    assert reports[0] == reports[1] == reports[2]


def test_summaries_merge_associatively_and_never_count_a_chunk_twice(slip):
    problem, result = slip
    P, _ = draw_samples(problem, 90, "ellipsoid", 2)
    a, b, c = (run_chunk(t) for t in chunk_tasks(_job(problem, result), P, None, 30))

    def fields(s: ChunkSummary):
        return dataclasses.replace(s, replay_s=0.0)

    assert fields(a.merge(b).merge(c)) == fields(a.merge(b.merge(c))) == \
        fields(c.merge(a).merge(b))
    whole = run_chunk(next(chunk_tasks(_job(problem, result), P, None, 90)))
    merged = a.merge(b).merge(c)
    assert (merged.counts, merged.inside, merged.total, merged.failures) == \
        (whole.counts, whole.inside, whole.total, whole.failures)
    with pytest.raises(ValueError, match="counted twice"):
        a.merge(b).merge(a)


def test_a_user_model_travels_as_generated_source(slip):
    problem, _ = slip
    from sqp_robust.usermodel import compile_model
    from sqp_robust.models.slip_hopper import build_model

    user = compile_model(build_model())
    ref = ModelRef.of(user)
    assert ref.source is not None and "sympy" not in ref.source.split("import numpy")[0].lower()
    assert ModelRef.of(problem.compiled_model()) == ModelRef("slip_hopper")
    loaded = _unpickled(ref).load()
    assert loaded.parameter_names == user.parameter_names
    with pytest.raises(ValueError, match="SHA1"):
        _unpickled(dataclasses.replace(ref, sha1="0" * 40)).load()


def _unpickled(obj):
    import pickle

    return pickle.loads(pickle.dumps(obj))


# ---------------------------------------------------------------------------------------
# executors

def test_worker_count():
    assert worker_count(1) == 1 and worker_count(3) == 3
    assert worker_count(-1) == (os.cpu_count() or 1)
    assert worker_count(map) == 1
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers must be"):
            worker_count(bad)


def test_map_like_callables_and_worker_processes_give_the_same_report(slip):
    problem, result = slip
    kwargs = dict(samples=240, seed=3, progress=False, max_traces=3, chunk_size=40)
    serial = _strip(monte_carlo(problem, result, **kwargs))
    eager = _strip(monte_carlo(problem, result, workers=lambda f, it: list(map(f, it)),
                               **kwargs))
    pooled = _strip(monte_carlo(problem, result, workers=2, **kwargs))
    assert serial == eager == pooled
    assert serial["failed"] > 0


class _FlakyBackend:
    """In-process backend whose 'worker' is lost on the first attempt of chosen tasks."""

    def __init__(self, lose):
        self.lose, self.attempts, self.recoveries = set(lose), {}, 0

    def submit(self, func, task, index):
        import concurrent.futures as cf

        future = cf.Future()
        self.attempts[index] = self.attempts.get(index, 0) + 1
        if index in self.lose and self.attempts[index] == 1:
            future.set_exception(cf.process.BrokenProcessPool("worker died"))
        else:
            future.set_result(func(task))
        return future

    @staticmethod
    def wait_any(futures):
        pass

    @staticmethod
    def is_lost(exc):
        import concurrent.futures as cf

        return isinstance(exc, cf.process.BrokenProcessPool)

    def recover(self):
        self.recoveries += 1
        return False


def test_ordered_stream_reruns_lost_tasks_once_and_keeps_order():
    backend = _FlakyBackend(lose={1, 4})
    out = list(ordered_stream(backend, lambda x: x * x, range(8), window=3))
    assert out == [x * x for x in range(8)]
    assert backend.attempts == {i: 2 if i in (1, 4) else 1 for i in range(8)}
    stubborn = _FlakyBackend(lose={2})
    stubborn.submit = _always_lost(stubborn.submit)
    with pytest.raises(BackendError, match="task 2 lost its worker"):
        list(ordered_stream(stubborn, lambda x: x, range(4), window=2, retries=2))
    with pytest.raises(ZeroDivisionError):     # an error of the task itself is not retried
        list(ordered_stream(_FlakyBackend(()), lambda x: 1 / (x - 2), range(4), window=2))


def _always_lost(submit):
    def wrapped(func, task, index):
        if index == 2:
            import concurrent.futures as cf

            f = cf.Future()
            f.set_exception(cf.process.BrokenProcessPool("worker died"))
            return f
        return submit(func, task, index)
    return wrapped


def dying_run_chunk(item):
    """run_chunk, except that the worker process dies on its first try of chunk 1."""
    marker, task = item
    if task.index == 1 and not Path(marker).exists():
        Path(marker).write_text("died once")
        os._exit(17)
    return run_chunk(task)


def test_a_worker_process_that_dies_has_its_chunk_rerun(slip, tmp_path):
    problem, result = slip
    P, _ = draw_samples(problem, 160, "ellipsoid", 5)
    job = _job(problem, result)
    serial = fold(map(run_chunk, chunk_tasks(job, P, None, 40)))
    marker = str(tmp_path / "died")
    with ProcessMap(2) as mapper:
        pooled = fold(mapper(dying_run_chunk, [(marker, t) for t in chunk_tasks(job, P, None, 40)]))
    assert Path(marker).exists()               # the worker did die
    assert pooled.chunks == frozenset(range(4))
    assert (pooled.counts, pooled.inside, pooled.total, pooled.failures, pooled.samples) == \
        (serial.counts, serial.inside, serial.total, serial.failures, serial.samples)


def test_cli_workers_two_writes_the_serial_report(slip, tmp_path):
    problem, result = slip
    path = tmp_path / "r.json"
    path.write_text(json.dumps(result))
    out = tmp_path / "mc.json"
    proc = subprocess.run(CLI + ["montecarlo", str(path), "--samples", "300", "--seed", "2",
                                 "--workers", "2", "--chunk-size", "70", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "5 chunks of 70 on 2 worker processes" in proc.stderr
    serial = monte_carlo(problem, result, samples=300, seed=2, progress=False)
    assert _strip(json.loads(out.read_text())) == json.loads(json.dumps(_strip(serial)))
    for args, message in ((["--workers", "0"], "--workers must be a positive integer"),
                          (["--chunk-size", "0"], "--chunk-size must be at least 1"),
                          (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
                           "--workers and --scheduler exclude each other")):
        bad = subprocess.run(CLI + ["montecarlo", str(path)] + args, capture_output=True,
                             text=True, timeout=120)
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr
        assert "Traceback" not in bad.stderr
