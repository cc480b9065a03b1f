"""Solo-12 in 3-D in MuJoCo (issue 35, item 6; needs the ``validate`` extra).

    python -m benchmarks.comparisons.mujoco_solo3d [NAME=RESULT.json|NAME=guess …] [--problem P.json]
        [--samples 625] [--seeds 0] [--settings base,sticking,soft,fine] [--json OUT]

Prints first the MJCF's agreement with the project's 3-D dynamics: the flight accelerations of
``examples/solo12_3d.py``'s compiled model (its joint law) at 50 random states, inputs and
parameters; the 4-foot stance against the KKT solution (rigid3d ``ConstrainedDynamics``) at the
default soft contact and at a hard one; the plastic impacts' impulses of 1, 2 and 4 feet.  Then
a plan's touchdown times and final state at nominal parameters, MuJoCo (1e-5 s) against the
project's accurate replay, and each planned impact's impulse ratio |Λ_t|/Λ_n (the project's
plastic impact at the replay's pre-impact state; MuJoCo's impulse over the impact window)
against μ.  Without result files the plan is a hand-made one (zero feed-forward: the joint
law's PD hold) — ``hand``; ``NAME=guess``: the problem's initial guess as a plan.  Then per plan and contact setting the failures over ``--samples``
of the Monte Carlo's samples (``sample_parameters``, ellipsoid, per seed) with the replay's
labels (``sqp_robust.analysis.mujoco_replay3d``).

Settings (``SETTINGS``): ``base`` — time step 5e-5 s, time constant 2e-4 s, damping ratio 10,
impedance 0.95, Coulomb μ as the model's, foot spheres of 1 mm; ``sticking`` — the same with
μ = 10 and a slip when |F_t| > μ_model F_n or the impact impulse leaves the cone; ``soft`` —
time constant 1e-3 s; ``fine`` — time step 2e-5 s.
"""

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "solo12_3d.py"
FEET = ("FL", "FR", "HL", "HR")


