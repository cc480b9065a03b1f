"""Where a corpus model's contact-robust solve spends its CPU time, per iteration (issue 33).

    python -m benchmarks.performance.profile_corpus [--top 25] [MODEL …]

For each corpus model (default: spring_leg_hopper_wide two_mass_hopper slope_lander
wheel_box_corner; labels of ``benchmarks.studies.corpus.CORPUS``), one warm-up solve of each
plan, then the first-order and the contact-robust solve under cProfile (CPU clock,
``time.process_time``).  Printed: milliseconds per SQP iteration in the parts that do the work
(inclusive time of the named functions; a part nested in another is counted in both, so the
parts do not add up), and with ``--top N`` the N functions of the contact-robust solve with the
most time of their own.  cProfile adds its own cost per Python call (a few per cent up to
tens of per cent where calls are small), so compare parts, not totals, against unprofiled runs.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import sqp_robust as sr
from benchmarks.studies.corpus import CORPUS, EXAMPLES, plans_of
from sqp_robust.compiled.usermodel import load_model_file

# part → (file name, function name): inclusive CPU time of that function
PARTS = {
    "simulate_plan": ("planned.py", "simulate_plan"),
    "Lagrangian dynamics": ("lagrangian.py", "dynamics"),
    "explicit dynamics": ("explicit.py", "dynamics"),
    "NLP evaluate": ("nlp.py", "evaluate"),
    "plan rows": ("plan_points.py", "evaluate"),
    "between points": ("between_points.py", "evaluate"),
    "event windows": ("event_windows.py", "evaluate"),
    "transversality": ("transversality.py", "evaluate"),
    "guard crossing": ("guard_crossing.py", "evaluate"),
    "entry rate": ("entry_rate.py", "evaluate"),
    "screening refine": ("screening.py", "refine_active"),
    "QP (ElasticQP.solve)": ("qp.py", "solve"),
    "OSQP": ("qp.py", "_solve_osqp"),
    "back-off replays": ("backoff.py", "_stencil_replay"),
    "back-off (all)": ("backoff.py", "update"),
    "tube check": ("tube_check.py", "checked_tube"),
}


def load_corpus_problem(label: str):
    """The corpus model's problem, loaded from its own files as the corpus study does."""
    rows = {row[0]: row for row in CORPUS}
    if label not in rows:
        raise SystemExit(f"unknown corpus model {label!r} (known: {', '.join(rows)})")
    _, problem_file, model_file = rows[label]
    model = load_model_file(str(EXAMPLES / model_file))
    return sr.load_problem(str(EXAMPLES / problem_file), model=model)


def profiled_solve(problem):
    """One solve under cProfile (CPU clock): (result, pstats stats dict, total CPU s)."""
    prof = cProfile.Profile(time.process_time)
    start = time.process_time()
    prof.enable()
    result = sr.solve(problem, "robust")
    prof.disable()
    return result, pstats.Stats(prof), time.process_time() - start


def parts_of(stats) -> dict:
    out = {}
    for part, (file, func) in PARTS.items():
        out[part] = sum(v[3] for (path, _, name), v in stats.stats.items()
                        if name == func and Path(path).name == file)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", nargs="*", default=["spring_leg_hopper_wide",
                                                      "two_mass_hopper", "slope_lander",
                                                      "wheel_box_corner"])
    parser.add_argument("--top", type=int, default=0)
    args = parser.parse_args(argv)
    for label in args.models:
        plans = plans_of(load_corpus_problem(label))
        rows = []
        for name in ("first_order", "contact_robust"):
            sr.solve(plans[name], "robust")                      # warm: JIT, caches
            result, stats, total = profiled_solve(plans[name])
            rows.append((name, result, stats, total))
        print(f"\n### {label}\n")
        print("| part | " + " | ".join(f"{n} ms/it ({r.iterations} it)" for n, r, _, _ in rows)
              + " |")
        print("|---|" + "---:|" * len(rows))
        parts = [parts_of(s) for _, _, s, _ in rows]
        for part in PARTS:
            cells = " | ".join(f"{1e3 * p[part] / max(r.iterations, 1):.1f}"
                               for p, (_, r, _, _) in zip(parts, rows))
            print(f"| {part} | {cells} |")
        cells = " | ".join(f"{1e3 * t / max(r.iterations, 1):.1f}" for _, r, _, t in rows)
        print(f"| **total** | {cells} |")
        print("| total CPU s | " + " | ".join(f"{t:.2f}" for *_, t in rows) + " |", flush=True)
        if args.top:
            print()
            rows[-1][2].sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
