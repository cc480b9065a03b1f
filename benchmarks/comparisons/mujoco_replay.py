"""Saved quadruped plans replayed in MuJoCo (issue 37; needs the ``validate`` extra).

    python -m benchmarks.comparisons.mujoco_replay NAME=RESULT.json [NAME=RESULT.json …]
        [--samples 100] [--seed 0] [--check-every 50] [--timestep 1e-5]
        [--settings coulomb,sticking]

Prints the validation of the MJCF against the project's dynamics (flight accelerations at 200
random states, inputs and parameters; each plan's touchdown times at nominal parameters
against the accurate replay), then per plan and contact setting — Coulomb impacts (μ = 0.5
throughout) and impacts made sticking (μ = 10, a slip when |F_t| > 0.5 F_n or, over the
impact window, |Λ_t| > 0.5 Λ_n) — the MuJoCo impulse ratio at nominal parameters and the
failure counts over the first ``--samples`` of the ellipsoid samples of ``sqp-robust
montecarlo`` for ``--seed`` (parameters and initial states), with the replay's labels.
"""

import argparse
import json
import time

import numpy as np

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
from sqp_robust.models import planar_quadruped as pq
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.plan import ReplayPlan

def settings_of(timestep: float) -> dict:
    return {"coulomb": mr.ContactSettings(timestep=timestep),
            "sticking": mr.ContactSettings(timestep=timestep, friction=10.0,
                                           force_ratio=pq.FRICTION)}


def flight_check(n: int = 200) -> float:
    rng = np.random.default_rng(0)
    x = np.array(pq.Q0 + pq.QDOT0) + np.concatenate(
        [rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-1.0, 1.0, (n, 7))], axis=1)
    u = rng.uniform(-2.0, 2.0, (n, 4))
    p = np.array(pq.NOMINAL_PARAMETERS) * (1 + rng.uniform(-0.3, 0.3, (n, 4)))
    return mr.flight_acceleration_error(x, u, p)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", nargs="+", metavar="NAME=RESULT.json")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check-every", type=int, default=50)
    parser.add_argument("--settings", default="coulomb,sticking")
    parser.add_argument("--timestep", type=float, default=1e-5,
                        help="of the sample replays (the nominal ones use 1e-5)")
    args = parser.parse_args(argv)
    problem = load_problem("planar_quadruped")
    print(f"flight accelerations, 200 random states: max relative error {flight_check():.2e}")
    P = sample_parameters(problem.p_nominal, problem.delta_max, 625, "ellipsoid", args.seed)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, 625, "ellipsoid", args.seed)
    P, X0 = P[:args.samples], None if X0 is None else X0[:args.samples]
    for item in args.results:
        name, path = item.split("=", 1)
        plan = ReplayPlan.from_result(json.load(open(path)), problem)
        errors = mr.switch_times_error(plan)
        print(f"{name}: touchdowns MuJoCo − accurate replay {errors[0]:+.2e} s, "
              f"{errors[1]:+.2e} s (nominal p, Coulomb)")
        fine, coarse = settings_of(1e-5), settings_of(args.timestep)
        for label in args.settings.split(","):
            settings = coarse[label]
            nominal = mr.replay_in_mujoco(plan, problem.p_nominal[None], settings=fine[label],
                                          stop=False)
            imp = nominal.impulses[0]
            ratios = np.hypot(imp[:, 1], imp[:, 2]) / imp[:, 0]
            start = time.perf_counter()
            rep = mr.replay_in_mujoco(plan, P, X0, settings=settings,
                                      check_every=args.check_every)
            failed = sum(f is not None for f in rep.failure)
            split = ", ".join(f"{k} {v}" for k, v in rep.counts().items())
            print(f"  {label}: nominal impulse ratio front {ratios[0]:.3f}, rear "
                  f"{ratios[1]:.3f}; {failed}/{len(P)} failed" + (f" ({split})" if split else "")
                  + f" [{time.perf_counter() - start:.0f} s]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
