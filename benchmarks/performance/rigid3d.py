"""3-D rigid-body code of a URDF (sqp_robust.compiled.rigid3d): generation time and size, cold and
cached, evaluation times, and the Pinocchio agreement table.

    python -m benchmarks.performance.rigid3d                 # Solo-12, floating base (18 coordinates)
    python -m benchmarks.performance.rigid3d --no-pinocchio  # without the agreement table

Cold: a fresh process reads the URDF, traces the algorithms and prints the module (CPU and
wall time of that call, imports excluded), into an empty code cache.  Cached: a second fresh
process does the same call, which now reads the cache (CPU and wall of the call; and of the
whole process, interpreter start and imports included).  Agreement: the largest errors of
tests/model/test_rigid3d_pinocchio.py over its 50 random states (a, λ relative to max(1, |ref|)).
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]      # run as a module from here: tests/ importable

_CHILD = """
import json, time
t_wall, t_cpu = time.perf_counter(), time.process_time()
from sqp_robust.model import read_urdf
from sqp_robust.compiled.codecache import CodeCache
from sqp_robust.compiled.rigid3d import generate
from sqp_robust.compiled.rigid3d.tree import rigid_tree
from tests.rigid3d_cases import SOLO_POINTS, SOLO_UNCERTAIN
from tests.urdf_cases import SOLO_URDF
i_wall, i_cpu = time.perf_counter(), time.process_time()
tree = rigid_tree(read_urdf(SOLO_URDF), uncertain=SOLO_UNCERTAIN)
fns = generate.load(tree, SOLO_POINTS, CodeCache("rigid3d"))
wall, cpu = time.perf_counter() - i_wall, time.process_time() - i_cpu
source = generate.generate_source(tree, SOLO_POINTS) if not fns.FROM_CACHE else None
print(json.dumps(dict(cached=fns.FROM_CACHE, wall=wall, cpu=cpu,
                      process_wall=time.perf_counter() - t_wall,
                      process_cpu=time.process_time() - t_cpu, n=tree.n,
                      tape=fns.TAPE_LENGTH,
                      chars=None if source is None else len(source),
                      lines=None if source is None else source.count(chr(10)))))
"""


def generation() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SQP_ROBUST_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        runs = [json.loads(subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=ROOT,
                                          check=True, capture_output=True,
                                          text=True).stdout.splitlines()[-1])
                for _ in range(3)]
    cold = runs[0]
    print(f"Solo-12 3-D: n = {cold['n']} velocity coordinates, tape {cold['tape']} assignments,"
          f" generated module {cold['chars'] / 1e3:.0f} kB, {cold['lines']} lines")
    for label, run in (("cold", cold), ("cached", runs[1]), ("cached", runs[2])):
        assert run["cached"] == (label == "cached")
        print(f"  {label:6s} load: {run['cpu']:7.2f} s CPU, {run['wall']:7.2f} s wall   "
              f"(whole process: {run['process_cpu']:6.2f} s CPU, "
              f"{run['process_wall']:6.2f} s wall)")


def evaluation() -> None:
    import numpy as np

    from sqp_robust.compiled.rigid3d.contact import RigidBodyDynamics
    from sqp_robust.compiled.rigid3d.impact import impact_second_derivatives, plastic_impact
    from tests.rigid3d_cases import solo

    tree, fns = solo()
    rb = RigidBodyDynamics(fns)
    rng = np.random.default_rng(0)
    q, v, u = rng.uniform(-1, 1, 18), rng.uniform(-1, 1, 18), rng.uniform(-1, 1, 12)
    p = np.array(tree.nominal_parameters)
    calls = {
        "mass_matrix": lambda: fns.mass_matrix(q, p),
        "inverse_dynamics": lambda: fns.inverse_dynamics(q, v, v, p),
        "inverse_dynamics_jac": lambda: fns.inverse_dynamics_jac(q, v, v, p),
        "point_accelerations_jac": lambda: fns.point_accelerations_jac(q, v, v),
        "constrained, 4 feet": lambda: rb.constrained(q, v, u, p, (0, 1, 2, 3)),
        "constrained + derivatives": lambda: rb.constrained(q, v, u, p, (0, 1, 2, 3), True),
        "constrained, 2nd derivatives": lambda: rb.second_derivatives(q, v, u, p, (0, 1, 2, 3)),
        "impact of 4 feet + derivatives": lambda: plastic_impact(rb, q, v, p, (0, 1, 2, 3), True),
        "impact, 2nd derivatives": lambda: impact_second_derivatives(rb, q, v, p, (0, 1, 2, 3)),
    }
    print("evaluation at one state (best of 5):")
    for name, call in calls.items():
        best = min(_timed(call) for _ in range(5))
        print(f"  {name:32s} {best * 1e3:8.2f} ms")
    batch = np.tile(q, (625, 1))
    best = min(_timed(lambda: fns.inverse_dynamics_jac(batch, batch, batch, p)) for _ in range(3))
    print(f"  inverse_dynamics_jac, 625 states batched: {best * 1e3:8.2f} ms")


def _timed(call) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def agreement() -> None:
    from tests.model import test_rigid3d_pinocchio as t
    from tests.rigid3d_cases import PAYLOAD_AT, solo
    from tests.urdf_cases import SOLO_URDF

    import numpy as np

    tree, fns = solo()
    text = SOLO_URDF.read_text()
    errors = t._errors(
        tree, fns,
        lambda p: t._urdf_with(text, masses=[("base_link", p[0])],
                               coms=[("FL_LOWER_LEG", "y", p[2])],
                               payload=("base_link", p[1], PAYLOAD_AT)),
        lambda rng: np.array([rng.uniform(0.8, 1.5), rng.uniform(0.1, 0.5),
                              rng.uniform(-0.02, 0.03), 0.0]),
        contact_sets=((), (0, 1, 2, 3), (0, 3), (1, 2, 4)))
    print("Pinocchio agreement, Solo-12 3-D, 50 random states (max error):")
    for key, value in errors.items():
        print(f"  {key:24s} {value:9.1e}")


if __name__ == "__main__":
    generation()
    evaluation()
    if "--no-pinocchio" not in sys.argv:
        agreement()