def _example():
    import importlib.util

    spec = importlib.util.spec_from_file_location("solo12_3d_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _uncertain():
    """The uncertain parameters of examples/solo12_3d.py's ``robot()`` (checked against the
    compiled model's names and nominal values in :func:`setup`)."""
    import sympy as sp

    from sqp_robust.model import LinkMass, Parameter, Payload

    return [LinkMass("base_link", "m_base", delta=0.15),
            Payload("base_link", "m_payload", at=(0.05, sp.Symbol("y_payload"), 0.04),
                    nominal=0.3, delta=0.2),
            Parameter("y_payload", nominal=0.04, delta=0.02), Parameter("h", nominal=0.0, delta=0.02)]


def setup():
    """(compiled model, example module, URDF robot, coordinates, joint law, uncertain)."""
    from sqp_robust.analysis import mujoco_solo3d as ms
    from sqp_robust.compiled import load_model_file
    from sqp_robust.compiled.rigid3d.tree import BASE_NAMES
    from sqp_robust.model import read_urdf

    model = load_model_file(EXAMPLE)
    example = _example()
    uncertain = _uncertain()
    names = tuple(str(s.symbol) for s in uncertain)
    assert names == tuple(model.parameter_names), (names, model.parameter_names)
    robot = read_urdf(ROOT / "models" / "urdf" / "solo12.urdf")
    joints = [j.name for j in robot.tree_order() if j.movable]
    law = ms.JointLaw(example.KP, example.KD, tuple(example.STANCE[j] for j in joints))
    return model, example, robot, BASE_NAMES + tuple(joints), law, uncertain


KEYS = {"h": "timestep", "tc": "time_constant", "zeta": "damping_ratio", "d": "impedance",
        "r": "foot_radius", "mu": "friction"}


def settings_named(name: str, mu: float):
    """The replay settings of a name: ``base``, ``sticking``, ``soft``, ``fine``,
    ``nominal_check`` or ``pyramid`` (sticking, labelled against the project's inscribed
    4-facet pyramid), optionally followed by ``/key=value`` changes of the contact (``h`` time
    step, ``tc`` time constant, ``zeta`` damping ratio, ``d`` impedance, ``r`` foot radius,
    ``mu`` friction, ``w`` the labels' impact window, ``lift`` the labels' liftoff duration in s:
    ``Replay3dSettings.liftoff_duration``) or ``/time`` (the inputs by time whatever the mode the robot is in, as
    before 2026-12-25, instead of the project's input model), e.g. ``base/d=0.99/h=1e-4``.  MuJoCo raises a time constant below two
    time steps to two time steps (``refsafe``): :func:`effective_time_constant`."""
    from sqp_robust.analysis import mujoco_replay3d as mr3
    from sqp_robust.analysis import mujoco_solo3d as ms

    head, *changes = name.split("/")
    base = mr3.Replay3dSettings(contact=ms.Contact3d(friction=mu))
    stuck = replace(base, contact=replace(base.contact, friction=10.0), force_ratio=mu)
    named = {"base": base, "sticking": stuck, "pyramid": replace(stuck, pyramid=True),
             "soft": replace(base, contact=replace(base.contact, time_constant=1e-3)),
             "fine": replace(base, contact=replace(base.contact, timestep=2e-5)),
             "nominal_check": replace(base, contact=replace(base.contact, timestep=1e-5))}
    if head not in named:
        raise ValueError(f"setting {name!r}: unknown name {head!r} (one of {sorted(named)})")
    out = named[head]
    for change in changes:
        if change == "time":        # the inputs by time whatever the mode (not the project's)
            out = replace(out, schedule="time")
            continue
        key, _, value = change.partition("=")
        if key == "w":              # the impact window of the labels (default 2e-3 s)
            out = replace(out, impact_window=float(value))
            continue
        if key == "lift":           # the labels' liftoff duration (default: one step)
            out = replace(out, liftoff_duration=float(value))
            continue
        if key not in KEYS:
            raise ValueError(f"setting {name!r}: unknown key {key!r} (one of "
                             f"{sorted(KEYS) + ['lift', 'w']})")
        out = replace(out, contact=replace(out.contact, **{KEYS[key]: float(value)}))
    return out


def effective_time_constant(contact) -> float:
    """The time constant MuJoCo uses (``solref`` raised to 2 time steps, as ``refsafe`` does)."""
    return max(contact.time_constant, 2 * contact.timestep)


def validation(model, robot, coordinates, law, uncertain, tree_functions):
    from sqp_robust.analysis import mujoco_solo3d as ms
    from sqp_robust.analysis import mujoco_solo3d_checks as mc
    from sqp_robust.compiled.rigid3d.contact import RigidBodyDynamics
    from sqp_robust.compiled.rigid3d.impact import plastic_impact

    points = tuple((f"{leg}_FOOT", (0.0, 0.0, 0.0)) for leg in FEET)
    rng = np.random.default_rng(0)
    n, nominal = 18, np.asarray(model.nominal_parameters)
    X = np.concatenate([rng.uniform(-1.0, 1.0, (50, n)), rng.uniform(-3, 3, (50, n))], axis=1)
    X[:, 2] += 1.0
    U = rng.uniform(-2, 2, (50, 12))
    P = nominal + rng.uniform(-1, 1, (50, 4)) * np.array([0.15, 0.2, 0.02, 0.02])
    out = {}
    rob = ms.load_robot(robot, coordinates, points, uncertain, law)
    out["flight_model"] = mc.model_flight_error(model, rob, X, U, P)
    rb = RigidBodyDynamics(tree_functions)
    stand = np.concatenate([[0, 0, 0.25, 0, 0, 0], law.rest])
    cases = []
    while len(cases) < 10:
        q = stand + rng.uniform(-0.2, 0.2, n)
        q[3] = rng.uniform(-np.pi, np.pi)
        p = nominal + rng.uniform(-1, 1, 4) * np.array([0.15, 0.2, 0.02, 0.02])
        q = mc.feet_on_floor(tree_functions, q, range(4), p[3])
        v = mc.still_feet(tree_functions, q, rng.uniform(-0.3, 0.3, n), range(4))
        u = rng.uniform(-0.3, 0.3, 12)
        lam = rb.constrained(q, v, u, p, range(4)).forces.reshape(4, 3)
        if lam[:, 2].min() > 0.5 and (np.hypot(lam[:, 0], lam[:, 1]) / lam[:, 2]).max() < 2:
            cases.append((np.concatenate([q, v]), u, p))
    for label, d, r in (("soft 0.95, 1 mm", 0.95, 1e-3), ("hard 0.9999, 1 mm", 0.9999, 1e-3),
                        ("hard 0.9999, 1e-7 m", 0.9999, 1e-7)):
        stance = ms.load_robot(robot, coordinates, points, uncertain,
                               contact=ms.Contact3d(impedance=d, foot_radius=r, friction=10.0))
        stance.mj.opt.tolerance, stance.mj.opt.iterations = 1e-14, 200
        out[f"stance {label}"] = mc.stance_errors(stance, rb, *zip(*cases), range(4), 3)
    p = nominal.copy()
    for contacts, pitch, roll in (((0,), 0.15, -0.2), ((0, 2), 0.0, -0.2), ((0, 1, 2, 3), 0, 0)):
        q = stand.copy()
        q[4], q[5] = pitch, roll
        q = mc.feet_on_floor(tree_functions, q, contacts, p[3])
        v = np.zeros(n)
        v[:4] = (0.4, 0.3, -1.0, 0.5)
        plastic = plastic_impact(rb, q, v, p, contacts).impulses.reshape(-1, 3)
        for r in (1e-3, 1e-6):
            hit = ms.load_robot(robot, coordinates, points, uncertain,
                                contact=ms.Contact3d(timestep=1e-5, friction=10.0, foot_radius=r))
            got = mc.impact_impulses(hit, q, v, p, contacts, 2e-3)
            out[f"impact {contacts} r={r:g}"] = float(np.abs(got - plastic).max()
                                                      / np.abs(plastic).max())
    return out


def hand_plan(model):
    from sqp_robust.replays.plan import ReplayPlan

    stand = np.zeros(12)
    stand[1::3], stand[2::3] = (0.8, 0.8, -0.8, -0.8), (-1.6, -1.6, 1.6, 1.6)
    q0 = np.concatenate([[0, 0, 0.28, 0, 0.08, -0.05], stand])
    v0 = np.zeros(18)
    v0[:4] = (0.3, 0.2, -0.5, 0.5)
    n = (5, 2, 2, 5)
    return ReplayPlan(modes=("flight", "FL", "FL_FR", "FL_FR_HL"), intervals=n,
                      dts=(0.02, 0.01, 0.01, 0.02), inputs=tuple(np.zeros((k, 12)) for k in n),
                      x0=np.concatenate([q0, v0]))


def ranks_of(plan):
    """Each foot's planned touchdown order from the plan's mode names (feet joined by '_')."""
    rank = {}
    for i, mode in enumerate(plan.modes):
        for foot in (mode.split("_") if mode != "flight" else ()):
            rank.setdefault(foot, i)
    return tuple(rank.get(f) for f in FEET)


def planned_impacts(model, plan, p):
    """Per planned switch: {foot: |Λ_t|/Λ_n} of every foot in contact after it — the
    project's plastic impact in the accurate replay at nominal p, read back from the
    transition's impulse-pyramid rows (4 facets: Λ_x = (r₂ − r₀)/2, Λ_y = (r₃ − r₁)/2,
    Λ_z its own row) — and the replay (without those checks)."""
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions

    impacts = tuple((j, c, "impact_slip") for j in range(plan.n_modes - 1)
                    for c in model.transition(plan.modes[j], plan.modes[j + 1]).constraint_names)
    checked = replace(plan, impacts=impacts)
    values = replay(model, checked, p[None], record=False, options=IntegratorOptions(),
                    follow=np.ones(1, dtype=bool)).impact_values
    out = []
    for j in range(plan.n_modes - 1):
        names = model.transition(plan.modes[j], plan.modes[j + 1]).constraint_names
        row = dict(zip(names, values[j][0]))
        ratios = {}
        for foot in plan.modes[j + 1].split("_"):
            r = [row[f"{foot}_impact_facet{i}"] for i in range(4)]
            lx, ly, lz = (r[2] - r[0]) / 2, (r[3] - r[1]) / 2, row[f"{foot}_impulse_z"]
            ratios[foot] = float(np.hypot(lx, ly) / lz)
        out.append(ratios)
    rep = replay(model, plan, p[None], record=False, options=IntegratorOptions())
    return rep, out


def load_plans(args, model):
    """{name: (ReplayPlan, SolveResult or None)} of the command line, and the problem."""
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.results.solve_result import as_solve_result

    if not args.plans:
        return {"hand": (hand_plan(model), None)}, None
    problem = load_problem(args.problem, model=model)
    plans = {}
    for item in args.plans:
        name, path = item.split("=", 1)
        if path == "guess":             # the problem's initial guess, as a plan
            from sqp_robust.problem.layout import initial_guess, plan_layout

            plans[name] = (ReplayPlan.from_decision(problem, plan_layout(problem),
                                                    initial_guess(problem)), None)
            continue
        result = as_solve_result(json.loads(Path(path).read_text()), problem)
        plans[name] = (ReplayPlan.from_result(result, problem), result)
    return plans, problem


def project_labels(problem, result, samples: int, seed: int) -> np.ndarray:
    """Each sample's label (None: no failure) in the project's accurate-replay Monte Carlo
    (``sqp-robust montecarlo``'s samples and checks: ``problem``'s)."""
    from sqp_robust.analysis.montecarlo import monte_carlo

    mc = monte_carlo(problem, result, samples, "ellipsoid", seed, progress=False,
                     max_traces=0, self_check=False)
    labels = np.full(samples, None, dtype=object)
    table = mc.summary.failures
    labels[np.asarray(table.index, dtype=int)] = table.label
    where = {}
    for label, mode, row in zip(table.label, table.mode, table.constraint):
        key = f"{label} in {mode} at {row}"
        where[key] = where.get(key, 0) + 1
    return labels, where


def cross_table(ours: np.ndarray, theirs: np.ndarray) -> dict:
    """{"project label | MuJoCo label": count} over the samples (``ok``: no failure)."""
    pairs = {}
    for a, b in zip(ours, theirs):
        key = f"{a or 'ok'} | {b or 'ok'}"
        pairs[key] = pairs.get(key, 0) + 1
    return dict(sorted(pairs.items(), key=lambda kv: -kv[1]))


def nominal_entry(model, example, robot, coordinates, law, uncertain, plan) -> dict:
    """The plan at nominal parameters: touchdown times and final state, MuJoCo (1e-5 s)
    against the accurate replay, and each planned impact's impulse ratio in both."""
    from sqp_robust.analysis import mujoco_replay3d as mr3

    points = tuple((f"{leg}_FOOT", (0.0, 0.0, 0.0)) for leg in FEET)
    nominal = np.asarray(model.nominal_parameters)
    rank = ranks_of(plan)
    rep, impacts = planned_impacts(model, plan, nominal)
    check = settings_named("nominal_check", example.FRICTION)
    rob = mr3.load_replay_robot(robot, coordinates, points, uncertain, law, check)
    free = replace(plan, checks=(), impacts=())      # the motion, not stopped at a failure
    times, ours, free_rep = states_before_switches(model, free, nominal)
    mj = mr3.replay_3d(rob, plan, rank, nominal[None], settings=check, feet_names=FEET,
                       times=times)
    theirs = [mj.touchdowns[0, FEET.index(m.split("_")[-1])] for m in plan.modes[1:]]
    n = len(plan.x0) // 2
    gaps = np.abs(mj.x_at[0] - ours) if times else np.zeros((0, 2 * n))
    return {"rank": rank, "switch_times_project": rep.switch_times[0].tolist(),
            "touchdowns_mujoco": [float(t) for t in theirs],
            "state_before_switch_times": times,
            "state_before_switch_error_q": gaps[:, :n].max(axis=1).tolist(),
            "state_before_switch_error_v": gaps[:, n:].max(axis=1).tolist(),
            "switch_times_project_unchecked": free_rep.switch_times[0].tolist(),
            "final_state_error": float(np.abs(mj.final_x[0] - free_rep.final_x[0]).max()),
            "nominal_label": mj.failure[0], "project_impact_ratios": impacts,
            "mujoco_impact_ratios": (mj.impulses[0, :, 1] / mj.impulses[0, :, 0]).tolist()}


def states_before_switches(model, plan, p):
    """Per planned switch the accurate replay's state at nominal ``p`` at the last of the plan's
    points before it (in the mode it leaves): (times, states (J, n_x)); a switch the replay
    does not reach is left out — and the replay."""
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions

    rep = replay(model, plan, p[None], record=True, options=IntegratorOptions())
    times, states = [], []
    for j, switch in enumerate(rep.switch_times[0]):
        rec = rep.modes[j]
        ok = rec.in_mode[0] & (rec.t < switch - 1e-9)
        if not np.isfinite(switch) or not ok.any():
            continue
        k = np.flatnonzero(ok.reshape(-1))[-1]
        times.append(float(rec.t.reshape(-1)[k]))
        states.append(rec.x[0].reshape(-1, rec.x.shape[-1])[k])
    return times, np.array(states), rep


def samples_of(problem, model, count: int, seed: int) -> np.ndarray:
    from sqp_robust.analysis.sampling import sample_parameters

    if problem is not None:
        return sample_parameters(problem.p_nominal, problem.delta_max, count, "ellipsoid", seed)
    return sample_parameters(np.asarray(model.nominal_parameters),
                             np.array([0.15, 0.2, 0.02, 0.02]), count, "ellipsoid", seed)


def setting_entry(res, took: float, st, ours=None) -> dict:
    """One plan, setting and seed: counts, the largest impulse ratio per foot, the settings."""
    failed = int(np.sum(res.failure != None))  # noqa: E711
    ratios = res.impulses[:, :, 1] / np.where(res.impulses[:, :, 0] > 0,
                                              res.impulses[:, :, 0], np.nan)
    with np.errstate(all="ignore"):
        top = [float(np.nanmax(r)) if np.any(np.isfinite(r)) else None for r in ratios.T]
    c = st.contact
    out = {"failed": failed, "samples": len(res.failure), "counts": res.counts(),
           "impulse_ratio_max": top, "seconds": took,
           "contact": {"timestep": c.timestep, "time_constant": c.time_constant,
                       "time_constant_effective": effective_time_constant(c),
                       "damping_ratio": c.damping_ratio, "impedance": c.impedance,
                       "friction": c.friction, "foot_radius": c.foot_radius,
                       "force_ratio": st.force_ratio, "pyramid": st.pyramid,
                       "schedule": st.schedule, "liftoff_duration": st.liftoff_duration}}
    if ours is not None:
        out["project_vs_mujoco"] = cross_table(ours, res.failure)
    return out


def main():
    from sqp_robust.analysis import mujoco_replay3d as mr3
    from sqp_robust.compiled.kinds.rigid3d import tree_functions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="*", help="NAME=RESULT.json")
    parser.add_argument("--problem", default=str(ROOT / "examples" / "solo12_3d_landing.json"))
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--settings", default="base,sticking,soft,fine")
    parser.add_argument("--no-validation", action="store_true")
    parser.add_argument("--project", action="store_true",
                        help="also the accurate-replay Monte Carlo at the same samples, "
                             "sample by sample against MuJoCo's labels")
    parser.add_argument("--json")
    args = parser.parse_args()
    model, example, robot, coordinates, law, uncertain = setup()
    report = {}
    if not args.no_validation:
        report["validation"] = validation(model, robot, coordinates, law, uncertain,
                                          tree_functions(model.module))
        for key, value in report["validation"].items():
            print(f"validation {key}: {value}", flush=True)
    plans, problem = load_plans(args, model)
    points = tuple((f"{leg}_FOOT", (0.0, 0.0, 0.0)) for leg in FEET)
    seeds = [int(s) for s in args.seeds.split(",")]
    for name, (plan, result) in plans.items():
        entry = nominal_entry(model, example, robot, coordinates, law, uncertain, plan)
        print(f"{name}: {json.dumps(entry)}", flush=True)
        ours = {}
        if args.project and result is not None:
            for seed in seeds:
                start = time.perf_counter()
                ours[seed], where = project_labels(problem, result, args.samples, seed)
                entry[f"project seed {seed}"] = {"labels": where,
                                                 "seconds": time.perf_counter() - start}
                print(f"  project (accurate replay) seed {seed}: {where}", flush=True)
        for setting in args.settings.split(","):
            st = settings_named(setting, example.FRICTION)
            rob = mr3.load_replay_robot(robot, coordinates, points, uncertain, law, st)
            for seed in seeds:
                P = samples_of(problem, model, args.samples, seed)
                start = time.perf_counter()
                res = mr3.replay_3d(rob, plan, ranks_of(plan), P, settings=st, feet_names=FEET)
                e = setting_entry(res, time.perf_counter() - start, st, ours.get(seed))
                entry[f"{setting} seed {seed}"] = e
                print(f"  {setting} seed {seed}: {e['failed']}/{len(P)} {e['counts']} "
                      f"max |Λt|/Λn per foot {np.round(np.array(e['impulse_ratio_max'], float), 3).tolist()} "
                      f"tc_eff {e['contact']['time_constant_effective']:g} ({e['seconds']:.1f} s)"
                      + (f"\n    project | MuJoCo: {e['project_vs_mujoco']}"
                         if "project_vs_mujoco" in e else ""), flush=True)
        report[name] = entry
        if args.json:               # after each plan: a long run keeps what it has
            Path(args.json).write_text(json.dumps(report, indent=1, default=str))


if __name__ == "__main__":
    main()
