"""Evaluation cost of the 3-D Solo-12 model (examples/solo12_3d.py, the ``rigid3d`` kind):
per-point dynamics to order 1 and 2, the plastic impact, and one linearised NLP evaluation of
the touchdown and landing problems, nominal and robust (issue 35).

    python -m benchmarks.studies.rigid3d_eval                  # kind timings + touchdown NLP
    python -m benchmarks.studies.rigid3d_eval --landing        # also the 13-interval landing
    python -m benchmarks.studies.rigid3d_eval --reference      # also the all-pairs s_yy
    python -m benchmarks.studies.rigid3d_eval --all-pairs      # NLP with the all-pairs s_yy
    python -m benchmarks.studies.rigid3d_eval --no-kind        # the NLP evaluations only
    python -m benchmarks.studies.rigid3d_eval --no-nlp         # the kind timings only

CPU times (``time.process_time``; the machine is shared, wall times are longer), best of
``--repeat`` (default 3) for the kind calls, one evaluation (after one warm-up) for the NLP.
Code generation cold/cached: ``python -m benchmarks.performance.rigid3d --no-pinocchio``.
"""

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _best(call, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.process_time()
        call()
        times.append(time.process_time() - start)
    return min(times)


def _points(model, count: int, seed: int = 0) -> np.ndarray:
    from tests.model.test_rigid3d_kind import _points as landing_points
    return landing_points(model, count, seed)


def kind_timings(model, repeat: int, reference: bool) -> None:
    field = model.mode("FL_FR").field
    tr = model.transition("FL", "FL_FR")
    print("mode FL_FR (two feet held), per point, CPU ms:")
    for B in (1, 8, 48, 100):
        y = _points(model, B)
        row = [f"B = {B:3d}"]
        for order in (0, 1, 2):
            t = _best(lambda: field.accelerations(y, order), repeat if order < 2 or B < 50 else 1)
            row.append(f"order {order}: {t / B * 1e3:8.2f}")
        if reference:
            t = _best(lambda: field.reference_second(y), 1)
            row.append(f"all-pairs order 2: {t / B * 1e3:8.2f}")
        print("  " + "   ".join(row), flush=True)
    for B in (1, 8):
        y = _points(model, B, seed=7)
        t1 = _best(lambda: tr.reset(y, 1), repeat)
        t2 = _best(lambda: tr.reset(y, 2), repeat)
        print(f"  impact FL -> FL_FR, B = {B}: order 1 {t1 / B * 1e3:8.2f}   "
              f"order 2 {t2 / B * 1e3:8.2f}", flush=True)


def nlp_timing(model, name: str, all_pairs: bool) -> None:
    import sqp_robust as sr
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.solver.nlp import PlanningNLP

    problem = sr.load_problem(ROOT / "examples" / f"{name}.json", model=model)
    z = initial_guess(problem)
    if all_pairs:                    # the evaluation before the structured s_yy, for comparison
        from sqp_robust.compiled.kinds import rigid3d
        rigid3d.STRUCTURED_FROM = 10 ** 9
        name += " (all pairs)"
    for formulation in ("nominal", "robust"):
        nlp = PlanningNLP(problem, formulation)
        gains = nlp.feedback_gains(z)
        nlp.evaluate(z, gains, linearise=True)                  # warm-up (numba, caches)
        cpu, wall = time.process_time(), time.perf_counter()
        values = nlp.evaluate(z, gains, linearise=True)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        print(f"  {name:22s} {formulation:8s} linearised evaluation: {cpu:8.2f} s CPU "
              f"{wall:8.2f} s wall   ({len(z)} variables, cost {values.cost:.6g}, "
              f"max violation {values.max_violation():.3g})", flush=True)


def main(argv) -> None:
    from sqp_robust.compiled.usermodel import load_model_file

    repeat = next((int(a.split("=", 1)[1]) for a in argv if a.startswith("--repeat=")), 3)
    start = time.perf_counter()
    model = load_model_file(ROOT / "examples" / "solo12_3d.py")
    print(f"model loaded in {time.perf_counter() - start:.1f} s wall")
    if "--no-kind" not in argv:
        kind_timings(model, repeat, "--reference" in argv)
    if "--no-nlp" in argv:
        return
    print("one linearised NLP evaluation at the initial guess:")
    for name in ("solo12_3d_touchdown",) + (("solo12_3d_landing",) if "--landing" in argv
                                            else ()):
        nlp_timing(model, name, "--all-pairs" in argv)


if __name__ == "__main__":
    main(sys.argv[1:])
