"""Planar quadruped study (PROBLEMS.md §3): nominal and robust solve, then Monte Carlo replay.

    python -m benchmarks.studies.quadruped_study [--samples 625] [--sampling ellipsoid] [--seed 0]
                                         [--qp-solver osqp] [--no-montecarlo] [--log]
                                         [--out study.json]

Prints one table of the two solves (status, iterations, cost, solver time, mode durations, the
smallest margin c − ρ per constraint), and, when :mod:`sqp_robust.analysis.montecarlo` is available,
replays both plans on ``--samples`` parameter draws and prints the failures by mode next to
the reference implementation's numbers.  ``--out`` writes everything as JSON.
"""

from __future__ import annotations

import argparse
import sys
import time

from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.api import solve

PROBLEM = "planar_quadruped"
REFERENCE = {  # PROBLEMS.md §3, reference implementation, constraints at every sub-step
    "nominal": {"cost": 1.104, "failed": 621, "failures": {"front_slip": 507, "rear_slip": 114}},
    "robust": {"cost": 1.576, "failed": 12, "failures": {"front_slip": 4, "rear_slip": 8}},
    "durations": (0.072, 0.037, 0.42),
}


def _load_montecarlo():
    try:
        from sqp_robust.analysis import montecarlo as montecarlo
    except ImportError:
        return None
    return getattr(montecarlo, "monte_carlo", None)


def summarise(result) -> dict:
    """The numbers of one solve: status, cost, timing, durations and per-constraint margins."""
    problem = result.problem
    robust_flag = {(c.mode, c.name): c.tightened for c in problem.constraints}
    _, dts = result.inputs_and_dts()
    margins = []
    for c in result.constraints:
        margin = c.value - c.radius
        k = int(margin.argmin())
        margins.append({"mode": c.mode, "name": c.name, "robust": robust_flag[(c.mode, c.name)],
                        "min_value": float(c.value.min()), "min_margin": float(margin[k]),
                        "t_min_margin": float(c.t[k]), "max_radius": float(c.radius.max())})
    tubed = [m["min_margin"] for m in margins if m["robust"]]
    return {
        "mode": result.mode, "status": result.status, "message": result.message,
        "iterations": result.iterations, "cost": result.cost,
        "solve_time_s": result.solve_time_s, "max_violation": result.max_violation,
        "dt": [float(d) for d in dts],
        "durations": [float(m.intervals * d) for m, d in zip(problem.modes, dts)],
        "min_robust_margin": min(tubed) if tubed else float("nan"),
        "margins": margins, "history": result.history,
    }


def print_solves(rows: list[dict], out=sys.stdout) -> None:
    names = [s["mode"] for s in rows]
    w = 14
    print("\n== planar quadruped: solves (reference: cost 1.104 / 1.576; durations "
          "0.072 / 0.037 / 0.42 s)", file=out)
    print(f"{'':26s}" + "".join(f"{n:>{w}s}" for n in names), file=out)

    def line(label, values):
        print(f"{label:26s}" + "".join(f"{v:>{w}s}" for v in values), file=out)

    line("status", [s["status"] for s in rows])
    line("iterations", [str(s["iterations"]) for s in rows])
    line("cost", [f"{s['cost']:.5f}" for s in rows])
    line("solve time [s]", [f"{s['solve_time_s']:.2f}" for s in rows])
    line("max violation", [f"{s['max_violation']:.1e}" for s in rows])
    for i, mode in enumerate(("flight", "front_stance", "double_stance")):
        line(f"duration {mode} [s]", [f"{s['durations'][i]:.5f}" for s in rows])
    line("min margin (tubed) ", [f"{s['min_robust_margin']:.2e}" for s in rows])
    print("\n-- min over sub-step points of c (value) and c − ρ (margin); * = tube imposed "
          "in the robust solve", file=out)
    header = f"{'constraint':30s}" + "".join(f"{n + ' c':>{w}s}{n + ' c−ρ':>{w}s}" for n in names)
    print(header, file=out)
    for j, m in enumerate(rows[0]["margins"]):
        label = f"{m['mode']}.{m['name']}" + (" *" if m["robust"] else "")
        cells = "".join(f"{s['margins'][j]['min_value']:>{w}.3e}{s['margins'][j]['min_margin']:>{w}.3e}"
                        for s in rows)
        print(f"{label:30s}{cells}", file=out)


