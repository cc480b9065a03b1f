"""Monte Carlo and sweeps on Dask distributed: an in-process LocalCluster, and one real
``dask scheduler`` + ``dask worker`` pair on 127.0.0.1 with a worker killed mid-run.

Skipped when Dask distributed is not installed (``make test`` installs the extra).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from sqp_robust.analysis.montecarlo import monte_carlo  # noqa: E402
from sqp_robust.common.parallel import DaskMap  # noqa: E402
from sqp_robust.problem.loading import load_problem
from sqp_robust.analysis.sweep import run_sweep, sweep_tasks  # noqa: E402
from test_parallel import CLI, _strip, slip  # noqa: E402,F401 (slip: a fixture)


@pytest.fixture(scope="module")
def local_client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                       dashboard_address=None)
    client = distributed.Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def test_local_cluster_gives_the_serial_report(slip, local_client):
    problem, result = slip
    kwargs = dict(samples=150, seed=6, progress=False, max_traces=4, chunk_size=25,
                  self_check=False)
    serial = _strip(monte_carlo(problem, result, **kwargs))
    mapper = DaskMap(local_client)
    assert mapper.n_workers == 2
    on_dask = _strip(monte_carlo(problem, result, workers=mapper, **kwargs))
    assert on_dask == serial and serial["failed"] > 0
    mapper.close()                              # a given client is not closed
    assert local_client.status == "running"


def test_sweep_points_run_on_the_local_cluster(local_client):
    data = load_problem("slip_hopper").first_order().to_json()   # the paper's tube
    tasks = sweep_tasks(data, (0.0, 1.0), [], samples=30, seed=1)
    serial = run_sweep(tasks, 1)
    on_dask = run_sweep(tasks, DaskMap(local_client))

    def results(rows):
        return [{f: {k: v for k, v in row[f].items() if not k.endswith("time_s")}
                 for f in ("nominal", "robust")} for row in rows]

    assert results(on_dask) == results(serial)
    # Δp = 0: the tube radii vanish, so the robust plan is the nominal one
    assert serial[0]["robust"]["cost"] == pytest.approx(serial[0]["nominal"]["cost"], rel=1e-6)
    assert serial[1]["robust"]["cost"] > serial[1]["nominal"]["cost"] + 1.0


# ---------------------------------------------------------------------------------------
# a real scheduler and workers, started as the docs tell a user to

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_command() -> list[str]:
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dask"]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)


@contextmanager
def dask_cluster(tmp_path: Path, workers: int = 2):
    """``dask scheduler`` + ``dask worker --nworkers N`` on 127.0.0.1, always torn down."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(stdout=open(tmp_path / "dask.log", "ab"), stderr=subprocess.STDOUT,
                  start_new_session=True, cwd=tmp_path)
    procs = [subprocess.Popen(_dask_command() + ["scheduler", "--host", "127.0.0.1", "--port",
                                                 str(port), "--no-dashboard"], **common)]
    try:
        procs.append(subprocess.Popen(_dask_command() + [
            "worker", address, "--nworkers", str(workers), "--nthreads", "1", "--host",
            "127.0.0.1", "--no-dashboard", "--memory-limit", "0", "--death-timeout", "60"],
            **common))
        client = distributed.Client(address, timeout=60, set_as_default=False)
        try:
            client.wait_for_workers(workers, timeout=120)
            yield address, client
        finally:
            client.close()
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_real_scheduler_and_workers_survive_a_killed_worker(slip, tmp_path):
    problem, result = slip
    path = tmp_path / "r.json"
    path.write_text(json.dumps(result))
    out = tmp_path / "mc.json"
    samples, chunk = 3000, 150
    with dask_cluster(tmp_path) as (address, client):
        run = subprocess.Popen(CLI + ["montecarlo", str(path), "--samples", str(samples),
                                      "--chunk-size", str(chunk), "--scheduler", address,
                                      "--no-self-check",
                                      "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            killed = _kill_a_busy_worker(client, run, deadline=time.monotonic() + 120)
            stdout, stderr = run.communicate(timeout=600)
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
    assert run.returncode == 0, stderr
    assert killed, "no worker was busy while the run was going"
    assert f"{samples // chunk} chunks of {chunk} on the Dask cluster" in stderr
    serial = monte_carlo(problem, result, samples=samples, seed=0, progress=False,
                         chunk_size=samples, self_check=False)
    assert _strip(json.loads(out.read_text())) == _strip(serial)


def _kill_a_busy_worker(client, run: subprocess.Popen, deadline: float) -> bool:
    """SIGKILL the process of a worker that is running one of the run's chunks."""
    while time.monotonic() < deadline and run.poll() is None:
        busy = [w for w, keys in client.processing().items()
                if any(str(k).startswith("sqp-robust-") for k in keys)]
        if busy:
            pids = client.run(os.getpid, workers=busy[:1])
            os.kill(next(iter(pids.values())), signal.SIGKILL)
            return True
        time.sleep(0.1)
    return False


def test_cli_scheduler_errors_are_one_line(tmp_path, slip):
    path = tmp_path / "r.json"
    path.write_text(json.dumps(slip[1]))
    bad = subprocess.run(CLI + ["montecarlo", str(path), "--scheduler",
                                f"tcp://127.0.0.1:{_free_port()}"],
                         capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, SQP_ROBUST_SCHEDULER_TIMEOUT="2"))
    assert bad.returncode == 2, bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler: cannot connect to tcp://127.0.0.1:" in lines[0]


def test_a_closed_comm_is_a_lost_cluster_even_before_the_client_notices(local_client):
    """A scheduler killed mid-sweep may surface as CommClosedError while the client still
    reports "running": that is the cluster gone (exit 2, "lost the Dask scheduler"), not a
    task's exception (the race once gave exit 3)."""
    mapper = DaskMap(local_client)
    assert local_client.status == "running"
    assert mapper.lost(distributed.comm.CommClosedError("in <TCP (closed) ConnectionPool>"))
    assert not mapper.lost(OSError("a task's own OSError"))      # the cluster is running
    assert not mapper.lost(ValueError("a task's exception"))
    mapper.close()
