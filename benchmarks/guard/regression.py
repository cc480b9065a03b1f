"""Numbers that a refactoring must not change: plan costs and sample-for-sample failures.

Run it on two checkouts (each with its own environment) and compare the JSON:

    python -m benchmarks.guard.regression --out before.json      # in the old checkout
    python -m benchmarks.guard.regression --out after.json       # in the new one
    python -m benchmarks.guard.regression --compare before.json after.json

Uses the public API only (``sr.load_problem``, ``sr.solve``, ``sr.monte_carlo``), so that it
runs on every version since 0.1.  Costs of every built-in problem and variant (nominal,
robust with the problem's own tube, and the first-order tube), and the failure vector (sample
index and label) of the REFERENCE-COUNTS plans at seeds 0, 1, 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import sqp_robust as sr

ROOT = Path(__file__).resolve().parents[2]
VARIANTS = ROOT / "tests" / "data" / "variants"
PLANS = [("slip_hopper", None), ("planar_quadruped", None), ("slip_closed_loop", None),
         ("bouncing_ball", None)] + [(str(p), None) for p in sorted(VARIANTS.glob("*.json"))]
# REFERENCE-COUNTS.md: (problem, formulation, first-order tube?, samples)
COUNTED = [("planar_quadruped", "robust", True, 625), (str(VARIANTS / "quad_N6.json"), "robust",
                                                       False, 625),
           ("slip_hopper", "nominal", True, 1000), ("slip_hopper", "robust", True, 1000),
           ("planar_quadruped", "robust", False, 625), ("slip_hopper", "robust", False, 1000),
           ("slip_hopper", "nominal", False, 1000)]   # the nominal plan of the default tube


def _label(name: str) -> str:
    return Path(name).stem


def costs() -> dict:
    out = {}
    for name, _ in PLANS:
        problem = sr.load_problem(name)
        variants = [("nominal", problem), ("robust", problem)]
        opts = problem.tube_options      # is_first_order since 0.3; first_order before
        first = opts.is_first_order if hasattr(type(opts), "is_first_order") else \
            opts.first_order
        if not first:
            variants.append(("robust_first_order", problem.first_order()))
        for label, p in variants:
            formulation = "nominal" if label == "nominal" else "robust"
            if name == "bouncing_ball" and formulation == "robust":
                continue
            start = time.process_time()
            r = sr.solve(p, formulation)
            out[f"{_label(name)}/{label}"] = {"status": r.status, "cost": r.cost,
                                              "iterations": r.iterations,
                                              "cpu_s": time.process_time() - start}
            print(f"{_label(name)}/{label}: {r.status} {r.cost:.10g} ({r.iterations} it)",
                  file=sys.stderr)
    return out


def failures() -> dict:
    out = {}
    for name, formulation, first_order, samples in COUNTED:
        problem = sr.load_problem(name)
        problem = problem.first_order() if first_order else problem
        result = sr.solve(problem, formulation)
        for seed in (0, 1, 2):
            mc = sr.monte_carlo(problem, result, samples=samples, seed=seed, progress=False,
                                self_check=False, max_traces=0).to_json()
            table = mc["failure_samples"]
            key = f"{_label(name)}/{formulation}{'/first_order' if first_order else ''}/seed{seed}"
            out[key] = {"failed": mc["failed"], "index": table["index"],
                        "label": table["label"], "time": table["time"]}
            print(f"{key}: {mc['failed']} of {samples}", file=sys.stderr)
    return out


def compare(a: dict, b: dict, rtol: float) -> int:
    bad = 0
    for key in sorted(set(a["costs"]) | set(b["costs"])):
        x, y = a["costs"].get(key), b["costs"].get(key)
        if x is None or y is None:
            print(f"{key}: only in {'after' if x is None else 'before'}")
            continue
        rel = abs(x["cost"] - y["cost"]) / max(1.0, abs(x["cost"]))
        same = rel <= rtol and x["status"] == y["status"]
        bad += not same
        print(f"{key:40s} {x['cost']:.10g} {y['cost']:.10g} rel {rel:.1e} "
              f"it {x['iterations']}/{y['iterations']} {'' if same else 'DIFFERENT'}")
    for key in sorted(set(a["failures"]) | set(b["failures"])):
        x, y = a["failures"].get(key), b["failures"].get(key)
        same = x is not None and y is not None and x["index"] == y["index"] \
            and x["label"] == y["label"]
        bad += not same
        print(f"{key:55s} {x and x['failed']} {y and y['failed']} "
              f"{'sample for sample' if same else 'DIFFERENT'}")
    return 1 if bad else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    parser.add_argument("--rtol", type=float, default=1e-10)
    args = parser.parse_args(argv)
    if args.compare:
        a, b = (json.loads(Path(p).read_text()) for p in args.compare)
        return compare(a, b, args.rtol)
    report = {"version": sr.__version__, "costs": costs(), "failures": failures()}
    text = json.dumps(report, indent=1)
    if args.out:
        Path(args.out).write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
