"""Benchmarks: solve times, iterations and Monte Carlo throughput (`make bench`).

Prints a table; numbers are wall-clock on this machine (median of repeated runs).
``--throughput``: accurate-replay Monte Carlo throughput on one core (CPU time) of the
first-order nominal and robust plans and of the default (contact-robust) plans.
"""

import statistics
import sys
import time

import sqp_robust as sr


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def replay_throughput(name, formulation, samples):
    """Accurate-replay Monte Carlo of one plan: samples per CPU second of the whole
    ``monte_carlo`` call (replay, coverage, the 10× tighter self-check) on one core, and of
    the accurate replay alone on the same samples (``hybrid_sim.replay`` without recording:
    what the coverage adds is the difference)."""
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.replays.engine import replay
    from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters

    problem = sr.load_problem(name)
    if formulation != "default":
        problem = problem.first_order()
    data = (sr.solve(problem) if formulation == "default" else
            sr.solve(problem, formulation)).to_json()
    sr.monte_carlo(problem, data, samples=50, seed=0, progress=False)      # JIT, caches
    cpu, wall = time.process_time(), time.perf_counter()
    mc = sr.monte_carlo(problem, data, samples=samples, seed=0, progress=False)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", 0)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, samples, "ellipsoid", 0)
    model, plan = problem.compiled_model(), ReplayPlan.from_result(data, problem)
    alone = time.process_time()
    rep = replay(model, plan, P, record=False, x0_samples=X0, options=IntegratorOptions())
    alone = time.process_time() - alone
    print(f"replay {name:16s} {formulation:8s} {samples:6d} samples: {mc['failed']:6d} failed, "
          f"{samples / cpu:8,.0f} samples/CPU-s ({samples / wall:,.0f} per wall-s); "
          f"replay alone {samples / alone:8,.0f} /CPU-s ({int(rep.failed.sum())} failed)",
          flush=True)


def main(argv):
    if "--throughput" in argv:
        from sqp_robust.common.threads import blas_thread_limit

        with blas_thread_limit():
            for name, samples in (("slip_hopper", 20000), ("planar_quadruped", 2000)):
                for formulation in ("nominal", "robust", "default"):
                    replay_throughput(name, formulation, samples)
        return
    quadruped = "--quadruped" in argv
    rows = []
    problems = ["slip_hopper"] + (["planar_quadruped"] if quadruped else [])
    for name in problems:
        problem = sr.load_problem(name)
        for mode in ("nominal", "robust", "zero_order"):
            repeats = 5 if name == "slip_hopper" else 1
            solves = [sr.solve(problem, mode) for _ in range(repeats)]
            res = solves[-1]
            solver_time = statistics.median(r.solve_time_s for r in solves)
            qp_time = sum(h.qp_time_s for h in res.history)
            rows.append((name, mode, res.status, res.iterations, res.cost, solver_time, qp_time))
            data = res.to_json()
            for samples in (100, 1000) if name == "slip_hopper" else (625,):
                t_mc, mc = median_time(lambda: sr.monte_carlo(problem, data, samples=samples,
                                                              seed=0, progress=False), 3)
                print(f"montecarlo {name:16s} {mode:10s} {samples:5d} samples: "
                      f"{mc['failed']:4d} failed, {t_mc:.3f} s "
                      f"({samples / t_mc:,.0f} samples/s), replay {mc['time_s']:.3f} s")
    print()
    print(f"{'problem':16s} {'mode':10s} {'status':10s} {'iter':>5s} {'cost':>10s} "
          f"{'solve [s]':>10s} {'QP [s]':>8s}")
    for name, mode, status, it, cost, t, tq in rows:
        print(f"{name:16s} {mode:10s} {status:10s} {it:5d} {cost:10.4f} {t:10.3f} {tq:8.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
