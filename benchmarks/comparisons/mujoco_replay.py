"""Saved quadruped plans replayed in MuJoCo (issue 37; needs the ``validate`` extra).

    python -m benchmarks.comparisons.mujoco_replay NAME=RESULT.json [NAME=RESULT.json …]
        [--samples 625] [--seeds 0] [--check-every 10] [--timestep 5e-5]
        [--settings coulomb,sticking] [--impedance D] [--time-constant TC] [--compare N]
        [--schedule mode|time] [--liftoff-height H] [--liftoff-duration S] [--no-validation]
        [--json OUT]

Prints the validation of the MJCF against the project's dynamics first (flight accelerations at
200 random states, inputs and parameters; each plan's touchdown times at nominal parameters,
MuJoCo at 1e-5 s with Coulomb impacts, against the accurate replay), then per plan and
contact setting — Coulomb impacts (μ = 0.5 throughout) and impacts made sticking (μ = 10, a
slip when |F_t| > 0.5 F_n or, over the impact window, |Λ_t| > 0.5 Λ_n;
``sqp_robust.analysis.mujoco_montecarlo.contact_settings``) — the MuJoCo impulse ratio at
nominal parameters (1e-5 s) and the failure counts over the first ``--samples`` of the
ellipsoid samples of ``sqp-robust montecarlo`` for each seed, with the replay's labels, by
the fast replay (``mujoco.rollout``) with its samples/s (``--samples 0``: the validation and
the nominal ratios alone).

``--schedule``: the inputs under the project's input model (``mode``, the default: the input of
the mode the robot is in) or by time alone (``time``, every count before 2026-12-25); the
validation's touchdown times use it too.

``--liftoff-height H``: a planted foot without contact is a liftoff only when it is higher
than H (m) above the floor (``ContactSettings.liftoff_height``; default: at any step without
contact).  ``--liftoff-duration S``: only when it has had no contact for S seconds in a row
(``ContactSettings.liftoff_duration``; default: one step).  ``--no-validation``: skip the validation lines and the nominal ratios.

``--compare N``: also replays the first N samples of each plan and setting (first seed) with
the step-by-step Python loop (``mujoco_replay.replay_in_mujoco``), prints both replays'
samples/s (wall and CPU) and whether every sample's label, failure time, touchdown times and
impulses agree.
"""

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.analysis.mujoco_montecarlo import contact_settings
from sqp_robust.analysis.mujoco_rollout import replay_rollout
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
from sqp_robust.models import planar_quadruped as pq
from sqp_robust.compiled.model import load_model
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan


def flight_check(n: int = 200) -> float:
    rng = np.random.default_rng(0)
    x = np.array(pq.Q0 + pq.QDOT0) + np.concatenate(
        [rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-1.0, 1.0, (n, 7))], axis=1)
    u = rng.uniform(-2.0, 2.0, (n, 4))
    p = np.array(pq.NOMINAL_PARAMETERS) * (1 + rng.uniform(-0.3, 0.3, (n, 4)))
    return mr.flight_acceleration_error(x, u, p)


def timed(run):
    wall, cpu = time.perf_counter(), time.process_time()
    out = run()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def agree(a: mr.MujocoReplay, b: mr.MujocoReplay) -> bool:
    return (list(a.failure) == list(b.failure)
            and np.array_equal(a.failure_time, b.failure_time, equal_nan=True)
            and np.array_equal(a.touchdowns, b.touchdowns, equal_nan=True)
            and np.allclose(a.impulses, b.impulses, rtol=1e-12, atol=1e-15))


