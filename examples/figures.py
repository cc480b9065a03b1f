"""Regenerate every figure in docs/figures/ (each one is referenced from the README or docs/).

    python examples/figures.py [--out docs/figures] [--only NAME …]

Figures (PNG, at most 2000 px on the long side, sqp_robust.plotting):

* ``slip_hopper_plan.png`` — SLIP: nominal, first-order and contact-robust plans with 100
  replays each (README, "Results");
* ``planar_quadruped_plan.png`` — the quadruped's three plans with 625 replays' first 100
  traces (README, "Results"); ``planar_quadruped_snapshots.png`` — stick figures of the
  nominal and contact-robust plans; ``planar_quadruped_touchdowns.png`` — the constraints
  around each touchdown of the contact-robust plan (docs/contact-robust.md);
* ``bouncing_ball_fig2.png`` — Fig. 2, the two perturbations of PROBLEMS.md (README);
* ``sweep_slip.png``, ``sweep_quadruped.png`` — the sweeps of docs/scale-out.md, redrawn from
  their tables in benchmarks/results/scale_out/ (the robust plans there used each problem's
  own tube, the contact-robust one);
* ``two_mass_hopper_plan.png`` — a user model (tests/data/two_mass_hopper.py, units declared
  with make_model(units=…)): nominal and first-order robust plans, 100 replays
  (docs/writing-a-model.md);
* ``urdf_solo_landing.png`` — the planar Solo-12 from its URDF, nominal and robust plans
  (docs/urdf.md; drawn by examples/urdf_robot.py);
* ``solo12_3d_snapshots.png`` — Solo-12 in 3-D (examples/solo12_3d.py): the first-order
  robust plan of examples/solo12_3d_touchdown_first_order.json (benchmarks/results/;
  ``solo12_3d("guess")`` draws the landing's initial guess, ``solo12_3d()`` solves the
  landing's nominal plan) as the accurate replay runs it, five snapshots (links between frame origins, feet, base
  box; sqp_robust.plotting.snapshots3d, docs/urdf.md);
* ``mpc_planar_quadruped.png`` (6 samples of the ×1 set, RTI every 20 ms) and
  ``mpc_slip_hopper.png`` (4 samples of the ×2 set, every 50 ms) — open-loop replays of the
  contact-robust plan against the closed loop, with the plan's tubes (docs/mpc.md).
"""

import argparse
import json
import struct
import time
from pathlib import Path

import sqp_robust as sr
from sqp_robust.common.io import write_bytes_atomic
from sqp_robust.compiled import load_model_file
from sqp_robust.plotting.touchdown import touchdown_figure

ROOT = Path(__file__).resolve().parents[1]


def _plans(problem, samples: int, plans=("nominal", "first_order", "contact_robust")):
    """[(result JSON, Monte Carlo JSON)] of the named plans, replayed on the same samples."""
    out = []
    for name in plans:
        prob = problem if name == "contact_robust" else problem.first_order()
        result = sr.solve(prob, "nominal" if name == "nominal" else "robust")
        data = result.to_json()
        report = sr.monte_carlo(prob, data, samples=samples, seed=0, progress=False)
        print(f"  {problem.name} {name}: cost {result.cost:.4f}, {report.failure_text()}")
        out.append((data, report.to_json(), result))
    return out


def slip():
    rows = _plans(sr.load_problem("slip_hopper"), 100)
    return {"slip_hopper_plan.png": sr.plotting.render([r[0] for r in rows],
                                                       [r[1] for r in rows])}


def quadruped():
    rows = _plans(sr.load_problem("planar_quadruped"), 625)
    contact = rows[2][2]
    return {"planar_quadruped_plan.png": sr.plotting.render([r[0] for r in rows],
                                                            [r[1] for r in rows]),
            "planar_quadruped_snapshots.png": sr.plotting.snapshots([rows[0][0], rows[2][0]]),
            "planar_quadruped_touchdowns.png": touchdown_figure(contact.problem, contact.z,
                                                                samples=40)}


def ball():
    report = sr.sensitivity_report("bouncing_ball", [[0.8, 0.95, -0.02], [1.2, 1.05, 0.02]])
    return {"bouncing_ball_fig2.png": sr.plotting.render(report)}


def sweeps():
    out = {}
    for name, figure in (("slip", "sweep_slip.png"), ("quadruped", "sweep_quadruped.png")):
        table = json.loads((ROOT / f"benchmarks/results/scale_out/sweep_{name}.json").read_text())
        tube = sr.load_problem(table["problem"]).tube_json    # what these sweeps solved with
        for point in table["points"]:
            for formulation in table["formulations"]:
                point.get(formulation, {}).setdefault("tube", tube)
        out[figure] = sr.plotting.sweep_figure(table)
    return out


