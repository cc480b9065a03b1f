"""The planar contact-robust plan's ``front_liftoff`` in MuJoCo at a hard contact, sample by
sample (issue 35, item 6; needs the ``validate`` extra).

    python -m benchmarks.studies.mujoco_front_liftoff PLAN.json [--impedance 0.99]
        [--samples 20] [--seed 0] [--search 625] [--timestep 5e-5] [--check-every 10] [--schedule mode]

The first ``--samples`` of the first ``--search`` of the 625 ellipsoid samples of ``seed`` that the MuJoCo replay
(``mujoco_rollout.replay_rollout``, Coulomb impacts) labels ``front_liftoff``; for each, a
step-by-step MuJoCo trace (the same inputs: the schedule of ``mujoco_replay.input_schedules``,
each step ``mj_step1``, the input, ``mj_step2``) read around the rear touchdown: the front
foot's normal force, its height above the floor (the foot point, i.e. the sphere's lowest
point above the floor; negative: penetration) and its velocity (along, normal to the
floor) — the first separation after the front impact window (its start relative to the rear
touchdown, how long, how high, the normal velocity there), the front's impulse over the rear's
2 ms window and the smallest front normal force in it — and the project's accurate replay
(DOPRI5, the built-in problem's checks and impact rows) at the same sample: its label, the
front foot's plastic impulse Λ_z at the rear's impact (``front_impulse_z``) and the smallest
``front_Fz`` at the recorded points of double stance.
"""

import argparse
import json
from dataclasses import replace

import numpy as np

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.analysis.mujoco_montecarlo import contact_settings
from sqp_robust.analysis.mujoco_rollout import replay_rollout
from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan


def trace(plan, p, x0, settings, check_every: int) -> dict:
    """One sample's MuJoCo run, every step: time at its start, each foot's contact, the
    front's normal force, height and velocity (along, normal) at the step's start."""
    import mujoco

    mj, data = mr.load(settings)
    mr.set_parameters(mj, p)
    mr.set_state(data, x0)
    _, inputs, switch = mr.input_schedules(plan, settings.timestep * check_every,
                                           settings.schedule)
    floor = mj.geom("floor").id
    geoms = [mj.geom(f"{leg}_foot").id for leg in ("front", "rear")]
    site = mj.site("front_foot").id
    jac, f6 = np.zeros((3, mj.nv)), np.zeros(6)
    rows, mode = [], 0
    for n in range(inputs.shape[1]):
        for _ in range(check_every):
            mujoco.mj_step1(mj, data)
            down = [mr._touching(data, g, floor) for g in geoms]
            mode = mr.advance_mode(mode, switch, lambda foot: down[foot])
            data.ctrl[:] = inputs[mode, n]
            t = data.time
            mujoco.mj_jacSite(mj, data, jac, None, site)
            v = jac @ data.qvel
            z = data.site_xpos[site][2]
            mujoco.mj_step2(mj, data)
            force = mr._foot_force(mj, data, geoms[0], floor, f6)
            rows.append((t, down[0], down[1], 0.0 if force is None else force[0], z, v[0],
                         v[2]))
    a = np.array(rows, dtype=float)
    return dict(t=a[:, 0], front=a[:, 1] > 0, rear=a[:, 2] > 0, fn=a[:, 3], z=a[:, 4],
                vx=a[:, 5], vz=a[:, 6])


def separation(tr: dict, window: float) -> dict:
    """The first stretch without front contact after the front impact window."""
    t, front, h = tr["t"], tr["front"], tr["t"][1] - tr["t"][0]
    first = np.flatnonzero(front)[0]
    after = np.flatnonzero(~front & (t >= t[first] + window))
    rear = np.flatnonzero(tr["rear"])
    t_rear = t[rear[0]] if rear.size else np.nan
    if after.size == 0:
        return dict(t_rear=t_rear, start=np.nan)
    s = after[0]
    back = np.flatnonzero(front[s:])
    e = s + back[0] if back.size else len(t)
    lost = ~front[s:]
    return dict(t_rear=t_rear, start=t[s] - t_rear, steps=e - s, duration=(e - s) * h,
                at=t[s], force_before=float(tr["fn"][s - 1]),
                height=float(tr["z"][s:e].max()), vz=float(tr["vz"][s]),
                total_off=float(lost.sum() * h), max_height=float(tr["z"][s:].max()))


