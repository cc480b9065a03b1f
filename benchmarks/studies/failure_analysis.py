"""Where and why replays of a plan fail: mode, time after the last touchdown, how far out in
the uncertainty set, and whether the replayed constraint left the first-order tube at the
planned sub-step points (tube underestimates the deviation) or only between them.

    python -m benchmarks.studies.failure_analysis RESULT.json [--samples 625] [--seed 0]
        [--integrator accurate|plan]
"""

import argparse
import json

import numpy as np

import sqp_robust as sr
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.problem.schema import problem_from_dict


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("result")
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--sampling", default="ellipsoid")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--integrator", choices=["accurate", "plan"], default="accurate")
    args = parser.parse_args()
    data = json.load(open(args.result))
    problem = problem_from_dict(data["problem_definition"])
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(data, problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, args.samples, args.sampling,
                          args.seed)
    rep = replay(model, plan, P, options=sr.IntegratorOptions(args.integrator))
    planned = {(c["mode"], c["name"]): (np.array(c["value"]), np.array(c["radius"]))
               for c in data["constraints"]}
    failed = np.nonzero(rep.failed)[0]
    print(f"{data['problem']} [{data['mode']}]: {failed.size}/{args.samples} failed")
    for b in failed:
        t, label = rep.failure_time[b], rep.failure[b]
        switches = rep.switch_times[b]
        mode = int(np.sum(switches <= t))
        since = t - (switches[mode - 1] if mode > 0 else plan.t0)
        scaled = (P[b] - problem.p_nominal) / np.where(problem.delta_max > 0,
                                                        problem.delta_max, 1.0)
        print(f"  sample {b}: {label} at t = {t:.4f} s in {plan.modes[mode]}, {since:.4f} s "
              f"after the last switch; ‖Δp/Δp_max‖ = {np.linalg.norm(scaled):.3f}, "
              f"Δp/Δp_max = {np.round(scaled, 2)}")
        rec = rep.modes[mode]
        for j, name in enumerate(rec.constraint_names):
            value, radius = planned[(rec.name, name)]
            c = rec.constraints[b, ..., j].reshape(-1)
            inside = rec.in_mode[b].reshape(-1)
            outside = inside & (np.abs(c - value) > radius + 1e-9)
            negative = inside & (c < 0)
            if outside.any() or negative.any():
                print(f"      {name}: {outside.sum()} sub-step points outside the tube, "
                      f"{negative.sum()} below zero (min {np.min(np.where(inside, c, np.inf)):.4g})")


if __name__ == "__main__":
    main()
