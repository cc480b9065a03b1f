"""The robust quadruped solve alone and beside a CPU-bound process (issue 15, threads)::

    python -m benchmarks.performance.under_load [--problem planar_quadruped] [--formulation robust]

For BLAS limited to one thread (the default, :mod:`sqp_robust.common.threads`) and unlimited
(``SQP_ROBUST_BLAS_THREADS=0``): solver wall time alone, and with one busy-looping Python
process beside it.  Prints a table and the process CPU time, which load does not inflate.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import sqp_robust as sr
from sqp_robust import kernels
from sqp_robust.common.threads import ENV_VAR

BUSY = "while True:\n    pass\n"


def timed_solve(problem, formulation: str) -> tuple[float, float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    result = sr.solve(problem, formulation)
    return time.perf_counter() - wall, time.process_time() - cpu, result.cost


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problem", default="planar_quadruped")
    parser.add_argument("--formulation", default="robust")
    args = parser.parse_args(argv)
    problem = sr.load_problem(args.problem)
    print(f"kernels: {'numba' if kernels.available() else 'numpy'}; warm-up solve", flush=True)
    sr.solve(problem, args.formulation)
    rows = []
    for limit in ("1", "0"):
        os.environ[ENV_VAR] = limit
        for load in (False, True):
            busy = subprocess.Popen([sys.executable, "-c", BUSY]) if load else None
            try:
                wall, cpu, cost = timed_solve(problem, args.formulation)
            finally:
                if busy is not None:
                    busy.kill()
                    busy.wait()
            rows.append((limit, load, wall, cpu, cost))
    print(f"\n{args.problem} {args.formulation}, {os.cpu_count()} CPUs\n")
    print("| BLAS threads | beside a busy process | wall [s] | CPU [s] | cost |")
    print("|---|---|---:|---:|---:|")
    for limit, load, wall, cpu, cost in rows:
        print(f"| {'1 (default)' if limit == '1' else 'unlimited'} | {'yes' if load else 'no'} | "
              f"{wall:.3f} | {cpu:.3f} | {cost:.10g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
