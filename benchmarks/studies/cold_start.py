"""Cold-start robustness (issue 13): every spec variant, the SLIP with poor stance guesses and
the user-model example, nominal and robust, from their own initial guesses — strategy ``auto``
(direct solve, continuation only if it fails) against always-continuation.

    python -m benchmarks.studies.cold_start [--quick] [--strategies auto,continuation]

``--quick`` skips the quadruped variants (minutes per robust solve on 2 shared cores).
Prints one line per solve: problem, formulation, strategy, status, iterations, time, cost.
"""

import sys
import time
from pathlib import Path

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file

ROOT = Path(__file__).resolve().parents[2]
VARIANTS = ROOT / "tests" / "data" / "variants"


def slip_guess(u: float):
    data = sr.load_problem("slip_hopper").to_json()
    data["modes"][1]["initial_guess"]["u"] = [u]
    data["name"] = f"slip_hopper_u{u:+.0f}"
    return sr.load_problem(data)


def problems(quick: bool):
    yield slip_guess(100.0)
    yield slip_guess(-100.0)
    for path in sorted(VARIANTS.glob("*.json")):
        if not (quick and path.stem.startswith("quad")):
            yield sr.load_problem(path)
    model = load_model_file(ROOT / "examples" / "pogo_cart.py")
    yield sr.load_problem(ROOT / "examples" / "pogo_cart.json", model=model)


def main(argv):
    quick = "--quick" in argv
    strategies = ["auto", "continuation"]
    for arg in argv:
        if arg.startswith("--strategies="):
            strategies = arg.split("=", 1)[1].split(",")
    print(f"{'problem':24s} {'form':8s} {'strategy':13s} {'status':15s} {'it':>4s} "
          f"{'time s':>8s} {'cost':>10s}")
    for problem in problems(quick):
        for formulation in ("nominal", "robust"):
            for strategy in strategies if formulation == "robust" else ["auto"]:
                start = time.perf_counter()
                result = sr.solve(problem, formulation, strategy=strategy)
                took = time.perf_counter() - start
                print(f"{problem.name:24s} {formulation:8s} {strategy:13s} {result.status:15s} "
                      f"{result.iterations:4d} {took:8.2f} {result.cost:10.4f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
