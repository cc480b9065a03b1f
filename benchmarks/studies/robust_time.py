"""Where a contact-robust solve's time goes, and each lever of issue 33's "time" work alone.

    python -m benchmarks.studies.robust_time [--models spring_leg_hopper_wide,two_mass_hopper]
        [--without LEVER,…] [--profile]

For each corpus model (benchmarks/studies/corpus.py): one warm-up nominal solve (kernels,
caches), then the contact-robust solve (``sr.solve``, default strategy ``auto``): status,
iterations, CPU seconds (``time.process_time``: the machine is shared), the solve's
``solve_time_s`` and what its records account for (``IterationRecord.accounted_s``) by part
— linearisation (simulation, tubes, gains), direction (every QP solve), line search or
trust-region trials (with the recovery), back-off replays, the rest, and ``check_time_s``
(the tube check, a stage's set-up). ``--profile``: cProfile's top functions by cumulative
time as well.  ``--without`` switches levers off in this process, to measure each alone:
``tr_stall`` (a trust-region run stops at a feasible point with a step below 1e3·tolerance:
solver/trust_region.py ``converged_as_far_as_it_can``), ``tr_retrials`` (trust-region trials
after a rejection evaluated without derivatives: ``LINEARISE_RETRIALS``).  Numbers print;
nothing is asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from collections import Counter

import sqp_robust as sr
from benchmarks.studies.corpus import CORPUS, EXAMPLES, contact_robust
from sqp_robust.compiled.usermodel import load_model_file

LEVERS = ("tr_stall", "tr_retrials")
PARTS = (("simulation", "simulation_time_s"), ("tubes", "tubes_time_s"),
         ("gains", "gains_time_s"), ("direction", "direction_time_s"),
         ("search", "line_search_time_s"), ("backoff", "backoff_time_s"),
         ("other", "other_time_s"), ("check", "check_time_s"))


def switch_off(levers) -> None:
    from sqp_robust.solver import trust_region

    unknown = set(levers) - set(LEVERS)
    if unknown:
        raise SystemExit(f"--without: unknown lever(s) {', '.join(sorted(unknown))} "
                         f"(known: {', '.join(LEVERS)})")
    if "tr_stall" in levers:
        trust_region.converged_as_far_as_it_can = lambda values, direction, options: False
    if "tr_retrials" in levers:
        trust_region.LINEARISE_RETRIALS = True


def measure(label: str, profile: bool = False) -> dict:
    _, problem_file, model_file = next(c for c in CORPUS if c[0] == label)
    model = load_model_file(str(EXAMPLES / model_file))
    problem = sr.load_problem(str(EXAMPLES / problem_file), model=model)
    sr.solve(problem, "nominal")                          # warm-up
    profiler = cProfile.Profile() if profile else None
    cpu = time.process_time()
    if profiler:
        profiler.enable()
    result = sr.solve(contact_robust(problem), "robust")
    if profiler:
        profiler.disable()
    cpu = time.process_time() - cpu
    parts = Counter()
    for h in result.history:
        for name, attr in PARTS:
            parts[name] += getattr(h, attr)
    out = {"model": label, "status": result.status, "iterations": result.iterations,
           "records": len(result.history), "cost": result.cost, "cpu_s": cpu,
           "solve_time_s": result.solve_time_s,
           "accounted_s": float(sum(h.accounted_s for h in result.history)),
           "parts_s": {k: round(v, 3) for k, v in parts.items()}}
    print(f"{label}: {result.status} {result.iterations} it ({len(result.history)} records), "
          f"cost {result.cost:.9g}, CPU {cpu:.2f} s, solve_time_s {result.solve_time_s:.2f} "
          f"s, accounted {out['accounted_s']:.2f} s", flush=True)
    print("   " + ", ".join(f"{k} {v:.2f}" for k, v in out["parts_s"].items()), flush=True)
    if profiler:
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("cumulative").print_stats(30)
        print(text.getvalue())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="spring_leg_hopper_wide,two_mass_hopper")
    ap.add_argument("--without", default="")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    switch_off([w for w in args.without.split(",") if w])
    known = {c[0] for c in CORPUS}
    for label in args.models.split(","):
        if label not in known:
            print(f"--models: unknown model {label!r}", file=sys.stderr)
            return 2
        measure(label, args.profile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
