"""What the contact-robust tube costs against the paper's first-order tube (issue 27).

    python benchmarks/robust_cost.py [PROBLEM …] [--model-file FILE.py] [--repeats 2]
        [--json OUT.json]

PROBLEM is a built-in name or a problem JSON path (default: slip_hopper planar_quadruped);
``FILE.json::MODEL.py`` (or ``--model-file``) solves a user model's problem.
For each, the *contact-robust* plan (the problem's own tube when it has the contact-robust
options, else ``TubeOptions.contact_robust()``: between points 3, event windows 4, second
order — the default of a problem file without ``tube``) and the *first-order* plan
(``Problem.first_order()``, the paper's tube) are
solved by ``sr.solve(problem, "robust")`` from the problem's own guess: once each to warm the
kernels up (JIT, caches), then ``--repeats`` times alternating first-order, contact-robust.
Times are CPU seconds (``time.process_time``: the machine is shared), best of the repeats.
Prints one line per plan and the ratio; ``--json`` writes every measurement.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import sqp_robust as sr
from sqp_robust.common.threads import blas_thread_limit
from sqp_robust.problem import TubeOptions



def contact_robust(problem):
    """The problem with the contact-robust tube (its own options when it has them)."""
    if not problem.tube_options.is_first_order:
        return problem
    return dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())


def load(source, model_file=None):
    if "::" in source:
        source, model_file = source.split("::", 1)
    model = None
    if model_file:
        from sqp_robust.compiled.usermodel import load_model_file

        model = load_model_file(model_file)
    return sr.load_problem(source, model=model) if model is not None else sr.load_problem(source)


def timed_solve(problem):
    cpu = time.process_time()
    result = sr.solve(problem, "robust")
    return time.process_time() - cpu, result


def measure(problem, repeats: int, warm: int = 1) -> dict:
    plans = {"first_order": problem.first_order(), "contact_robust": contact_robust(problem)}
    for plan in plans.values():
        for _ in range(warm):
            timed_solve(plan)                               # warm: JIT and caches
    runs = {k: [] for k in plans}
    for _ in range(repeats):
        for label, plan in plans.items():
            cpu, res = timed_solve(plan)
            runs[label].append({"cpu_s": cpu, "iterations": res.iterations, "cost": res.cost,
                                "status": res.status})
    out = {}
    for label, rs in runs.items():
        best = min(rs, key=lambda r: r["cpu_s"])
        out[label] = dict(best, runs=rs)
    out["ratio"] = out["contact_robust"]["cpu_s"] / max(out["first_order"]["cpu_s"], 1e-12)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("problems", nargs="*", default=["slip_hopper", "planar_quadruped"])
    parser.add_argument("--model-file")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json")
    parser.add_argument("--warm", type=int, default=1, help="warm-up solves per plan")
    args = parser.parse_args(argv)
    report = {}
    with blas_thread_limit():
        for source in args.problems:
            problem = load(source, args.model_file)
            m = measure(problem, args.repeats, args.warm)
            report[source] = m
            for label in ("first_order", "contact_robust"):
                r = m[label]
                print(f"{problem.name:20s} {label:15s} {r['status']:14s} {r['iterations']:4d} it "
                      f"cost {r['cost']:.6g}  {r['cpu_s']:8.3f} CPU-s (best of "
                      f"{len(r['runs'])})", flush=True)
            print(f"{problem.name:20s} ratio contact-robust / first-order: {m['ratio']:.2f}×",
                  flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
