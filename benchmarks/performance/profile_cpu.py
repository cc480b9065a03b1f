"""Per-iteration profile of our SQP in CPU milliseconds (robust to machine load)::

    python -m benchmarks.performance.profile_cpu > benchmarks/results/profile_cpu.md

The solver's per-phase timings (``SolveResult.history``) use ``time.perf_counter``; for this
measurement only, it is replaced by ``time.process_time`` in this process, so every phase is
CPU time.  OSQP reports its own (wall) run time, so the QP column is the rest: total CPU minus
simulation, tubes, gains and line search.  Kernels as selected by ``SQP_ROBUST_KERNELS``.
"""

from __future__ import annotations

import sys
import time


from benchmarks.comparisons import compare_ipopt as bench
from sqp_robust import kernels
from sqp_robust.problem.loading import load_problem

time.perf_counter = time.process_time    # the solver's phase clocks → CPU time (see above)
PARTS = ("simulation", "tubes", "gains", "line_search")


def main() -> int:
    print(f"Per-iteration CPU profile, kernels: {'numba' if kernels.available() else 'numpy'}"
          "\n")
    print("| problem | plan | iter | simulation [ms] | tubes [ms] | QP [ms] | line search [ms] "
          "| total CPU [s] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name in ("slip_hopper", "planar_quadruped"):
        problem = load_problem(name)
        for formulation in ("nominal", "robust"):
            bench.profile_ours(problem, formulation)            # JIT and caches warm
            prof = bench.profile_ours(problem, formulation)
            it = max(prof["iterations"], 1)
            per = {k: 1e3 * prof["total_s"][k] / it for k in PARTS}
            qp = 1e3 * prof["solve_time_s"] / it - sum(per.values())
            print(f"| {name} | {formulation} | {prof['iterations']} | {per['simulation']:.1f} | "
                  f"{per['tubes']:.1f} | {qp:.1f} | {per['line_search']:.1f} | "
                  f"{prof['solve_time_s']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
