"""A model file on the compiled kernels: code generation, numba's compile of the model's point
functions (cold) and the cached load, and the compiled path against the NumPy reference.

    python -m benchmarks.performance.model_file_kernels [--models two_mass_hopper,urdf_hopper]
        [--paths]

Per corpus model (examples/<name>.py and .json), three fresh processes on one private cache
directory: cold (code generation and numba's compile), cached, and with only numba's cache
(``modules/__pycache__``) removed; CPU and wall seconds of each part and of the first robust
solve.  ``--paths``: at the contact-robust problem's initial guess, the largest difference
between the compiled and the NumPy path of the planned simulation's arrays and of the NLP's
Jacobians by row block (docs/notes/2026-12-25-model-file-kernels.md).  Numbers print; nothing
is asserted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def one_run(name: str) -> str:
    """(In a fresh process.) Load the model file, compile its kernels, solve it once."""
    c0, t0 = time.process_time(), time.perf_counter()
    import sqp_robust as sr
    from sqp_robust import kernels
    from sqp_robust.compiled.usermodel import load_model_file

    kernels.solver_loops()
    kernels.replay_loop()
    c1, t1 = time.process_time(), time.perf_counter()
    model = load_model_file(ROOT / "examples" / f"{name}.py")
    c2, t2 = time.process_time(), time.perf_counter()
    compiled = all(kernels.mode_kernels(model, m) is not None for m in model.modes)
    for transition in model.transitions:
        kernels.guard_point(model, transition)
    c3, t3 = time.process_time(), time.perf_counter()
    result = sr.solve(sr.load_problem(str(ROOT / "examples" / f"{name}.json"), model=model),
                      "robust")
    c4 = time.process_time()
    return (f"import + package kernels {c1 - c0:.2f} s CPU; load {c2 - c1:.2f} / {t2 - t1:.2f} "
            f"wall; model kernels {c3 - c2:.2f} / {t3 - t2:.2f} wall (compiled: {compiled}); "
            f"first robust solve {c4 - c3:.2f} s CPU, {result.iterations} it, "
            f"cost {result.cost:.10g}")


def cold_and_cached(name: str) -> None:
    directory = Path(tempfile.mkdtemp(prefix="sqp-kernels-"))
    env = dict(os.environ, SQP_ROBUST_CACHE_DIR=str(directory))
    try:
        for label in ("cold", "cached", "numba cold (code cached)"):
            if label.startswith("numba"):
                shutil.rmtree(directory / "modules" / "__pycache__", ignore_errors=True)
            out = subprocess.run([sys.executable, "-m", __spec__.name, "--one", name], env=env,
                                 capture_output=True, text=True, cwd=ROOT)
            print(f"{name} {label}: {out.stdout.strip() or out.stderr.strip()[-300:]}",
                  flush=True)
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def paths(name: str) -> None:
    """The compiled and the NumPy path at the contact-robust problem's initial guess."""
    import dataclasses
    import warnings

    import numpy as np

    import sqp_robust as sr
    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.problem import TubeOptions
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.solver.nlp import PlanningNLP

    warnings.simplefilter("ignore")
    model = load_model_file(ROOT / "examples" / f"{name}.py")
    problem = sr.load_problem(str(ROOT / "examples" / f"{name}.json"), model=model)
    if problem.tube_options.is_first_order:
        problem = dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())
    z = initial_guess(problem)
    runs = {}
    for path in ("auto", "numpy"):
        os.environ["SQP_ROBUST_KERNELS"] = path
        nlp = PlanningNLP(problem, "robust")
        gains = nlp.feedback_gains(z)
        traj = simulate_plan(nlp.model, nlp.layout, problem.x0, problem.p_nominal, z,
                             sensitivity=nlp.data.sensitivity, tangents=True, gains=gains,
                             sensitivity_tangents=True)
        runs[path] = traj, nlp.evaluate(z, gains, linearise=True), nlp
    (ta, va, nlp), (tb, vb, _) = runs["auto"], runs["numpy"]
    for ma, mb in zip(ta.modes, tb.modes):
        worst = max((float(np.max(np.abs(getattr(ma, f) - getattr(mb, f))))
                     / max(1.0, float(np.max(np.abs(getattr(mb, f)))))
                     for f in ("x", "theta", "x_z", "theta_z") if getattr(mb, f) is not None))
        print(f"{name} simulation {ma.name}: max |compiled − NumPy| / scale {worst:.1e}")
    a, b = va.tightened_z, vb.tightened_z
    rel = np.max(np.abs(a - b), axis=1) / np.maximum(np.max(np.abs(b), axis=1), 1e-300)
    offsets = nlp.structure.offsets
    for block, lo, hi in zip(nlp.structure.blocks, offsets[:-1], offsets[1:]):
        if hi > lo and rel[lo:hi].max() > 1e-9:
            print(f"{name} rows {block.kind} {block.name} (mode {block.mode_index}): "
                  f"{int(np.sum(rel[lo:hi] > 1e-9))} of {hi - lo} rows' Jacobians differ, "
                  f"up to {rel[lo:hi].max():.1e} relative")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="two_mass_hopper,urdf_hopper")
    parser.add_argument("--paths", action="store_true")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        import warnings

        warnings.simplefilter("ignore")
        print(one_run(args.one))
        return
    for name in args.models.split(","):
        paths(name) if args.paths else cold_and_cached(name)


if __name__ == "__main__":
    main()
