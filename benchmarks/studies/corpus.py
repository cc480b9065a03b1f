"""Robust solves on models nobody tuned (issue 33): the corpus of user models.

    python -m benchmarks.studies.corpus [--quick] [--samples 1000] [--verify-budget 300]
        [--models NAME,…] [--out benchmarks/results/corpus.json]

Every model is a model file and a problem file in ``examples/``, solved from the problem's
own initial guess the way a user would (``sr.solve``, default strategy ``auto``):

* the **nominal** plan (formulation ``nominal``);
* the **first-order** plan (``Problem.first_order()``: the paper's tube);
* the **contact-robust** plan (the problem's own tube when it has the contact-robust
  options, else ``TubeOptions.contact_robust()`` — the default of a problem file without
  ``tube``).

For each: status, iterations, CPU seconds (``time.process_time``: the machine is shared) and
wall seconds of the solve, cost; Monte Carlo failures of every plan (``--samples`` ellipsoid
samples, seed 0, the accurate replay); and the ``verify`` verdict of the two robust plans
(``--verify-budget`` accurate replays).  The targets of issue 33 (contact-robust ``solved`` in
≤ 30 iterations, median ≤ 12, ≤ 5× the first-order solve's time, cost ≤ 1.5× the first-order
plan's where both replay 0 failures, 0 failures) are checked and printed per model; they are
not asserted.  ``--quick``: 200 samples, a verify budget of 60 (development).  A warm-up
solve per model (untimed) keeps code generation and JIT compilation out of the times.
``accounted_s``: the seconds the iteration records account for
(``IterationRecord.accounted_s``: linearisation, direction with every QP solve, line search
with its recovery, back-off, the rest), against the solve's wall time (``solver_s``: the
result's ``solve_time_s``); ``backoff_s`` the back-off's share; ``qp_statuses`` how many QP
solves (penalty retries, re-solves, corrections and recovery included) ended with each
``backend:status``.

``--without LEVER,…`` switches levers of issue 33 off, to measure each alone:
``transversality`` (the robust transversality rows, tubes/transversality.py, and the
grazing report), ``stagnation`` (a stage with a fallback ends when it crawls),
``ladder`` (the adaptive continuation scale: s = 1 after every solved stage, as before),
``tube_check`` (the solved plan checked on the set's boundary samples, solver/tube_check.py),
``warm_start_stop`` (an intermediate stage ends at its first
stationary window, solver/termination.py ``settled_for_warm_start``),
``warm_start_near`` (… or where its cost settled at a violation ≤ 5e-4, termination.py
``settled_near_feasible``),
``replay_reuse`` (the tube check reads the converged β check's replay, solver/backoff.py
``StencilReplays``: without it, it replays the plan again),
and ``--exact-stationary on|off`` sets ``solver.exact_stationary`` of every plan (a
stationary run of exact DAQP steps ends at once, where the tail's estimated rest is within
10 × tolerance, instead of first tightening the QP tolerance; the older spelling
``--with exact_stationary`` still means ``on``, with a warning).  ``--globalisation merit`` solves every plan with the ℓ1-merit line search alone
(``solver.globalisation``; default: each problem's own, ``auto`` unless it says; also
``filter``, ``trust_region``).  ``--plans first_order,contact_robust`` solves only those
plans; ``--samples 0`` skips the Monte Carlo replays (lever-alone measurements).
``full_steps``: the fraction of iterations whose line search took α = 1, ``corrections``
how many took the second-order correction.
(A watchdog — a non-monotone acceptance after a failed line search — was measured and not
kept: docs/notes/2026-12-24-convergence.md.)
"""

from __future__ import annotations

