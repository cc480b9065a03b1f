"""Open-loop vs closed-loop robust SLIP plans (closed-loop tubes, input tubes, x₀ uncertainty).

    python examples/closed_loop_study.py [--samples 1000] [--out out]

Prints cost, mean tube radii and Monte Carlo failures on the same parameter samples, then the
same with an initial-state ellipsoid added (coverage of the predicted tubes), and writes
out/closed_loop.png.
"""

import argparse
from pathlib import Path

import numpy as np

import sqp_robust as sr
from sqp_robust.common.io import write_bytes_atomic
from sqp_robust.problem.schema import problem_from_dict

X0_DELTA = [0.01, 0.1]      # 1 cm of height, 0.1 m/s of vertical velocity at the start


def study(problems, samples):
    rows, figure = [], []
    for label, problem in problems:
        res = sr.solve(problem, "robust")
        data = res.to_json()
        mc = sr.monte_carlo(problem, data, samples=samples, seed=0, progress=False)
        radii = {c["name"]: float(np.mean(c["radius"])) for c in data["constraints"]}
        rows.append((label, res, radii, mc))
        figure.append((data, mc))
    return rows, figure


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--out", default="out")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(exist_ok=True)
    open_loop = sr.load_problem("slip_hopper").first_order()    # as slip_closed_loop
    closed_loop = sr.load_problem("slip_closed_loop")
    with_x0 = [(f"{label} + x0", problem_from_dict({**p.to_json(), "initial_state_uncertainty":
                                                    {"delta_max": X0_DELTA}}))
               for label, p in (("open loop", open_loop), ("closed loop", closed_loop))]
    rows, figure = study([("open loop", open_loop), ("closed loop", closed_loop)] + with_x0,
                         args.samples)
    print(f"SLIP robust plans, {args.samples} ellipsoid samples (seed 0)")
    print(f"{'plan':22s} {'status':8s} {'iter':>4s} {'cost':>8s} {'time[s]':>8s} "
          f"{'mean ρ_z':>9s} {'mean ρ_Fz':>9s} {'failed':>7s} {'coverage':>9s}")
    for label, res, radii, mc in rows:
        print(f"{label:22s} {res.status:8s} {res.iterations:4d} {res.cost:8.3f} "
              f"{res.solve_time_s:8.2f} {radii['z']:9.4f} {radii['F_z']:9.4f} "
              f"{mc['failed']:7d} {mc['coverage']:9.4f}")
    png = sr.plotting.render([d for d, _ in figure[:2]], [m for _, m in figure[:2]])
    write_bytes_atomic(out / "closed_loop.png", png)
    print(f"figure: {out / 'closed_loop.png'} (open loop vs closed loop, with replays)")


if __name__ == "__main__":
    main()
