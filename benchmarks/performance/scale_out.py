"""Scale-out benchmark (issue 16): the same Monte Carlo on 1 process, 2 worker processes and a
Dask cluster of 2 workers; identical JSON (minus ``time_s``), wall times, speed-up, the Dask
path's per-sample overhead, and a worker killed mid-run.

    python -m benchmarks.performance.scale_out RESULT.json --samples 100000 [--kill] [--out FILE]

The machine's load average is recorded with every timing (the 2 cores may be shared).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sqp_robust.common.io import dumps_json, read_json, write_text_atomic
from sqp_robust.analysis.montecarlo import monte_carlo
from sqp_robust.common.parallel import DaskMap

CLI = [sys.executable, "-m", "sqp_robust"]


def _strip(report) -> dict:
    data = report.to_json() if hasattr(report, "to_json") else report
    return json.loads(dumps_json({k: v for k, v in data.items() if k != "time_s"}))


def _timed(label: str, run) -> tuple[dict, dict]:
    load = os.getloadavg()[0]
    start = time.perf_counter()
    report = run()
    wall = time.perf_counter() - start
    print(f"{label:28s} wall {wall:8.2f} s  failed {report['failed']:7d}  "
          f"load {load:.1f}", flush=True)
    return report, {"wall_s": wall, "replay_s": report["time_s"], "load_before": load,
                    "load_after": os.getloadavg()[0]}


def _dask_cluster(workers: int):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    return cluster, Client(cluster, set_as_default=False)


def _kill_run(result_path: str, samples: int, reference: dict, chunk: int) -> dict:
    """`montecarlo --workers 2` in a subprocess; SIGKILL one worker process mid-run."""
    import psutil

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mc.json"
        run = subprocess.Popen(CLI + ["montecarlo", result_path, "--samples", str(samples),
                                      "--workers", "2", "--chunk-size", str(chunk),
                                      "--out", str(out), "--quiet"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline and run.poll() is None:
            victim = next((c for c in psutil.Process(run.pid).children(recursive=True)
                           if _busy(c)), None)
        time.sleep(2.0)
        killed = victim is not None and run.poll() is None
        if killed:
            os.kill(victim.pid, signal.SIGKILL)
        _, stderr = run.communicate(timeout=3600)
        same = run.returncode == 0 and _strip(json.loads(out.read_text())) == reference
    print(f"killed worker pid {victim.pid if victim else None} mid-run: exit {run.returncode}, "
          f"same report {same}", flush=True)
    return {"killed": killed, "exit": run.returncode, "same_report": same,
            "stderr_tail": stderr.strip().splitlines()[-2:]}


def _busy(proc) -> bool:
    import psutil

    try:
        return proc.cpu_percent(interval=0.2) > 20
    except psutil.Error:
        return False


def timed_chunk(task):
    """run_chunk with the CPU seconds it took in its worker (and that worker's pid)."""
    from sqp_robust.analysis.chunks import run_chunk

    start = time.process_time()
    summary = run_chunk(task)
    return os.getpid(), time.process_time() - start, summary.failed


def cpu_accounting(result: dict, samples: int, chunk: int) -> dict:
    """CPU seconds instead of wall time (the wall clock is at the mercy of the machine's other
    load): per-worker chunk CPU, the coordinator's CPU, and from them the speed-up the run
    would have on two idle cores, ΣCPU(serial) / (max worker CPU + coordinator CPU), and the
    CPU each backend adds per sample."""
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.analysis.model_ref import ModelRef
    from sqp_robust.analysis.chunks import chunk_tasks
    from sqp_robust.analysis.coverage import plan_constraints
    from sqp_robust.results.solve_result import as_solve_result
    from sqp_robust.common.parallel import ProcessMap
    from sqp_robust.analysis.sampling import sample_parameters

    problem = _problem(result)
    plan = ReplayPlan.from_result(result, problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", 0)
    tasks = chunk_tasks(ModelRef.of(problem.compiled_model()), plan, P, None,
                        IntegratorOptions(), 0, plan_constraints(as_solve_result(result, problem)), chunk)
    out = {}

    def account(name, mapper):
        coord = time.process_time()
        per_worker: dict = {}
        failed = 0
        for pid, cpu, k in mapper(timed_chunk, tasks):
            per_worker[pid] = per_worker.get(pid, 0.0) + cpu
            failed += k
        coord = time.process_time() - coord
        out[name] = {"worker_cpu_s": sorted(per_worker.values()), "coordinator_cpu_s": coord,
                     "failed": failed}

    account("serial", map)
    serial_cpu = sum(out["serial"]["worker_cpu_s"])   # includes the coordinator's own work
    with ProcessMap(2) as mapper:
        account("workers_2", mapper)
    cluster, client = _dask_cluster(2)
    try:
        account("dask_2", DaskMap(client))
    finally:
        client.close()
        cluster.close()
    for name in ("workers_2", "dask_2"):
        r = out[name]
        r["idle_speedup"] = serial_cpu / (max(r["worker_cpu_s"]) + r["coordinator_cpu_s"])
        r["added_cpu_per_sample_s"] = (sum(r["worker_cpu_s"]) + r["coordinator_cpu_s"]
                                       - serial_cpu) / samples
        print(f"{name}: worker CPU {[round(c, 2) for c in r['worker_cpu_s']]} s, coordinator "
              f"{r['coordinator_cpu_s']:.2f} s; speed-up on idle cores "
              f"{r['idle_speedup']:.2f}x; added CPU {1e6 * r['added_cpu_per_sample_s']:.1f} "
              f"µs/sample (serial CPU {serial_cpu:.2f} s)", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("result")
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--chunk-size", type=int)
    parser.add_argument("--kill", action="store_true", help="also kill a worker mid-run")
    parser.add_argument("--out", help="write the measurements here (JSON)")
    parser.add_argument("--cpu-only", action="store_true",
                        help="only the CPU accounting (speed-up on idle cores, overheads)")
    args = parser.parse_args()
    result = read_json(args.result, "result", 2 ** 30)
    if args.cpu_only:
        out = cpu_accounting(result, args.samples, args.chunk_size or 2048)
        if args.out:
            write_text_atomic(args.out, dumps_json(out))
        return
    kw = dict(samples=args.samples, seed=0, progress=False, chunk_size=args.chunk_size)
    print(f"{result['problem']}: {args.samples} samples, {os.cpu_count()} cores", flush=True)
    serial, t1 = _timed("workers 1 (this process)", lambda: monte_carlo(_problem(result),
                                                                          result, **kw))
    reference = _strip(serial)
    pooled, t2 = _timed("workers 2 (processes)", lambda: monte_carlo(_problem(result), result,
                                                                       workers=2, **kw))
    runs = {}
    for n in (1, 2):
        cluster, client = _dask_cluster(n)
        try:
            runs[n] = _timed(f"Dask LocalCluster, {n} worker{'s' * (n > 1)}",
                             lambda: monte_carlo(_problem(result), result,
                                                 workers=DaskMap(client), **kw))
        finally:
            client.close()
            cluster.close()
    (dask1, td1), (dask, td) = runs[1], runs[2]
    same = {"workers_2": _strip(pooled) == reference, "dask_1": _strip(dask1) == reference,
            "dask_2": _strip(dask) == reference}
    out = {"problem": result["problem"], "samples": args.samples, "failed": serial["failed"],
           "failures": serial["failures"], "coverage": serial["coverage"],
           "identical_to_serial": same, "serial": t1, "workers_2": t2, "dask_1": td1, "dask_2": td,
           "speedup_workers_2": t1["wall_s"] / t2["wall_s"],
           "speedup_dask_2": t1["wall_s"] / td["wall_s"],
           # one Dask worker against this process: what the Dask path adds per sample
           "dask_overhead_per_sample_s": (td1["wall_s"] - t1["wall_s"]) / args.samples}
    print(f"identical JSON (minus time_s): {same}; speed-up 2 processes "
          f"{out['speedup_workers_2']:.2f}x, Dask {out['speedup_dask_2']:.2f}x; Dask path "
          f"overhead (1 Dask worker − this process) "
          f"{1e6 * out['dask_overhead_per_sample_s']:.1f} µs/sample", flush=True)
    if args.kill:
        out["killed_worker"] = _kill_run(args.result, args.samples, reference,
                                         args.chunk_size or 2000)
    if args.out:
        write_text_atomic(args.out, dumps_json(out))


def _problem(result: dict):
    from sqp_robust.problem.schema import problem_from_dict

    return problem_from_dict(result["problem_definition"])


if __name__ == "__main__":
    main()