import argparse
from collections import Counter
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import sqp_robust as sr
from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem import TubeOptions
from sqp_robust.problem.description import GLOBALISATIONS

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
# (label, problem file, model file): the examples of issues 24–27 and the models of issue 33
CORPUS = (
    ("pogo_cart", "pogo_cart.json", "pogo_cart.py"),
    ("monopod", "monopod.json", "monopod.py"),
    ("running_slip", "running_slip.json", "running_slip.py"),
    ("two_mass_hopper", "two_mass_hopper.json", "two_mass_hopper.py"),
    ("solo12_landing", "urdf_robot_landing.json", "urdf_robot.py"),
    ("spring_leg_hopper", "spring_leg_hopper.json", "spring_leg_hopper.py"),
    ("spring_leg_hopper_wide", "spring_leg_hopper_wide.json", "spring_leg_hopper.py"),
    ("double_bounce", "double_bounce.json", "double_bounce.py"),
    ("massive_foot_pogo", "massive_foot_pogo.json", "massive_foot_pogo.py"),
    ("urdf_hopper", "urdf_hopper.json", "urdf_hopper.py"),
    # lever 4: the leg force ramps from 0 at touchdown by construction
    ("clutched_leg_hopper", "clutched_leg_hopper.json", "clutched_leg_hopper.py"),
    # written for the default globalisation's test (conv33), solved as written: two legs
    ("biped_step", "biped_step.json", "biped_step.py"),
    # written by the maintainer from the docs, never tuned: a corner contact with rotation
    ("wheel_box_corner", "wheel_box_corner.json", "wheel_box_corner.py"),
    # written by the maintainer from the docs, never tuned: a point foot on an uncertain slope
    ("slope_lander", "slope_lander.json", "slope_lander.py"),
    # written from the docs, never tuned (user33): two heel strikes with an angular reset
    ("ankle_walker", "ankle_walker.json", "ankle_walker.py"),
    # (user33's examples/slope_hopper, flight -> stance -> flight with a normal-force
    # liftoff, is not listed: neither robust tube solves it as written, and with its split
    # friction cone and next clearance not robust every replay slips;
    # docs/notes/2026-12-25-corpus-new-models.md)
)
PLANS = ("nominal", "first_order", "contact_robust")
TARGET_ITERATIONS, TARGET_MEDIAN, TARGET_TIME, TARGET_COST = 30, 12, 5.0, 1.5


LEVERS = ("transversality", "stagnation", "ladder", "tube_check", "replay_reuse",
          "warm_start_stop", "warm_start_near")


def switch_off(levers) -> None:
    """Switch the named levers off in this process (module constants and the row registry)."""
    from sqp_robust.solver import globalisation, nlp, termination

    unknown = set(levers) - set(LEVERS)
    if unknown:
        raise SystemExit(f"--without: unknown lever(s) {', '.join(sorted(unknown))} "
                         f"(known: {', '.join(LEVERS)})")
    if "transversality" in levers:
        nlp.ROW_KINDS = tuple(k for k in nlp.ROW_KINDS if k.name != "transversality")
        globalisation.grazing_switches = lambda result: []
    if "stagnation" in levers:
        termination.STAGNATION_WINDOW = 10 ** 9
    if "ladder" in levers:
        globalisation.LADDER_FAST = 10 ** 9
    if "tube_check" in levers:
        from sqp_robust.solver import tube_check

        tube_check.applies = lambda solver, result: False
    if "warm_start_stop" in levers:
        termination.WARM_START_STOP = False
    if "warm_start_near" in levers:
        termination.WARM_START_NEAR = False
    if "replay_reuse" in levers:
        from sqp_robust.solver import backoff

        backoff.StencilReplays.get = lambda self, problem, z, eps: None


def accounted(result) -> float:
    """Seconds of the solve its iteration records account for."""
    return float(sum(h.accounted_s for h in result.history))


def contact_robust(problem):
    """The problem with the contact-robust tube (its own options when it has them)."""
    if not problem.tube_options.is_first_order:
        return problem
    return dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())


def plans_of(problem) -> dict:
    return {"nominal": problem, "first_order": problem.first_order(),
            "contact_robust": contact_robust(problem)}


def solve_plan(problem, label: str):
    formulation = "nominal" if label == "nominal" else "robust"
    cpu, wall = time.process_time(), time.perf_counter()
    result = sr.solve(problem, formulation)
    return result, time.process_time() - cpu, time.perf_counter() - wall


def replay_counts(problem, result, samples: int) -> dict:
    mc = sr.monte_carlo(problem, result, samples=samples, seed=0, progress=False,
                        self_check=False, max_traces=0).to_json()
    counts = {k: v for k, v in mc["failures"].items() if v}
    return {"samples": samples, "failed": mc["failed"], "labels": counts}


def verdict(problem, result, budget: int) -> dict:
    from sqp_robust.analysis.verify import verify

    if budget <= 0:
        return {}
    report = verify(problem, result, budget=budget).to_json()
    worst = report["worst_constraint"]
    return {"verdict": report["verdict"], "worst_margin": report["worst_margin"],
            "worst_constraint": f"{worst['mode']}.{worst['constraint']}",
            "replays": report["replays"]}


