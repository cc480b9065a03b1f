"""The worst-case search (`sqp-robust verify`) on the reference plans: verdict, worst margin
per constraint, replays, time — against uniform sampling.

    python -m benchmarks.studies.verify [NAME=RESULT.json …] [--budget 2000] [--workers 1]
        [--samples 625] [--out FILE.json]

Without arguments it solves the plans of docs/verify.md first: the first-order quadruped
(`"tube": "ellipsoid"`), `variants/quad_N6.json`, the contact-robust quadruped and SLIP
(the built-ins' default tube) and the first-order SLIP.  For each plan: `verify` (wall and
CPU time, replays, the position of the first failing replay, the worst margin per checked
constraint, the search evidence, the confirmations), and a Monte Carlo of ``--samples``
uniform ellipsoid samples (seed 0; 1000 for the SLIP) whose failure count k gives the
expected number of uniform samples before the first failure, n/k.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from sqp_robust.common.io import dumps_json, write_text_atomic
import sqp_robust as sr
from sqp_robust.common.threads import blas_thread_limit
from sqp_robust.problem.schema import problem_from_dict

ROOT = Path(__file__).resolve().parents[2]


def default_plans() -> dict:
    """The reference plans, solved now (JSON dicts by name)."""
    quad = sr.load_problem("planar_quadruped")
    slip = sr.load_problem("slip_hopper")
    n6 = sr.load_problem(ROOT / "tests" / "data" / "variants" / "quad_N6.json")
    problems = {"quadruped first order": quad.first_order(), "quad_N6 first order": n6,
                "quadruped contact-robust": quad, "slip contact-robust": slip,
                "slip first order": slip.first_order()}
    plans = {}
    for name, problem in problems.items():
        start = time.perf_counter()
        plans[name] = sr.solve(problem).to_json()
        print(f"solved {name}: cost {plans[name]['cost']:.6g} in "
              f"{time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    return plans


def measure(name: str, data: dict, budget: int, workers: int, samples: int) -> dict:
    problem = problem_from_dict(data["problem_definition"])
    wall, cpu = time.perf_counter(), time.process_time()
    report = sr.verify(None, data, budget=budget, workers=workers)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    n = samples if problem.model == "planar_quadruped" else 1000
    mc = sr.monte_carlo(problem, data, samples=n, seed=0, progress=False, self_check=False)
    js = report.to_json()
    return {"plan": name, "cost": data["cost"], "verdict": report.verdict,
            "worst_margin": js["worst_margin"], "worst_constraint": js["worst_constraint"],
            "theta_worst": js["theta_worst"], "s_norm": js["s_norm"],
            "replays": report.replays, "replays_to_failure": report.replays_to_failure,
            "uniform_samples": n, "uniform_failures": mc.failed,
            "uniform_per_failure": (n / mc.failed) if mc.failed else None,
            "wall_s": wall, "cpu_s": cpu, "constraints": js["constraints"],
            "search": {k: js["search"][k] for k in ("starts", "converged", "merged",
                                                   "distinct_end_points", "ended_at_best")},
            "confirmation": js["confirmation"]}


def row_text(r: dict) -> str:
    w = r["worst_constraint"]
    first = r["replays_to_failure"] if r["replays_to_failure"] is not None else "—"
    per = f"{r['uniform_per_failure']:.0f}" if r["uniform_per_failure"] else "—"
    check = r["confirmation"].get("fixed_step") or r["confirmation"]["tighter"]
    return (f"| {r['plan']} | {r['verdict']} | {r['worst_margin']:.4g} ({w['mode']}."
            f"{w['constraint']}) | {', '.join(f'{v:.3f}' for v in r['s_norm'])} | "
            f"{r['replays']} | {first} | {r['uniform_failures']}/{r['uniform_samples']} "
            f"({per}) | {check['failure'] or 'holds'}, {check['margin']:.4g} | "
            f"{r['wall_s']:.1f} / {r['cpu_s']:.1f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", nargs="*", metavar="NAME=RESULT.json")
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    with blas_thread_limit():
        plans = {item.split("=", 1)[0]: json.load(open(item.split("=", 1)[1]))
                 for item in args.results} or default_plans()
        rows = []
        for name, data in plans.items():
            rows.append(measure(name, data, args.budget, args.workers, args.samples))
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "constraints"}),
                  file=sys.stderr, flush=True)
    print("| plan | verdict | worst margin | ‖s‖ | replays | first failing replay | uniform "
          "failures (samples per failure) | fixed-step replay at θ_worst | wall / CPU s |")
    print("|---|---|---|---|---:|---:|---|---|---|")
    for r in rows:
        print(row_text(r))
    for r in rows:
        print(f"\n{r['plan']}: worst margin per constraint")
        for c in r["constraints"]:
            margin = "n/a" if c["margin"] is None else f"{c['margin']:.4g}"
            print(f"  {c['mode']}.{c['constraint']}: {margin} (t = {c['time']}, "
                  f"{'FAILS' if c['failed'] else 'holds'})")
    if args.out:
        write_text_atomic(args.out, dumps_json(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
