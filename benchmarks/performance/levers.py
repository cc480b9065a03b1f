"""Each lever of issue 27 switched off alone, on the same problems, in one process.

    python -m benchmarks.performance.levers [PROBLEM …] [--repeats 2]

For each problem (default: slip_hopper planar_quadruped; ``FILE.json::MODEL.py`` for a user
model) the contact-robust solve (``SQPSolver(problem, "robust").solve()``, warm, CPU time,
best of ``--repeats``, the variants alternating) with

* ``all`` — the defaults;
* ``no screening`` — exact derivatives at every check point (``solver.screening.active``);
* ``Gauss-Newton`` — no secant correction (``solver.hessian: "gauss_newton"``);
* ``fixed-step stencil`` — the back-off's stencil replayed by fixed-step RK4 on the fine grid
  (the replay it used before) instead of the accurate compiled one.

The back-off inside the iteration against separate re-solve rounds needs the code before the
change (``robust_cost.py`` run there); the first-order solve is the reference of each row.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time


from benchmarks.harness import load
from benchmarks.studies.robust_cost import contact_robust

from sqp_robust.common.threads import blas_thread_limit  # noqa: E402
from sqp_robust.replays.options import IntegratorOptions  # noqa: E402
from sqp_robust.solver import backoff  # noqa: E402
from sqp_robust.solver.sqp import SQPSolver  # noqa: E402


def run(problem, variant: str):
    original = backoff.second_order_bounds
    if variant == "fixed-step stencil":
        backoff.second_order_bounds = functools.partial(original,
                                                        integrator=IntegratorOptions("plan"))
    try:
        if variant == "Gauss-Newton":
            problem = problem.with_solver(hessian="gauss_newton")
        solver = SQPSolver(problem, "robust")
        if variant == "no screening":
            solver.screening.active = False
        cpu = time.process_time()
        result = solver.solve()
        return time.process_time() - cpu, result
    finally:
        backoff.second_order_bounds = original


VARIANTS = ("all", "no screening", "Gauss-Newton", "fixed-step stencil", "first-order")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("problems", nargs="*", default=["slip_hopper", "planar_quadruped"])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    print("| problem | variant | status | iterations | cost | CPU [s] |")
    print("|---|---|---|---:|---:|---:|")
    with blas_thread_limit():
        for source in args.problems:
            base = load(source)
            problems = {v: contact_robust(base) for v in VARIANTS}
            problems["first-order"] = base.first_order()
            best = {v: None for v in VARIANTS}
            for v in VARIANTS:                      # warm
                run(problems[v], "all" if v == "first-order" else v)
            for _ in range(args.repeats):
                for v in VARIANTS:
                    cpu, res = run(problems[v], "all" if v == "first-order" else v)
                    if best[v] is None or cpu < best[v][0]:
                        best[v] = (cpu, res)
            for v in VARIANTS:
                cpu, res = best[v]
                print(f"| {base.name} | {v} | {res.status} | {res.iterations} | {res.cost:.6f} | "
                      f"{cpu:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