def measure_model(label: str, problem_file: Path, model_file: Path, samples: int,
                  budget: int, solver: dict | None = None, plans=PLANS) -> dict:
    """One model's row; ``solver``: SolverOptions fields set on every plan."""
    model = load_model_file(str(model_file))
    problem = sr.load_problem(str(problem_file), model=model)
    if solver:
        problem = problem.with_solver(**solver)
    out = {"model": label, "problem_file": str(problem_file.relative_to(ROOT)),
           "model_file": str(model_file.relative_to(ROOT))}
    sr.solve(problem, "nominal")                       # warm-up: kernels, caches
    for name, plan_problem in plans_of(problem).items():
        if name not in plans:
            continue
        result, cpu, wall = solve_plan(plan_problem, name)
        entry = {"status": result.status, "iterations": result.iterations, "cpu_s": cpu,
                 "wall_s": wall, "cost": result.cost, "formulation": result.formulation,
                 "max_violation": result.max_violation, "message": result.message,
                 "accounted_s": accounted(result), "solver_s": result.solve_time_s,
                 "backoff_s": float(sum(h.backoff_time_s for h in result.history)),
                 "qp_statuses": dict(Counter(s for h in result.history
                                             for s in h.qp_solves)),
                 "full_steps": (sum(h.alpha == 1.0 for h in result.history)
                                / max(1, len(result.history))),
                 "corrections": sum(h.second_order_correction for h in result.history)}
        entry["montecarlo"] = replay_counts(plan_problem, result, samples) \
            if result.trajectory is not None and samples > 0 else None
        if name != "nominal" and result.trajectory is not None and result.success:
            entry["verify"] = verdict(plan_problem, result, budget)   # (verify refuses a
            # plan that is not solved: a failed robust solve has no verdict)
        out[name] = entry
        print(f"  {label}/{name}: {result.status} {result.iterations} it, {cpu:.2f} s CPU, "
              f"cost {result.cost:.5g}, MC {entry['montecarlo'] and entry['montecarlo']['failed']}"
              f"/{samples} {entry.get('verify', {}).get('verdict', '')}", file=sys.stderr,
              flush=True)
    out["targets"] = targets(out) if all(p in out for p in PLANS) else {}
    return out


def targets(entry: dict) -> dict:
    """Issue 33's per-model targets for the contact-robust plan (None: not applicable)."""
    cr, fo = entry["contact_robust"], entry["first_order"]
    zero = (lambda e: e["montecarlo"] is not None and e["montecarlo"]["failed"] == 0)
    both_zero = zero(cr) and zero(fo)
    return {"solved": cr["status"] == "solved",
            "iterations": cr["iterations"] <= TARGET_ITERATIONS,
            "time": cr["cpu_s"] <= TARGET_TIME * fo["cpu_s"],
            "cost": (cr["cost"] <= TARGET_COST * fo["cost"]) if both_zero else None,
            "zero_failures": zero(cr)}


def table(results: list) -> str:
    head = ("| model | plan | status | it | CPU s | cost | MC failed | verify |\n"
            "|---|---|---|---|---|---|---|---|")
    rows = []
    for e in results:
        for name in PLANS:
            p = e[name]
            mc = p["montecarlo"]
            failed = "-" if mc is None else f"{mc['failed']}/{mc['samples']}"
            rows.append(f"| {e['model']} | {name} | {p['status']} | {p['iterations']} | "
                        f"{p['cpu_s']:.2f} | {p['cost']:.5g} | "
                        f"{failed} | "
                        f"{p.get('verify', {}).get('verdict', '')} |")
    its = [e["contact_robust"]["iterations"] for e in results]
    summary = (f"contact-robust iterations: median {statistics.median(its):g} (target ≤ "
               f"{TARGET_MEDIAN}), max {max(its)} (≤ {TARGET_ITERATIONS}); models meeting every "
               f"target: {sum(all(v is not False for v in e['targets'].values()) for e in results)}"
               f"/{len(results)}")
    return "\n".join([head, *rows, "", summary, "", accounts(results)])


