"""Contact robustness in continuous time (issue 12): failures and tube coverage of saved plans.

    python -m benchmarks.studies.contact_robust RESULT.json [RESULT.json …] [--samples 625]
        [--seeds 0,1,2] [--fine 16] [--out FILE.json]

Per plan and seed (the ellipsoid samples of ``sqp-robust montecarlo``):

* failures under the **accurate** replay (DOPRI5, constraints monitored between steps) and
  under a **fine** fixed-step replay (RK4 at ``--fine`` steps per plan sub-step, crossings
  located on every step);
* **tube coverage**: the fraction of replayed constraint values within c ± ρ_eff (ρ_eff =
  the imposed tightening: s·ρ + β with the radius scale s and second-order back-off β) of
  every robust checked constraint, on the fine replay's grid, counted where the sample is in
  the planned mode — at the plan's sub-step points, at the check points inside sub-steps,
  and, in each event window τ ± ρ_τ, where a sample is in the *other* mode: an early
  switcher's post-event constraint against the extended post branch (eqs. 18–20) and a late
  switcher's ante-event constraint against the extended ante branch, at the replay's times.
  No point is excluded for being near a switch.
"""

import argparse
import dataclasses
import json
import sys

import numpy as np

from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.tubes.continuous import evaluate_check_points, switch_time_tube, window_points
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.analysis.sampling import sample_parameters


def _within(c, entry, shape, scale) -> np.ndarray:
    """Replayed values c (…, shape) inside the row's tube: [v − s·ρ − β⁻, v + s·ρ + β⁺]."""
    value = np.reshape(entry["value"], shape)
    radius = scale * np.reshape(entry["radius"], shape)
    below = np.reshape(entry.get("backoff", np.zeros(value.size)), shape)
    above = np.reshape(entry.get("backoff_upper", np.zeros(value.size)), shape)
    return (c - value >= -radius - below - 1e-9) & (c - value <= radius + above + 1e-9)


def _count(inside, mask, tally, key):
    tally[key][0] += int(np.sum(inside & mask))
    tally[key][1] += int(np.sum(mask))


def _grid_coverage(data, rep, L, scale, tally):
    """Plan sub-step points and check points inside sub-steps, samples in the planned mode."""
    rows = {(c["mode"], c["name"]): c for c in data["constraints"] if c.get("tightened")}
    between = {(c["mode"], c["name"]): c for c in data.get("check_points", [])
               if c["kind"] == "between"}
    for rec in rep.modes:
        for j, name in enumerate(rec.constraint_names):
            if (rec.name, name) not in rows:
                continue
            c = rec.constraints[..., j]
            row = rows[(rec.name, name)]
            ok = _within(c[:, :, ::L], row, c[0, :, ::L].shape, scale)
            _count(ok, rec.in_mode[:, :, ::L], tally, "plan points")
            if (rec.name, name) in between:
                b = between[(rec.name, name)]
                t = np.asarray(b["t"])
                n_pts = rec.t.shape[1]                   # S·L + 1 per interval, ends repeated
                k = np.floor((t - rec.t[0, 0]) / rec.dt + 1e-9).astype(int)
                local = np.rint((t - rec.t[k, 0]) / (rec.dt / (n_pts - 1))).astype(int)
                idx = k * n_pts + local
                assert np.allclose(rec.t.reshape(-1)[idx], t, atol=1e-12)
                flat, mode_mask = c.reshape(len(c), -1), rec.in_mode.reshape(len(c), -1)
                ok = _within(flat[:, idx], b, idx.shape, scale)
                _count(ok, mode_mask[:, idx], tally, "inside sub-steps")


def _window_coverage(data, result, rep, tally):
    """Samples in the other mode within τ ± ρ_τ against the extended branches."""
    problem = result.problem
    model = problem.compiled_model()
    _, unc = uncertainty_of(problem, model)
    traj, layout = result.trajectory, problem.mode_names
    backoff = {(c["mode"], c["name"], c["kind"]): c for c in data.get("check_points", [])}
    for j in range(len(layout) - 1):
        tau = traj.modes[j].t[-1, -1]
        _, rho_tau, _, _ = switch_time_tube(model, traj, j, unc)
        for side, i, sign in (("post", j, -1.0), ("ante", j + 1, 1.0)):
            mode = layout[j + 1] if side == "post" else layout[j]
            rec = rep.modes[i]
            t = rec.t.reshape(-1)
            sel = np.nonzero((sign * (t - tau) > 0) & (np.abs(t - tau) < rho_tau))[0]
            names = [n for (m, n, k) in backoff if m == mode and k == side]
            if not sel.size or not names:
                continue
            ante, post, _ = window_points(model, traj, j, unc, np.abs(t[sel] - tau) / rho_tau)
            branch = post if side == "post" else ante
            other = ~rec.in_mode.reshape(len(rep.p), -1)[:, sel]          # in the other mode
            x = rec.x.reshape(len(rep.p), -1, model.n_x)[:, sel]
            u = branch.u[0]
            y = model.stack(x, np.broadcast_to(u, x.shape[:2] + u.shape),
                            rep.p[:, None, :], np.broadcast_to(t[sel], x.shape[:2]))
            values = model.mode(mode).constraints(y.reshape(-1, model.n_y)).value
            cons = model.mode(mode).constraint_names
            for row in evaluate_check_points(model, traj, branch, names, unc):
                entry = dict(backoff[(mode, row.name, side)], value=row.value,
                             radius=row.radius)
                for key in ("backoff", "backoff_upper"):       # constant over the branch
                    entry[key] = np.full(row.value.size, np.max(entry.get(key, [0.0])))
                c = values[:, cons.index(row.name)].reshape(x.shape[:2])
                ok = _within(c, entry, row.value.shape, problem.tube_options.radius_scale)
                _count(ok, other, tally, "event windows")


def coverage_and_failures(path: str, samples: int, seed: int, fine: int) -> dict:
    data = json.load(open(path))
    result = SolveResult.from_json(data)
    problem = result.problem
    model = problem.compiled_model()
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", seed)
    plan = ReplayPlan.from_result(data, problem)
    accurate = replay(model, plan, P, record=False, options=IntegratorOptions())
    fine_plan = dataclasses.replace(plan, substeps=problem.substeps * fine)
    rep = replay(model, fine_plan, P, record=True, options=IntegratorOptions.rk4_grid())
    tally = {k: [0, 0] for k in ("plan points", "inside sub-steps", "event windows")}
    _grid_coverage(data, rep, fine, problem.tube_options.radius_scale, tally)
    _window_coverage(data, result, rep, tally)
    inside, total = (sum(v[i] for v in tally.values()) for i in (0, 1))
    return {"plan": path, "seed": seed, "cost": data["cost"],
            "solve_time_s": data["solve_time_s"],
            "accurate_failed": int(accurate.failed.sum()), "fine_failed": int(rep.failed.sum()),
            "coverage": inside / total if total else None,
            "coverage_parts": {k: (v[0] / v[1] if v[1] else None, v[1])
                               for k, v in tally.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+")
    parser.add_argument("--samples", type=int, default=625)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--fine", type=int, default=16)
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    rows = []
    for path in args.results:
        for seed in (int(s) for s in args.seeds.split(",")):
            row = coverage_and_failures(path, args.samples, seed, args.fine)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        write_text_atomic(args.out, dumps_json(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
