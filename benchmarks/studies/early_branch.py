"""The built-in contact-robust problems with either early-branch construction of the event-timing
windows (``tube.early_branch``, docs/contact-robust.md §2): cost, iterations, CPU time, and the
accurate replay's failures on the REFERENCE-COUNTS sample sets (seeds 0, 1, 2).

    python -m benchmarks.studies.early_branch --out F.json [--branches post_backward reset_forward]

Prints one line per solve and per Monte Carlo run; writes the numbers as JSON (atomically).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import sqp_robust as sr
from sqp_robust.common.io import write_text_atomic

# the built-in problems whose own tube has event-timing windows (slip_closed_loop's is the
# first-order tube), with their REFERENCE-COUNTS sample counts
PROBLEMS = (("slip_hopper", 1000), ("planar_quadruped", 625))


def measure(name: str, samples, branch: str) -> dict:
    problem = sr.load_problem(name)
    problem = replace(problem, tube_options=replace(problem.tube_options, early_branch=branch))
    start = time.process_time()
    result = sr.solve(problem, "robust")
    row = {"status": result.status, "cost": float(result.cost),
           "iterations": result.iterations, "cpu_s": time.process_time() - start}
    print(f"{name}/{branch}: {result.status} {result.cost:.10g} ({result.iterations} it, "
          f"{row['cpu_s']:.1f} CPU s)", file=sys.stderr)
    for seed in (0, 1, 2) if samples else ():
        mc = sr.monte_carlo(problem, result, samples=samples, seed=seed, progress=False,
                            self_check=False, max_traces=0).to_json()
        labels = mc["failure_samples"]["label"]
        row[f"seed{seed}"] = {"failed": mc["failed"], "samples": samples,
                              "labels": {k: labels.count(k) for k in sorted(set(labels))}}
        print(f"  seed {seed}: {mc['failed']} of {samples} {row[f'seed{seed}']['labels']}",
              file=sys.stderr)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--branches", nargs="+", default=["post_backward", "reset_forward"])
    args = parser.parse_args(argv)
    report = {"version": sr.__version__,
              "rows": {f"{name}/{branch}": measure(name, samples, branch)
                       for branch in args.branches for name, samples in PROBLEMS}}
    write_text_atomic(args.out, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
