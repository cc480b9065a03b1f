"""Model-predictive control on the true hybrid system (issue 36): time per period, a profile,
and closed-loop Monte Carlo against the open-loop contact-robust plan and a nominal-tube MPC.

    python -m benchmarks.studies.mpc timing [--problem slip_hopper] [--samples 5] [--period 0.05]
        [--variants full,rti,rti_line_search,rti_numpy_kkt,rti_dense_hessians,rti_setup_per_period]
    python -m benchmarks.studies.mpc profile [--problem slip_hopper] [--period 0.05]
    python -m benchmarks.studies.mpc montecarlo [--problem slip_hopper] [--samples 200] [--period 0.05]
        [--scales 1,2,3] [--rti] [--tube-scale 1]
    python -m benchmarks.studies.mpc figure [--problem planar_quadruped] [--samples 8] [--period 0.02]
        [--scales 2]    (docs/figures/mpc_<problem>.png)

Every part prints its numbers and merges them into benchmarks/results/mpc.json (one key per
part and problem).  Run on one core (OMP/OPENBLAS/MKL_NUM_THREADS=1, taskset -c 0); never in
parallel with another benchmark.
"""

import argparse
import contextlib
import cProfile
import io
import json
import pstats
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import sqp_robust as sr
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.analysis.statistics import clopper_pearson
from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.control import initial_plan, mpc
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan

RESULTS = Path(__file__).resolve().parents[1] / "results" / "mpc.json"


def merge(key: str, value) -> None:
    data = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    data[key] = value
    write_text_atomic(RESULTS, dumps_json(data))


def rates(times) -> dict:
    t = np.asarray(times)
    return {"periods": int(t.size), "median_ms": 1e3 * float(np.median(t)),
            "p99_ms": 1e3 * float(np.percentile(t, 99)),
            "median_hz": 1.0 / float(np.median(t)), "p99_hz": 1.0 / float(np.percentile(t, 99))}


@contextlib.contextmanager
def numpy_kkt(on: bool):
    """With ``on``: the contact KKT derivatives by NumPy (the compiled ``kernels.kkt_solver``
    withheld from its two callers), every other kernel as it is."""
    from sqp_robust.simulation import planned
    from sqp_robust.tubes import continuous

    saved = planned.kkt_solver, continuous.kkt_solver
    if on:
        planned.kkt_solver = continuous.kkt_solver = lambda: None
    try:
        yield
    finally:
        planned.kkt_solver, continuous.kkt_solver = saved


@contextlib.contextmanager
def dense_hessians(on: bool):
    """With ``on``: the compiled KKT derivatives fed the dense order-2 arrays of the generated
    M, J, Q, J̇q̇ (the code before the generated structure, 2026-12-25), not the structural
    pairs alone — the same numbers, bit for bit."""
    from sqp_robust.compiled.kinds.lagrangian import LagrangianField

    saved = LagrangianField._structured
    if on:
        LagrangianField._structured = lambda self: False
    try:
        yield
    finally:
        LagrangianField._structured = saved


def timing(args) -> None:
    problem = sr.load_problem(args.problem)
    init = initial_plan(problem)
    print(f"{problem.name}: initial robust plan {init.status}, {init.iterations} iterations, "
          f"{init.solve_time_s:.2f} s")
    P = sample_parameters(problem.p_nominal, problem.delta_max, args.samples, seed=11)
    out = {}
    from sqp_robust import kernels
    variants = args.variants.split(",")
    mpc(problem, p_samples=P[:1], period=args.period, rti=True, initial=init)   # warm caches
    for variant in variants:
        rti, searched = variant != "full", variant == "rti_line_search"
        with numpy_kkt(variant == "rti_numpy_kkt"), \
                dense_hessians(variant == "rti_dense_hessians"):
            res = mpc(problem, p_samples=P, period=args.period, rti=rti, initial=init,
                      rti_line_search=searched, reuse=variant != "rti_setup_per_period")
        r = rates(res.solve_times())
        r["cpu"] = rates(res.solve_cpu_times())
        r["median_iterations"] = float(np.median(res.iterations()))
        r["kept"] = res.summary()["timing"]["kept"]
        r["rti_fallbacks"] = res.summary()["timing"].get("rti_fallbacks", 0)
        r["by_mode"] = by_mode(res)
        r["kkt_kernel"] = kernels.kkt_solver() is not None and variant != "rti_numpy_kkt"
        r["structured_hessians"] = variant not in ("rti_numpy_kkt", "rti_dense_hessians")
        out[variant] = r
        print(f"  {variant}: {r['periods']} periods, median {r['median_ms']:.1f}"
              f" ms ({r['median_hz']:.1f} Hz), p99 {r['p99_ms']:.1f} ms ({r['p99_hz']:.1f} Hz),"
              f" median {r['median_iterations']:.0f} iterations, {r['kept']} kept, "
              f"{r['rti_fallbacks']} RTI fallbacks; process CPU "
              f"median {r['cpu']['median_ms']:.1f} ms ({r['cpu']['median_hz']:.1f} Hz), p99 "
              f"{r['cpu']['p99_ms']:.1f} ms ({r['cpu']['p99_hz']:.1f} Hz)")
        for mode, m in r["by_mode"].items():
            print(f"    re-solves from mode {mode}: {m['periods']} periods, process CPU median "
                  f"{m['median_cpu_ms']:.1f} ms, max {m['max_cpu_ms']:.1f} ms")
    key = f"timing/{problem.name}" + ("" if kernels.kkt_solver() else "/numpy_kkt") + \
        (f"/{args.tag}" if args.tag else "")
    merge(key, {"period_s": args.period, "samples": args.samples, **out})


