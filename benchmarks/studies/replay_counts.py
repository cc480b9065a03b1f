"""Failure counts of saved plans under three replays, and their throughput.

    python -m benchmarks.studies.replay_counts NAME=RESULT.json [NAME=RESULT.json …]
        [--samples 625] [--seeds 0,1,2] [--fine-step 1e-4] [--no-fine] [--out FILE.json]

For every plan and seed (the same ellipsoid samples as `sqp-robust montecarlo`):

* **accurate** — the default Monte Carlo replay (DOPRI5, rtol 1e-8, atol 1e-9, constraints
  monitored between steps);
* **plan** — `--integrator plan`, RK4 on the plan's own sub-step grid (what the plan sees);
* **fine** — an independent fixed-step check: the plan-grid replay of the same input schedule
  refined to RK4 steps h ≤ ``--fine-step`` (``ReplayPlan.refined``), crossings located on
  every step.

Prints a Markdown table (counts with their per-label split, samples per second of wall
time; the JSON also has samples per CPU second, which a busy machine distorts less).  README/docs counts are produced by this script.
"""

import argparse
import json
import sys
import time

import numpy as np

from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.analysis.chunks import failure_labels
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters


def counts_of(rep) -> dict:
    return {label: int(np.sum(rep.failure == label)) for label in failure_labels(rep.plan)}


def run_one(model, plan, P, X0, options) -> dict:
    start, cpu = time.perf_counter(), time.process_time()
    rep = replay(model, plan, P, record=False, x0_samples=X0, options=options)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    return {"failed": int(rep.failed.sum()), "failures": counts_of(rep), "time_s": elapsed,
            "samples_per_s": len(P) / elapsed, "cpu_s": cpu, "samples_per_cpu_s": len(P) / cpu}


def split_text(entry: dict) -> str:
    parts = [f"{k} {v}" for k, v in entry["failures"].items() if v]
    return f"{entry['failed']}" + (f" ({', '.join(parts)})" if parts else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", nargs="+", metavar="NAME=RESULT.json")
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--fine-step", type=float, default=1e-4)
    parser.add_argument("--no-fine", action="store_true")
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = []
    for item in args.results:
        name, path = item.split("=", 1)
        data = json.load(open(path))
        problem = problem_from_dict(data["problem_definition"])
        model = problem.compiled_model()
        plan = ReplayPlan.from_result(data, problem)
        fine_plan = None if args.no_fine or plan.closed_loop else plan.refined(args.fine_step)
        for seed in seeds:
            P = sample_parameters(problem.p_nominal, problem.delta_max, args.samples,
                                  "ellipsoid", seed)
            X0 = sample_initial_states(problem.x0, problem.x0_delta, args.samples, "ellipsoid",
                                       seed)
            row = {"plan": name, "cost": data.get("cost"), "seed": seed,
                   "samples": args.samples,
                   "accurate": run_one(model, plan, P, X0, IntegratorOptions()),
                   "plan_grid": run_one(model, plan, P, X0, IntegratorOptions("plan"))}
            if fine_plan is not None:
                row["fine"] = run_one(model, fine_plan, P, X0, IntegratorOptions("plan"))
                row["fine"]["h_max"] = max(fine_plan.dts)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    print("| plan | seed | samples | accurate | plan grid | fine (h ≤ %g) | accurate /s | "
          "plan /s |" % args.fine_step)
    print("|---|---:|---:|---|---|---|---:|---:|")
    for r in rows:
        fine = split_text(r["fine"]) if "fine" in r else "—"
        print(f"| {r['plan']} | {r['seed']} | {r['samples']} | {split_text(r['accurate'])} | "
              f"{split_text(r['plan_grid'])} | {fine} | {r['accurate']['samples_per_s']:.0f} | "
              f"{r['plan_grid']['samples_per_s']:.0f} |")
    if args.out:
        write_text_atomic(args.out, dumps_json(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