def brief(results: list, plans) -> str:
    """Iterations, CPU seconds and cost of the plans solved (no targets)."""
    rows = ["| model | " + " | ".join(f"{p} it / CPU s / cost" for p in plans) + " |",
            "|---|" + "---|" * len(plans)]
    for e in results:
        rows.append(f"| {e['model']} | " + " | ".join(
            f"{e[p]['status']} {e[p]['iterations']} / {e[p]['cpu_s']:.2f} / {e[p]['cost']:.7g}"
            for p in plans) + " |")
    its = [e[plans[-1]]["iterations"] for e in results]
    rows.append(f"\n{plans[-1]} iterations: median {statistics.median(its):g}, max {max(its)}"
                f", CPU total {sum(e[p]['cpu_s'] for e in results for p in plans):.1f} s")
    return "\n".join(rows)


def accounts(results: list) -> str:
    """Where each solve's time went: the solver's wall seconds, what the records account
    for, the back-off's share, the line search's full steps and the QP solves by status."""
    rows = ["| model | plan | solver s | accounted s | back-off s | α = 1 | SOC | QP solves |",
            "|---|---|---|---|---|---|---|---|"]
    for e in results:
        for name in PLANS:
            p = e[name]
            qps = ", ".join(f"{k} {v}" for k, v in sorted(p["qp_statuses"].items()))
            rows.append(f"| {e['model']} | {name} | {p['solver_s']:.2f} | "
                        f"{p['accounted_s']:.2f} | {p['backoff_s']:.2f} | "
                        f"{p['full_steps']:.0%} | {p['corrections']} | {qps} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="200 samples and a verify budget of 60 (development)")
    parser.add_argument("--samples", type=int, default=None, help="Monte Carlo samples (1000)")
    parser.add_argument("--verify-budget", type=int, default=None,
                        help="accurate replays of each verify (300; 0: no verify)")
    parser.add_argument("--models", default="", help="comma-separated labels (default: all)")
    parser.add_argument("--without", default="",
                        help=f"levers switched off, comma-separated ({', '.join(LEVERS)})")
    parser.add_argument("--with", dest="with_", default="", choices=["", "exact_stationary"],
                        help="deprecated: --exact-stationary on (one door for one option)")
    parser.add_argument("--globalisation", choices=list(GLOBALISATIONS), default="",
                        help="solver.globalisation of every plan (default: the problem's)")
    parser.add_argument("--exact-stationary", choices=["", "on", "off"], default="",
                        help="solver.exact_stationary of every plan (default: the problem's)")
    parser.add_argument("--auto-hessian", choices=["", "secant", "multi_secant"], default="",
                        help="what solver.hessian auto runs on the contact-robust tube "
                             "(solver/curvature.py AUTO_CONTACT_ROBUST; default: its own)")
    parser.add_argument("--stop", choices=["", "step", "kkt"], default="",
                        help="solver.stop of every plan (default: the problem's, step)")
    parser.add_argument("--plans", default=",".join(PLANS),
                        help="comma-separated plans to solve (default: all three)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "corpus.json"))
    args = parser.parse_args(argv)
    without = [w for w in args.without.split(",") if w]
    switch_off(without)
    if args.auto_hessian:
        from sqp_robust.solver import curvature

        curvature.AUTO_CONTACT_ROBUST = args.auto_hessian
    solver = {"globalisation": args.globalisation} if args.globalisation else {}
    if args.with_:
        print("corpus: --with exact_stationary is deprecated; use --exact-stationary on",
              file=sys.stderr)
    if args.stop:
        solver["stop"] = args.stop
    if args.with_ == "exact_stationary" or args.exact_stationary:
        solver["exact_stationary"] = args.exact_stationary != "off"
    plans = tuple(p for p in args.plans.split(",") if p)
    if set(plans) - set(PLANS):
        raise SystemExit(f"--plans: expected some of {', '.join(PLANS)}")
    samples = args.samples if args.samples is not None else (200 if args.quick else 1000)
    budget = args.verify_budget if args.verify_budget is not None else (60 if args.quick
                                                                          else 300)
    chosen = [c for c in CORPUS if not args.models or c[0] in args.models.split(",")]
    results = []
    for label, pfile, mfile in chosen:
        print(f"{label}:", file=sys.stderr, flush=True)
        results.append(measure_model(label, EXAMPLES / pfile, EXAMPLES / mfile, samples,
                                     budget, solver, plans))
        write_text_atomic(args.out, dumps_json({"partial": True, "models": results}))
    print(table(results) if plans == PLANS else brief(results, plans))
    write_text_atomic(args.out, dumps_json({"version": sr.__version__, "samples": samples,
                                            "verify_budget": budget, "without": without,
                                            "globalisation": args.globalisation,
                                            "solver": solver,
                                            "auto_hessian": args.auto_hessian,
                                            "models": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