def print_iterations(rows: list[dict], out=sys.stdout) -> None:
    for s in rows:
        print(f"\n-- {s['mode']} iterations", file=out)
        print(f"{'it':>3} {'cost':>10} {'viol':>10} {'step':>9} {'alpha':>6} {'qp':>11} "
              f"{'qp_it':>6} {'qp_ms':>8}", file=out)
        for h in s["history"]:
            print(f"{h['iteration']:3d} {h['cost']:10.6f} {h['violation']:10.3e} "
                  f"{h['step']:9.2e} {h['alpha']:6.3f} {h['qp_status']:>11} "
                  f"{h['qp_iterations']:6d} {1e3 * h['qp_time_s']:8.1f}", file=out)


def print_montecarlo(mc: dict, out=sys.stdout) -> None:
    labels = sorted({k for m in mc.values() for k in m["failures"]} | {"front_slip", "rear_slip"})
    w = 14
    first = next(iter(mc.values()))
    print(f"\n== Monte Carlo: {first['samples']} {first['sampling']} samples, seed "
          f"{first['seed']} (reference: nominal 621 = 507 front + 114 rear slip; robust 12 = "
          f"4 front + 8 rear slip)", file=out)
    names = list(mc)
    print(f"{'':22s}" + "".join(f"{n:>{w}s}" for n in names), file=out)
    print(f"{'failed':22s}" + "".join(f"{mc[n]['failed']:>{w}d}" for n in names), file=out)
    print(f"{'failure rate':22s}" + "".join(f"{100 * mc[n]['failure_rate']:>{w - 1}.1f}%"
                                            for n in names), file=out)
    for label in labels:
        print(f"  {label:20s}" + "".join(f"{mc[n]['failures'].get(label, 0):>{w}d}"
                                         for n in names), file=out)
    cov = [mc[n].get("coverage") for n in names]
    print(f"{'tube coverage':22s}" + "".join(
        f"{c:>{w}.3f}" if isinstance(c, (int, float)) else f"{'-':>{w}s}" for c in cov), file=out)
    print(f"{'replay time [s]':22s}" + "".join(f"{mc[n]['time_s']:>{w}.2f}" for n in names),
          file=out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=625)
    ap.add_argument("--sampling", default="ellipsoid", choices=("ellipsoid", "box", "grid"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--qp-solver", default=None, help="override the problem's QP solver")
    ap.add_argument("--no-montecarlo", action="store_true")
    ap.add_argument("--log", action="store_true", help="print the per-iteration logs")
    ap.add_argument("--out", help="write the study as JSON")
    args = ap.parse_args(argv)

    problem = load_problem(PROBLEM)
    if args.qp_solver:
        problem = problem.with_solver(qp_solver=args.qp_solver)
    results, rows = {}, []
    for mode in ("nominal", "robust"):
        start = time.perf_counter()
        results[mode] = solve(problem, mode)
        row = summarise(results[mode])
        row["wall_time_s"] = time.perf_counter() - start
        rows.append(row)
        print(f"{mode}: {row['status']} in {row['iterations']} iterations, "
              f"{row['solve_time_s']:.2f} s", file=sys.stderr, flush=True)
    print_solves(rows)
    if args.log:
        print_iterations(rows)

    mc = {}
    monte_carlo = None if args.no_montecarlo else _load_montecarlo()
    if monte_carlo is None and not args.no_montecarlo:
        print("\n(sqp_robust.analysis.montecarlo.monte_carlo not available: no replay)")
    if monte_carlo is not None:
        for mode, result in results.items():
            mc[mode] = monte_carlo(problem, result.to_json(), samples=args.samples,
                                   sampling=args.sampling, seed=args.seed, progress=False)
        print_montecarlo(mc)
    if args.out:
        write_text_atomic(args.out, dumps_json(
            {"problem": PROBLEM, "reference": REFERENCE, "solves": rows,
             "montecarlo": {m: {k: v for k, v in r.items() if k != "trials"}
                            for m, r in mc.items()}}))
    ok = all(r["status"] == "solved" for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
