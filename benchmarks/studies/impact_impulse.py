"""The impact impulse of saved quadruped plans and their replays with the impacts checked.

    python -m benchmarks.studies.impact_impulse NAME=RESULT.json [NAME=RESULT.json …]
        [--samples 625] [--seeds 0,1,2] [--no-replay]

For every plan: the impulse Λ = (Λ_x, Λ_z) of each foot at each planned touchdown at nominal
parameters (the plastic impact's KKT system, ``CompiledTransition.impulse``) and its ratio
|Λ_x|/Λ_z against μ; then the accurate replay (DOPRI5, the ellipsoid samples of
``sqp-robust montecarlo``) of the plan with the built-in problem's checks *and* its impact
checks (``impact_slip``, whatever tube the plan was solved with), with the per-label split.
Numbers for docs/notes/2026-12-24-impact-impulse.md.
"""

import argparse
import json

import numpy as np

from sqp_robust.analysis.chunks import failure_labels
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.results.solve_result import SolveResult


def impulses(data: dict) -> list[tuple[str, str, float, float]]:
    """(transition, foot, Λ_x, Λ_z) at each planned touchdown of a result, nominal p."""
    problem = problem_from_dict(data["problem_definition"])
    model = problem.compiled_model()
    result = SolveResult.from_json(data, problem=problem)
    inputs, _ = result.inputs_and_dts()
    out = []
    for j in range(len(problem.modes) - 1):
        mt = result.trajectory.modes[j]
        y = model.stack(mt.x[-1, -1], inputs[j][-1], problem.p_nominal, mt.t[-1, -1])
        tr = model.transition(problem.mode_names[j], problem.mode_names[j + 1])
        lam = tr.impulse(y).value
        for c, foot in enumerate(model.mode(tr.target).contacts):
            out.append((f"{tr.source}->{tr.target}", foot, lam[2 * c], lam[2 * c + 1]))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", nargs="+", metavar="NAME=RESULT.json")
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--no-replay", action="store_true")
    args = parser.parse_args(argv)
    checked = load_problem("planar_quadruped")          # its tube has impact_cone
    model = checked.compiled_model()
    for item in args.results:
        name, path = item.split("=", 1)
        data = json.load(open(path))
        print(f"{name}: cost {data['cost']:.5f}, {data['iterations']} iterations, "
              f"{data['solve_time_s']:.1f} s")
        for tr, foot, lx, lz in impulses(data):
            print(f"  {tr} {foot}: Λx {lx:+.4f} N s, Λz {lz:.4f} N s, |Λx|/Λz "
                  f"{abs(lx) / lz:.3f}")
        if args.no_replay:
            continue
        plan = ReplayPlan.from_result(data, checked)
        for seed in (int(s) for s in args.seeds.split(",")):
            P = sample_parameters(checked.p_nominal, checked.delta_max, args.samples,
                                  "ellipsoid", seed)
            X0 = sample_initial_states(checked.x0, checked.x0_delta, args.samples,
                                       "ellipsoid", seed)
            rep = replay(model, plan, P, record=False, x0_samples=X0,
                         options=IntegratorOptions())
            split = {label: int(np.sum(rep.failure == label)) for label in failure_labels(plan)}
            text = ", ".join(f"{k} {v}" for k, v in split.items() if v)
            print(f"  accurate replay, seed {seed}: {int(rep.failed.sum())}/{args.samples}"
                  + (f" ({text})" if text else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