def validation(plan, problem, schedule: str = "mode") -> None:
    p = problem.p_nominal
    accurate = replay(load_model("planar_quadruped"), plan, p[None], record=False,
                      options=IntegratorOptions())
    ours = accurate.switch_times[0]
    fine = replace(contact_settings("coulomb", 1e-5), schedule=schedule)
    theirs = replay_rollout(plan, p[None], settings=fine, check_every=1, stop=False)
    errors = theirs.touchdowns[0] - ours
    line = (f"  touchdowns MuJoCo (1e-5 s, Coulomb) − accurate replay: front {errors[0]:+.2e} s, "
            f"rear {errors[1]:+.2e} s")
    if accurate.failed[0]:
        line += (f" (the accurate replay fails at nominal p at t = "
                 f"{accurate.failure_time[0]:.5f} s: {accurate.failure[0]}; MuJoCo's "
                 f"touchdowns {theirs.touchdowns[0, 0]:.5f}, {theirs.touchdowns[0, 1]:.5f} s)")
    print(line)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", nargs="+", metavar="NAME=RESULT.json")
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--check-every", type=int, default=10)
    parser.add_argument("--settings", default="coulomb,sticking")
    parser.add_argument("--timestep", type=float, default=5e-5,
                        help="of the sample replays (the nominal ones use 1e-5)")
    parser.add_argument("--impedance", type=float, default=None,
                        help="MuJoCo's solimp d (default: MuJoCo's own, 0.9 to 0.95)")
    parser.add_argument("--time-constant", type=float, default=None,
                        help="solref's time constant (default 2e-4 s)")
    parser.add_argument("--schedule", choices=("mode", "time"), default="mode")
    parser.add_argument("--liftoff-height", type=float, default=None)
    parser.add_argument("--liftoff-duration", type=float, default=None)
    parser.add_argument("--no-validation", action="store_true")
    parser.add_argument("--compare", type=int, default=0, metavar="N")
    parser.add_argument("--json", metavar="OUT")
    args = parser.parse_args(argv)
    problem = load_problem("planar_quadruped")
    seeds = [int(s) for s in args.seeds.split(",")]
    if not args.no_validation:
        print(f"flight accelerations, 200 random states: max relative error "
              f"{flight_check():.2e}")
    table = []
    for item in args.results:
        name, path = item.split("=", 1)
        result = json.load(open(path))
        plan = ReplayPlan.from_result(result, problem)
        print(f"{name} (cost {result['cost']:.5f}):")
        if not args.no_validation:
            validation(plan, problem, args.schedule)
        for label in args.settings.split(","):
            ratios = np.full(2, np.nan)
            if not args.no_validation:
                nominal = replay_rollout(plan, problem.p_nominal[None], stop=False,
                                         settings=replace(contact_settings(label, 1e-5),
                                                          schedule=args.schedule))
                imp = nominal.impulses[0]
                ratios = np.hypot(imp[:, 1], imp[:, 2]) / imp[:, 0]
                print(f"  {label}: nominal impulse ratio front {ratios[0]:.3f}, "
                      f"rear {ratios[1]:.3f}")
            settings = replace(contact_settings(label, args.timestep), schedule=args.schedule,
                               liftoff_height=args.liftoff_height,
                               liftoff_duration=args.liftoff_duration)
            if args.impedance is not None:
                settings = replace(settings, impedance=args.impedance)
            if args.time_constant is not None:
                settings = replace(settings, time_constant=args.time_constant)
            for seed in seeds if args.samples > 0 else ():
                P = sample_parameters(problem.p_nominal, problem.delta_max, 625, "ellipsoid",
                                      seed)[:args.samples]
                X0 = sample_initial_states(problem.x0, problem.x0_delta, 625, "ellipsoid", seed)
                X0 = None if X0 is None else X0[:args.samples]
                rep, wall, cpu = timed(lambda: replay_rollout(
                    plan, P, X0, settings=settings, check_every=args.check_every))
                failed = sum(f is not None for f in rep.failure)
                split = ", ".join(f"{k} {v}" for k, v in rep.counts().items())
                print(f"    seed {seed}: {failed}/{len(P)} failed" + (f" ({split})" if split
                                                                    else "")
                      + f" [{len(P) / wall:.2f} samples/s wall, {len(P) / cpu:.2f} per CPU-s]",
                      flush=True)
                table.append({"plan": name, "cost": result["cost"], "contact": label,
                              "seed": seed, "samples": len(P), "failed": failed,
                              "failures": rep.counts(), "nominal_ratio": ratios.tolist(),
                              "timestep": settings.timestep, "impedance": settings.impedance,
                              "time_constant": settings.time_constant,
                              "schedule": settings.schedule,
                              "liftoff_height": settings.liftoff_height,
                              "liftoff_duration": settings.liftoff_duration,
                              "wall_s": wall, "cpu_s": cpu})
            if args.compare:
                compare(plan, problem, settings, args.compare, seeds[0], args.check_every)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(table, f, indent=1)
    return 0


def compare(plan, problem, settings, n, seed, check_every) -> None:
    P = sample_parameters(problem.p_nominal, problem.delta_max, 625, "ellipsoid", seed)[:n]
    X0 = sample_initial_states(problem.x0, problem.x0_delta, 625, "ellipsoid", seed)
    X0 = None if X0 is None else X0[:n]
    new, wall_new, cpu_new = timed(lambda: replay_rollout(plan, P, X0, settings=settings,
                                                          check_every=check_every))
    old, wall_old, cpu_old = timed(lambda: mr.replay_in_mujoco(plan, P, X0, settings=settings,
                                                               check_every=check_every))
    print(f"    compare on {n} samples: step loop {n / wall_old:.2f} samples/s wall, "
          f"{n / cpu_old:.2f} per CPU-s; rollout {n / wall_new:.2f} wall, {n / cpu_new:.2f} "
          f"per CPU-s ({cpu_old / cpu_new:.1f}x CPU); every sample the same: "
          f"{agree(old, new)}; MuJoCo's own step (rollout alone) {bare_step(plan, settings):.1f} "
          "us CPU", flush=True)


def bare_step(plan, settings) -> float:
    """CPU µs per step of ``mujoco.rollout`` alone (no sensors, no checks) over the horizon:
    the floor under the fast replay's cost."""
    import mujoco
    from mujoco import rollout

    mj, data = mr.load(settings)
    _, inputs = mr._input_schedule(plan, settings.timestep)
    mr.set_state(data, plan.x0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(mj, spec))
    mujoco.mj_getState(mj, data, state, spec)
    _, _, cpu = timed(lambda: rollout.rollout(mj, data, state[None], inputs[None]))
    return 1e6 * cpu / len(inputs)


if __name__ == "__main__":
    raise SystemExit(main())
