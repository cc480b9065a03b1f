"""Where a contact-robust solve's iterations go (issue 33): the iteration and stage records.

    python -m benchmarks.studies.iteration_records two_mass_hopper,spring_leg_hopper

For each corpus model (:data:`benchmarks.studies.corpus.CORPUS`), the contact-robust solve
from the problem's own guess (``sr.SQPSolver(…, "robust").solve(callbacks=[…])``, the
default strategy), printed: status, iterations, CPU seconds, cost; every stage record (the
back-off imposed or updated, a tube-check round, a continuation stage) with the number of
iteration records before it; and per iteration the step length α, the violation, the step
norm, the cost and whether the second-order correction was taken.
"""

from __future__ import annotations

import sys
import time

import sqp_robust as sr
from benchmarks.studies.corpus import CORPUS, EXAMPLES, contact_robust
from sqp_robust.compiled.usermodel import load_model_file


def records_of(label: str) -> None:
    """Solve one corpus model's contact-robust plan and print its records."""
    rows = [c for c in CORPUS if c[0] == label]
    if not rows:
        raise SystemExit(f"unknown model {label!r} (known: {', '.join(c[0] for c in CORPUS)})")
    _, problem_file, model_file = rows[0]
    problem = sr.load_problem(str(EXAMPLES / problem_file),
                              model=load_model_file(str(EXAMPLES / model_file)))
    iterations, stages = [], []

    def record(r) -> None:
        if hasattr(r, "iteration"):
            iterations.append(r)
        else:
            stages.append((len(iterations), r.name, r.reason))

    started = time.process_time()
    result = sr.SQPSolver(contact_robust(problem), "robust").solve(callbacks=[record])
    cpu = time.process_time() - started
    print(f"== {label}: {result.status} {result.iterations} it, {cpu:.1f} s CPU, "
          f"cost {result.cost:.6g}")
    for k, name, reason in stages:
        print(f"   after record {k}: {name}: {reason}")
    for name, fmt in (("alpha", lambda r: f"{r.alpha:.2g}"),
                      ("viol", lambda r: f"{r.violation:.0e}"),
                      ("step", lambda r: f"{r.step:.0e}"), ("cost", lambda r: f"{r.cost:.6g}")):
        print(f"   {name + ':':6} " + " ".join(fmt(r) for r in iterations))
    print("   soc:   " + "".join(str(int(r.second_order_correction)) for r in iterations))
    print("   msg: " + result.message[:400], flush=True)


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    labels = argv[0].split(",") if argv else [c[0] for c in CORPUS]
    for label in labels:
        records_of(label)


if __name__ == "__main__":
    main()