def by_mode(res) -> dict:
    """The re-solves' process CPU time by the global mode they started in (which periods
    make the p99: the SLIP's flight-phase re-solves, docs/notes/2026-12-25-mpc-rates-2.md)."""
    periods = [r for run in res.runs for r in run.periods]
    out = {}
    for mode in sorted({r.mode for r in periods}):
        cpu = np.array([r.solve_cpu_s for r in periods if r.mode == mode])
        out[str(mode)] = {"periods": int(cpu.size), "median_cpu_ms": 1e3 * float(np.median(cpu)),
                          "max_cpu_ms": 1e3 * float(cpu.max())}
    return out


def profile(args) -> None:
    problem = sr.load_problem(args.problem)
    init = initial_plan(problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, 2, seed=11)
    mpc(problem, p_samples=P[:1], period=args.period, rti=True, initial=init)   # warm
    prof = cProfile.Profile()
    prof.enable()
    res = mpc(problem, p_samples=P, period=args.period, rti=True, initial=init)
    prof.disable()
    total = float(res.solve_times().sum())
    stream = io.StringIO()
    pstats.Stats(prof, stream=stream).sort_stats("cumulative").print_stats(r"sqp_robust", 40)
    print(stream.getvalue())
    stats = pstats.Stats(prof).stats
    rows = {}
    for (file, line, name), (_, _, tt, ct, _) in stats.items():
        if "sqp_robust" in file:
            rows[f"{Path(file).parent.name}/{Path(file).name}:{name}"] = ct
    top = sorted(rows.items(), key=lambda kv: -kv[1])[:25]
    merge(f"profile/{problem.name}", {"rti_resolve_s_total": total,
                                      "periods": int(res.solve_times().size),
                                      "cumulative_s": dict(top)})


def open_loop(problem, result, P) -> dict:
    plan = ReplayPlan.from_result(result, problem)
    rp = replay(problem.compiled_model(), plan, P, record=False, options=IntegratorOptions())
    failed = int(np.sum(rp.failed))
    q = problem.terminal_weights
    r = rp.final_x - problem.terminal_target
    inputs, dts = result.inputs_and_dts()
    effort = float(sum(np.sum((u ** 2) @ m.input_weights) * dt
                       for u, dt, m in zip(inputs, dts, problem.modes)))
    return summary(failed, len(P), effort, float(np.mean(np.sum(q * r * r, axis=1)[~rp.failed]))
                   if failed < len(P) else float("nan"), labels(rp.failure))


def labels(failures) -> dict:
    out = {}
    for f in failures:
        if f is not None:
            out[str(f)] = out.get(str(f), 0) + 1
    return out


def summary(failed, n, effort, terminal, by_label) -> dict:
    lo, hi = clopper_pearson(failed, n)
    return {"samples": n, "failures": failed, "rate": failed / n, "ci95": [lo, hi],
            "effort_mean": effort, "terminal_cost_mean_survivors": terminal,
            "failure_labels": by_label}


