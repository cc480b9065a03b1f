"""Growth with the horizon (issue 27): the quadruped at N = 6, 10, 15, 20 intervals per mode.

    python -m benchmarks.performance.scaling [--repeats 2] [--json OUT.json]

The N = 6, 15, 20 variants (``tests/data/variants/quad_N*.json``: dt bounds and guesses
scaled by 10/N) and the built-in N = 10, each solved with the first-order and the
contact-robust tube by ``sr.solve(problem, "robust")`` (warm, alternating, CPU time, best of
``--repeats``: :mod:`robust_cost`).  Prints solve time, iterations and time per iteration,
and the growth exponent b of a least-squares fit t ∝ N^b (log-log) of each column.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


from benchmarks.harness import VARIANTS, load
from benchmarks.studies.robust_cost import measure

from sqp_robust.common.threads import blas_thread_limit  # noqa: E402

HORIZONS = {6: str(VARIANTS / "quad_N6.json"), 10: "planar_quadruped",
            15: str(VARIANTS / "quad_N15.json"), 20: str(VARIANTS / "quad_N20.json")}


def exponent(ns, values) -> float:
    return float(np.polyfit(np.log(ns), np.log(values), 1)[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    rows = {}
    with blas_thread_limit():
        for n, source in HORIZONS.items():
            rows[n] = measure(load(source), args.repeats)
            print(f"N = {n:2d} measured", flush=True)
    print("\n| N | tube | iterations | solve [CPU s] | per iteration [CPU s] |")
    print("|---:|---|---:|---:|---:|")
    for n, m in rows.items():
        for label in ("first_order", "contact_robust"):
            r = m[label]
            print(f"| {n} | {label.replace('_', '-')} | {r['iterations']} | {r['cpu_s']:.2f} | "
                  f"{r['cpu_s'] / max(r['iterations'], 1):.3f} |")
    ns = np.array(list(rows), dtype=float)
    print()
    for label in ("first_order", "contact_robust"):
        t = np.array([rows[n][label]["cpu_s"] for n in rows])
        it = np.array([max(rows[n][label]["iterations"], 1) for n in rows])
        print(f"{label}: solve time ∝ N^{exponent(ns, t):.2f}, per iteration ∝ "
              f"N^{exponent(ns, t / it):.2f}")
    ratio = [rows[n]["contact_robust"]["cpu_s"] / rows[n]["first_order"]["cpu_s"] for n in rows]
    print("contact-robust / first-order:", ", ".join(f"N={n}: {r:.2f}×"
                                                    for n, r in zip(rows, ratio)))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({str(n): m for n, m in rows.items()}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
