"""CPU-time ratio of our solve against the Ipopt formulation's solve call, alternating in one
process (a loaded machine inflates wall times; process CPU time much less)::

    python -m benchmarks.comparisons.cpu_ratio [--problem slip_hopper] [--repeats 5]

Both solvers are single-threaded here (BLAS limited to one thread in our solves; CasADi's
Ipopt with MUMPS runs on one thread), so CPU time is a fair measure of the work.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time


from benchmarks.comparisons import compare_ipopt as bench
from sqp_robust.solver.api import solve  # noqa: E402
from benchmarks.performance import jit
from sqp_robust import kernels
from sqp_robust.problem.layout import initial_guess
from sqp_robust.problem.loading import load_problem


def cpu(fn):
    start = time.process_time()
    out = fn()
    return time.process_time() - start, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problem", default="slip_hopper")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    problem = load_problem(args.problem)
    model = importlib.import_module(f"sqp_robust.models.{problem.model}").build_model()
    cmodel = bench.CasadiModel(model)
    structure = bench.DEFAULT_STRUCTURE.get(args.problem, "leaf")
    nlps = {f: bench.PaperNLP(problem, cmodel, robust=(f == "robust"), structure=structure)
            for f in ("nominal", "robust")}
    nlps["nominal"].solver(warm=False)
    nlps["robust"].solver(warm=True)
    jit.jit_seconds([args.problem])           # JIT outside the timings
    w0 = nlps["nominal"].pack(initial_guess(problem))
    times = {(who, f): [] for who in ("ours", "ipopt") for f in ("nominal", "robust")}
    for _ in range(args.repeats):
        t, _ = cpu(lambda: solve(problem, "nominal"))
        times["ours", "nominal"].append(t)
        t, base = cpu(lambda: nlps["nominal"].solve(w0))
        times["ipopt", "nominal"].append(t)
        t, _ = cpu(lambda: solve(problem, "robust"))
        times["ours", "robust"].append(t)
        t, _ = cpu(lambda: nlps["robust"].solve(base.w, base.lam_g, base.lam_x))
        times["ipopt", "robust"].append(t)
    print(f"{args.problem}: median CPU seconds over {args.repeats} alternating repeats "
          f"(kernels: {'numba' if kernels.available() else 'numpy'})\n")
    print("| plan | ours [s] | Ipopt [s] | Ipopt / ours |")
    print("|---|---:|---:|---:|")
    for f in ("nominal", "robust"):
        ours, ip = (statistics.median(times[w, f]) for w in ("ours", "ipopt"))
        print(f"| {f} | {ours:.4f} | {ip:.4f} | {ip / ours:.1f}× |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