def closed_loop(problem, init, P, period, rti) -> dict:
    started = time.perf_counter()
    res = mpc(problem, p_samples=P, period=period, rti=rti, initial=init)
    ok = [r for r in res.runs if not r.failed]
    out = summary(res.failures, len(P), float(np.mean([r.effort for r in res.runs])),
                  float(np.mean([r.terminal_cost for r in ok])) if ok else float("nan"),
                  res.failure_labels())
    s = res.summary()["timing"]
    out.update(wall_s=time.perf_counter() - started, kept=s.get("kept", 0),
               median_resolve_ms=1e3 * s.get("median_s", float("nan")),
               median_resolve_cpu_ms=1e3 * s.get("median_cpu_s", float("nan")),
               p99_resolve_cpu_ms=1e3 * s.get("p99_cpu_s", float("nan")),
               rti_fallbacks=s.get("rti_fallbacks", 0))
    return out


def montecarlo(args) -> None:
    base = sr.load_problem(args.problem)
    table = {}
    for scale in [float(s) for s in args.scales.split(",")]:
        tube = scale if args.tube_scale is None else args.tube_scale
        problem = replace(base, delta_max=base.delta_max * tube)
        P = sample_parameters(base.p_nominal, base.delta_max * scale, args.samples, seed=2026)
        row = {}
        for formulation in args.formulations.split(","):
            name = formulation
            init = initial_plan(problem, formulation)
            if not init.success:
                row[f"open_loop_{name}"] = row[f"mpc_{name}"] = {"infeasible": init.status}
                print(f"  ×{scale:g} {name}: initial plan {init.status}")
                continue
            row[f"open_loop_{name}"] = open_loop(problem, init, P)
            row[f"mpc_{name}"] = closed_loop(problem, init, P[:args.closed_samples or None],
                                             args.period, args.rti)
        table[f"x{scale:g}"] = row
        for key, value in row.items():
            if "rate" in value:
                lo, hi = value["ci95"]
                print(f"  ×{scale:g} {key:18s} {value['failures']:4d}/{value['samples']:<4d} "
                      f"failed {100 * value['rate']:5.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] "
                      f"effort {value['effort_mean']:.4g} terminal "
                      f"{value['terminal_cost_mean_survivors']:.4g} {value['failure_labels']}",
                      flush=True)
        key = ("" if args.tube_scale is None else f"/tube_x{args.tube_scale:g}") + \
            (f"/{args.tag}" if args.tag else "")
        merge(f"montecarlo/{base.name}{key}", {"period_s": args.period, "rti": args.rti,
                                               "seed": 2026, "table": table})


def figure(args) -> None:
    from sqp_robust.common.io import write_bytes_atomic
    from sqp_robust.plotting.mpc import mpc_comparison

    base = sr.load_problem(args.problem)
    scale = float(args.scales.split(",")[0])
    problem = replace(base, delta_max=base.delta_max * scale)
    png, text = mpc_comparison(problem, args.samples, args.period)
    path = Path(__file__).resolve().parents[2] / "docs" / "figures" / f"mpc_{base.name}.png"
    write_bytes_atomic(path, png)
    print(f"{path}: ×{scale:g}, {text}")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("part", choices=["timing", "profile", "montecarlo", "figure"])
    p.add_argument("--problem", default="slip_hopper")
    p.add_argument("--samples", type=int, default=5)
    p.add_argument("--closed-samples", type=int, default=0,
                   help="closed-loop samples (default: --samples), the first of the draws")
    p.add_argument("--period", type=float, default=0.05)
    p.add_argument("--scales", default="1,2,3", help="sample sets p_n ± k·Δp")
    p.add_argument("--tube-scale", type=float,
                   help="the plans' tube set ×this (default: each sample scale k)")
    p.add_argument("--rti", action="store_true")
    p.add_argument("--variants", default="full,rti,rti_line_search",
                   help="timing: full re-solves, the RTI's full step, the RTI with its line "
                        "search, the RTI's full step with the KKT derivatives by NumPy, the "
                        "RTI's full step with dense generated Hessians (before the structure), "
                        "the RTI's full step with a solver set up every period (reuse=False)")
    p.add_argument("--tag", default="",
                   help="appended to the results key (runs of other sizes or variants)")
    p.add_argument("--formulations", default="robust,nominal",
                   help="montecarlo: the plans and controllers (robust, nominal)")
    args = p.parse_args(argv)
    {"timing": timing, "profile": profile, "montecarlo": montecarlo,
     "figure": figure}[args.part](args)


if __name__ == "__main__":
    main()