def _nearest(record, values: np.ndarray, when) -> float:
    """The recorded value (in mode) nearest in time to ``when`` (NaN: none)."""
    if when is None or not np.isfinite(values).any():
        return np.nan
    t = np.broadcast_to(record.t, record.in_mode.shape[1:]).reshape(-1)
    t = np.where(np.isfinite(values), t, np.inf)
    return float(values[np.argmin(np.abs(t - when))])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("plan")
    parser.add_argument("--impedance", type=float, default=0.99)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--search", type=int, default=625, help="samples searched")
    parser.add_argument("--timestep", type=float, default=5e-5)
    parser.add_argument("--check-every", type=int, default=10)
    parser.add_argument("--schedule", choices=("mode", "time"), default="mode")
    args = parser.parse_args(argv)
    problem = load_problem("planar_quadruped")
    plan = ReplayPlan.from_result(json.load(open(args.plan)), problem)
    settings = replace(contact_settings("coulomb", args.timestep), impedance=args.impedance,
                       schedule=args.schedule)
    P = sample_parameters(problem.p_nominal, problem.delta_max, 625, "ellipsoid", args.seed)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, 625, "ellipsoid", args.seed)
    P, X0 = P[:args.search], None if X0 is None else X0[:args.search]
    rep = replay_rollout(plan, P, X0, settings=settings, check_every=args.check_every)
    picked = np.flatnonzero(rep.failure == "front_liftoff")[:args.samples]
    print(f"impedance {args.impedance}, {args.schedule} schedule: "
          f"{int(np.sum(rep.failure == 'front_liftoff'))}/{len(P)} front_liftoff; the first "
          f"{picked.size}: samples {picked.tolist()}")
    acc = replay(problem.compiled_model(), plan, P[picked], record=True,
                 x0_samples=None if X0 is None else X0[picked], options=IntegratorOptions())
    lam_z = acc.impact_values[1][:, 0]
    double = acc.modes[2]
    fz = np.where(double.in_mode, double.constraints[..., double.constraint_names.index(
        "front_Fz")], np.nan).reshape(len(picked), -1)
    print("sample | MuJoCo: label time − t_rear ms; first step without contact − t_rear ms, "
          "off steps, off ms, max gap nm, vz mm/s, "
          "total off ms, max gap later nm, F_n the step before N, front Λ_n(rear window) N s, "
          "min F_n(rear window) N | project: label, Λ_z front at rear impact N s, min front_Fz "
          "double stance N, front_Fz at the recorded point nearest the first flicker N")
    window = settings.impact_window
    for row, s in enumerate(picked):
        tr = trace(plan, P[s], plan.x0 if X0 is None else X0[s], settings, args.check_every)
        sep = separation(tr, window)
        w = (tr["t"] >= sep["t_rear"]) & (tr["t"] < sep["t_rear"] + window)
        lam = float(tr["fn"][w].sum() * args.timestep)
        fmin = float(tr["fn"][w].min()) if w.any() else np.nan
        print(f"{s:4d} | {1e3 * (rep.failure_time[s] - sep['t_rear']):+.2f}; "
              f"{1e3 * sep['start']:+.3f}, {sep.get('steps', 0)}, "
              f"{1e3 * sep.get('duration', np.nan):.3f}, {1e9 * sep.get('height', np.nan):.3f}, "
              f"{1e3 * sep.get('vz', np.nan):+.2f}, {1e3 * sep.get('total_off', np.nan):.3f}, "
              f"{1e9 * sep.get('max_height', np.nan):.3f}, {sep.get('force_before', np.nan):.2f}, "
              f"{lam:.5f}, {fmin:.3f} | {acc.failure[row]}, {lam_z[row]:.5f}, "
              f"{np.nanmin(fz[row]):.3f}, {_nearest(double, fz[row], sep.get('at')):.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
