"""The compile (JIT) cost of the numba kernels, apart from any solve (benchmarks only)."""

from __future__ import annotations

import time

from sqp_robust import kernels
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan


def jit_seconds(problems=("slip_hopper", "planar_quadruped")) -> dict:
    """Seconds to import numba, jit (or load from the cache) the point functions of each
    problem's model and the generic kernels (one linearised simulation of each problem).
    Run in a fresh process: a second call in the same process measures nothing."""
    timings = {}
    start = time.perf_counter()
    available = kernels._compiled() is not None
    timings["import_numba"] = time.perf_counter() - start
    if not available:
        return timings
    for name in problems:
        start = time.perf_counter()
        problem = load_problem(name)
        model = problem.compiled_model()
        spec, _ = uncertainty_of(problem, model)
        simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal,
                      initial_guess(problem), sensitivity=spec, tangents=True)
        timings[name] = time.perf_counter() - start
    return timings
