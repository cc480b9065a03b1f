"""Where a contact-robust solve spends its CPU time, per iteration (issue 27).

    python -m benchmarks.performance.profile_robust [PROBLEM …]

For each problem (default: slip_hopper planar_quadruped), one warm ``sr.solve(problem,
"robust")`` with the contact-robust tube and one with the first-order tube under cProfile
(CPU clock), split by the functions that do the work: the planned simulation with its
second-order sensitivities (``simulate_plan``), the plan points' rows
(``evaluate_path_constraints``), the check points inside sub-steps (``between_points``), the
event windows (``window_points``), the second-order back-off's stencil replays
(``second_order_bounds``) and the QPs (``ElasticQP.solve``); "other" is the rest.  Milliseconds
per SQP iteration (cProfile adds its own overhead, a few per cent).  The function names are
those of the code before issue 27 as well, so the same script profiles both.
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time
from pathlib import Path


from benchmarks.harness import load
from benchmarks.studies.robust_cost import contact_robust

import sqp_robust as sr  # noqa: E402

PARTS = {"simulation": ("planned.py", "simulate.py", "simulate_plan"),
         "plan rows": ("path.py", "tubes.py", "evaluate_path_constraints"),
         "between points": ("continuous.py", "continuous_tubes.py", "between_points"),
         "event windows": ("continuous.py", "continuous_tubes.py", "window_points"),
         "stencil": ("backoff.py", "second_order.py", "second_order_bounds"),
         "QP": ("qp.py", "qp.py", "solve")}


def profile(problem) -> tuple[dict, int, float]:
    sr.solve(problem, "robust")                       # warm: JIT and caches
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    result = sr.solve(problem, "robust")
    prof.disable()
    stats = pstats.Stats(prof).stats
    total = sum(v[2] for v in stats.values())
    out = {}
    for part, (new_file, old_file, func) in PARTS.items():
        out[part] = sum(v[3] for (file, _, name), v in stats.items()
                        if name == func and Path(file).name in (new_file, old_file))
    out["other"] = max(total - sum(out.values()), 0.0)
    return out, max(result.iterations, 1), total


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or ["slip_hopper", "planar_quadruped"]
    print("| problem | tube | iterations | " + " | ".join(PARTS) + " | other | total CPU [s] |")
    print("|---|---|---:|" + "---:|" * (len(PARTS) + 2))
    for name in names:
        base = load(name)
        for label, problem in (("first-order", base.first_order()),
                               ("contact-robust", contact_robust(base))):
            parts, it, total = profile(problem)
            cells = " | ".join(f"{1e3 * parts[k] / it:.1f}" for k in list(PARTS) + ["other"])
            print(f"| {base.name} | {label} | {it} | {cells} | {total:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
