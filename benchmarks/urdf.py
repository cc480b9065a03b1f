"""URDF models: Pinocchio agreement (max errors over 50 states) and code-generation time.

    python benchmarks/urdf.py            # needs the dev extra (pin) for the agreement table

Prints, per robot, the largest |ours − Pinocchio| of M, gravity, Coriolis, foot Jacobians and
J̇q̇ (tests/model/test_urdf_pinocchio.py asserts < 1e-10), then the CPU time of building the model
from its URDF and generating its code (cold), and of loading it through the code cache.
"""

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def agreement() -> None:
    from tests import test_urdf_pinocchio as t
    from sqp_robust.model import LinkInertia, LinkMass, Payload, planar_robot, read_urdf

    quadruped = planar_robot(read_urdf(t.QUADRUPED_URDF), coordinates="absolute",
                             uncertain=[LinkMass("body", "m"), LinkInertia("body", "I")])
    at = (0.05, 0.0, 0.05)
    solo = planar_robot(read_urdf(t.SOLO_URDF), fixed_joints={j: 0.0 for j in t.SOLO_FIXED},
                        merge=t.SOLO_MERGE, uncertain=[LinkMass("base_link", "m_base"),
                                                       Payload("base_link", "m_payload", at,
                                                               nominal=0.3)])
    cases = [("planar_quadruped.urdf", quadruped,
              t._pinocchio_model(t.QUADRUPED_URDF.read_text(), ()), ("front_foot", "rear_foot")),
             ("solo12.urdf, planar reduction", solo,
              t._pinocchio_model(t.SOLO_URDF.read_text(), t.SOLO_FIXED,
                                 payloads=[("base_link", 0.3, at)]),
              ("FL_FOOT", "HL_FOOT", "FR_FOOT", "HR_FOOT"))]
    print(f"{'robot':32s} {'M':>9s} {'gravity':>9s} {'Coriolis':>9s} {'J':>9s} {'Jdqd':>9s}")
    for name, rb, model, feet in cases:
        e = t._max_errors(rb, model, feet, rb.nominal_parameters)
        print(f"{name:32s} " + " ".join(f"{e[k]:9.1e}" for k in
                                        ("M", "gravity", "coriolis", "J", "Jdqd")))


def codegen_times() -> None:
    from sqp_robust.model import usermodel

    for example in ("urdf_planar_quadruped.py", "urdf_robot.py"):
        path = ROOT / "examples" / example
        with tempfile.TemporaryDirectory() as cache:
            os.environ["SQP_ROBUST_CACHE_DIR"] = cache
            times = []
            for _ in range(2):
                usermodel._CACHE.clear()
                start = time.process_time()
                usermodel.load_model_file(path)
                times.append(time.process_time() - start)
        print(f"{example:28s} cold {times[0]:6.2f} s CPU (URDF → SymPy → NumPy code), "
              f"cached {times[1]:6.3f} s CPU")


if __name__ == "__main__":
    try:
        import pinocchio  # noqa: F401
        agreement()
    except ImportError:
        print("pinocchio (pip install pin) is not installed: no agreement table")
    codegen_times()