def user_model():
    data = ROOT / "tests" / "data"
    model = load_model_file(data / "two_mass_hopper.py")
    problem = sr.load_problem(data / "two_mass_hopper.json", model=model)
    rows = _plans(problem, 100, ("nominal", "first_order"))
    return {"two_mass_hopper_plan.png": sr.plotting.render([r[0] for r in rows],
                                                           [r[1] for r in rows])}


def urdf():
    """The planar Solo-12 of docs/urdf.md: its nominal and robust plans, drawn by
    ``examples/urdf_robot.py``'s own ``plan_figure`` (stick figures from the URDF)."""
    import importlib.util
    import tempfile

    from sqp_robust.common.io import dumps_json

    source = ROOT / "examples" / "urdf_robot.py"
    spec = importlib.util.spec_from_file_location("urdf_robot_example", source)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    model = load_model_file(source)
    problem = sr.load_problem(ROOT / "examples" / "urdf_robot_landing.json", model=model)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for formulation in ("nominal", "robust"):
            result = sr.solve(problem, formulation)
            print(f"  {problem.name} {formulation}: {result.status}, cost {result.cost:.5g}")
            paths.append(Path(tmp) / f"{formulation}.json")
            paths[-1].write_text(dumps_json(result.to_json()))
        example.plan_figure(paths, Path(tmp) / "solo.png")
        return {"urdf_solo_landing.png": (Path(tmp) / "solo.png").read_bytes()}


def solo12_3d(result_path=None, problem_file="solo12_3d_landing.json"):
    """Solo-12 in 3-D: snapshots of a plan of ``problem_file`` (in examples/; the nominal plan
    solved here, or read from ``result_path``; ``result_path="guess"``: the problem's initial
    guess) as the accurate replay runs it at nominal parameters, the poses from the URDF
    (sqp_robust.analysis.pose3d)."""
    import numpy as np

    from sqp_robust.analysis import pose3d
    from sqp_robust.model import read_urdf
    from sqp_robust.plotting.snapshots3d import snapshots_3d
    from sqp_robust.problem.layout import initial_guess, plan_layout
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.results.solve_result import as_solve_result

    model = load_model_file(ROOT / "examples" / "solo12_3d.py")
    problem = sr.load_problem(ROOT / "examples" / problem_file, model=model)
    if result_path == "guess":
        plan = ReplayPlan.from_decision(problem, plan_layout(problem), initial_guess(problem))
        what = "initial guess (not a solved plan)"
    else:
        if result_path is None:
            result = sr.solve(problem, "nominal")
            print(f"  {problem.name} nominal: {result.status}, cost {result.cost:.5g}")
        else:
            result = as_solve_result(json.loads(Path(result_path).read_text()), problem)
        plan = ReplayPlan.from_result(result, problem)
        tube = " (first-order tube)" if (result.formulation == "robust"
                                         and problem.tube_options.is_first_order) else ""
        what = f"{result.formulation}{tube} plan, cost {result.cost:.4g}"
    rep = sr.replay(model, plan, np.asarray(problem.p_nominal)[None], record=True,
                    options=sr.IntegratorOptions())
    t, x = pose3d.replay_trajectory(rep)
    robot = read_urdf(ROOT / "models" / "urdf" / "solo12.urdf")
    feet = [f"{leg}_FOOT" for leg in ("FL", "FR", "HL", "HR")]
    frames = pose3d.snapshots_of(robot, t, x, feet, count=5)
    title = (f"{problem.name}: {what}, accurate replay at nominal parameters "
             f"({' → '.join(plan.modes)})")
    return {"solo12_3d_snapshots.png": snapshots_3d(frames, title)}


def mpc():
    from dataclasses import replace

    from sqp_robust.plotting.mpc import mpc_comparison

    slip = sr.load_problem("slip_hopper")
    return {"mpc_planar_quadruped.png": mpc_comparison(sr.load_problem("planar_quadruped"),
                                                       6, 0.02)[0],
            "mpc_slip_hopper.png": mpc_comparison(replace(slip, delta_max=2 * slip.delta_max),
                                                  4, 0.05)[0]}


FIGURES = {"slip": slip, "quadruped": quadruped, "ball": ball, "sweeps": sweeps,
           "user_model": user_model, "urdf": urdf, "mpc": mpc,
           "solo12_3d": lambda: solo12_3d(
               ROOT / "benchmarks" / "results" / "solo12_3d_touchdown_first_order.json",
               "solo12_3d_touchdown_first_order.json")}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    parser.add_argument("--only", nargs="+", choices=sorted(FIGURES), default=sorted(FIGURES))
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for key in args.only:
        start = time.perf_counter()
        print(f"{key}:")
        for name, png in FIGURES[key]().items():
            write_bytes_atomic(out / name, png)
            width, height = struct.unpack(">II", png[16:24])
            print(f"  wrote {out / name}: {width} × {height} px")
        print(f"  ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
