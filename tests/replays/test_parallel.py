"""Chunked, parallel and distributed Monte Carlo (sqp_robust.chunks, sqp_robust.common.parallel).

The reference of every check is one plain :func:`replay` of all samples at once, which shares
no code with the chunking, the executors or the merging of summaries.
"""

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.common.io import dumps_json
from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.chunks import aggregate, chunk_tasks, failure_counts, run_chunk
from sqp_robust.analysis.coverage import coverage, plan_constraints
from sqp_robust.results.solve_result import as_solve_result
from sqp_robust.analysis.montecarlo import monte_carlo
from sqp_robust.common.parallel import BackendError, ProcessMap, ordered_stream, worker_count
from sqp_robust.problem.loading import load_problem
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
from sqp_robust.solver.api import solve

CLI = [sys.executable, "-m", "sqp_robust"]


def _strip(report) -> dict:
    """The report as JSON without its timing (the only entry that may differ by backend)."""
    data = report.to_json() if hasattr(report, "to_json") else report
    return json.loads(dumps_json({k: v for k, v in data.items() if k != "time_s"}))


@pytest.fixture(scope="module")
def slip(solved):
    """(problem, nominal result JSON) of the SLIP: most of its samples fail."""
    return load_problem("slip_hopper"), solved("slip_hopper", "nominal").to_json()


@pytest.fixture(scope="module")
def slip_closed_loop():
    """A closed-loop SLIP with initial-state uncertainty (x₀ samples are chunked too)."""
    data = load_problem("slip_closed_loop").to_json()
    data["initial_state_uncertainty"] = {"delta_max": [0.01, 0.05]}
    problem = load_problem(data)
    return problem, solve(problem, "nominal").to_json()


def _tasks(problem, result, P, chunk):
    plan = ReplayPlan.from_result(result, problem)
    return chunk_tasks(ModelRef.of(problem.compiled_model()), plan, P, None, IntegratorOptions(),
                       5, plan_constraints(as_solve_result(result, problem)), chunk)


# ---------------------------------------------------------------------------------------
# chunks on several workers against one replay of everything

@pytest.mark.parametrize("case", ["slip", "slip_closed_loop"])
def test_two_workers_give_one_replay_of_all_samples(case, request):
    problem, result = request.getfixturevalue(case)
    samples = 120
    mc = monte_carlo(problem, result, samples=samples, seed=4, progress=False, max_traces=5,
                     chunk_size=17, workers=2, self_check=False).to_json()
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", 4)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, samples, "ellipsoid", 4)
    assert (X0 is not None) == (case == "slip_closed_loop")
    plan = ReplayPlan.from_result(result, problem)
    rep = replay(problem.compiled_model(), plan, P, x0_samples=X0, options=IntegratorOptions())
    assert 0 < int(rep.failed.sum()) < samples
    counts = failure_counts(rep)
    assert {k: v for k, v in mc["failures"].items() if k in counts} == counts
    assert not any(v for k, v in mc["failures"].items() if k not in counts)
    assert mc["failed"] == int(rep.failed.sum())
    assert mc["coverage"] == coverage(rep, plan_constraints(as_solve_result(result, problem)))
    table = mc["failure_samples"]
    assert table["index"] == np.nonzero(rep.failed)[0].tolist()
    assert table["label"] == rep.failure[rep.failed].tolist()
    assert np.array_equal(table["p"], P[rep.failed])
    assert ("x0_offset" in table) == (X0 is not None)


def test_a_user_model_travels_as_generated_source():
    from sqp_robust.models.slip_hopper import build_model
    from sqp_robust.model.usermodel import compile_model

    user = compile_model(build_model())
    ref = ModelRef.of(user)
    assert ref.source is not None and not ref.builtin and ref.model_file is None
    assert "import sympy" not in ref.source
    assert ModelRef.of(load_problem("slip_hopper").compiled_model()).builtin
    shipped = pickle.loads(pickle.dumps(ref))
    assert shipped.compiled is None and shipped.source == ref.source
    assert shipped.load().parameter_names == user.parameter_names
    tampered = pickle.loads(pickle.dumps(ModelRef(ref.name, None, "0" * 40, None, ref.source)))
    with pytest.raises(ValueError, match="SHA1"):
        tampered.load()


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
    kwargs = dict(samples=120, seed=3, progress=False, max_traces=3, chunk_size=25,
                  self_check=False)
    serial = _strip(monte_carlo(problem, result, **kwargs))
    old_name = _strip(monte_carlo(problem, result, map=map, **kwargs))
    eager = _strip(monte_carlo(problem, result, workers=lambda f, it: list(map(f, it)),
                               **kwargs))
    pooled = _strip(monte_carlo(problem, result, workers=2, **kwargs))
    assert serial == old_name == eager == pooled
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
    """run_chunk, except that the worker process dies on its first try of the second chunk."""
    marker, task = item
    if task.offset == 25 and not Path(marker).exists():
        Path(marker).write_text("died once")
        os._exit(17)
    return run_chunk(task)


def test_a_worker_process_that_dies_has_its_chunk_rerun(slip, tmp_path):
    problem, result = slip
    P = sample_parameters(problem.p_nominal, problem.delta_max, 100, "ellipsoid", 5)
    tasks = _tasks(problem, result, P, 25)
    serial = aggregate(map(run_chunk, tasks))
    marker = str(tmp_path / "died")
    with ProcessMap(2) as mapper:
        pooled = aggregate(mapper(dying_run_chunk, [(marker, t) for t in tasks]))
    assert Path(marker).exists()               # the worker did die
    assert pooled.samples == serial.samples == 100 and pooled.counts == serial.counts
    assert (pooled.coverage_inside, pooled.coverage_total) == \
        (serial.coverage_inside, serial.coverage_total)
    assert json.dumps(pooled.failures.to_json()) == json.dumps(serial.failures.to_json())
    assert json.dumps(pooled.traces) == json.dumps(serial.traces)


def test_cli_workers_two_writes_the_serial_report(slip, tmp_path):
    problem, result = slip
    path = tmp_path / "r.json"
    path.write_text(json.dumps(result))
    out = tmp_path / "mc.json"
    proc = subprocess.run(CLI + ["montecarlo", str(path), "--samples", "150", "--seed", "2",
                                 "--workers", "2", "--chunk-size", "30", "--no-self-check",
                                 "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "5 chunks of 30 on 2 worker processes" in proc.stderr
    serial = monte_carlo(problem, result, samples=150, seed=2, progress=False, self_check=False)
    assert _strip(json.loads(out.read_text())) == _strip(serial)


@pytest.mark.parametrize("args, message", [
    (["--workers", "0"], "--workers must be a positive integer or -1 (every core), got 0"),
    (["--chunk-size", "0"], "--chunk-size must be at least 1, got 0"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
     "--workers and --scheduler exclude each other")])
def test_cli_backend_options_are_checked_in_one_line(slip, tmp_path, capsys, args, message):
    from sqp_robust.cli import main

    path = tmp_path / "r.json"
    path.write_text(json.dumps(slip[1]))
    assert main(["montecarlo", str(path), "--out", str(tmp_path / "mc.json")] + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sqp-robust montecarlo: error: {message}"), err
    assert not (tmp_path / "mc.json").exists()
