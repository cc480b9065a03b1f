"""Where a plan's contact-robust rows stop being finite, and why (issue 33, the jumping leg).

For a saved plan (a result JSON of any formulation) evaluated in the contact-robust
formulation: per planned switch the guard rate ġ = g_t + g_x fᵃ, the guard's parameter
sensitivity g_θ D (the numerator of eq. 15, per parameter), ρ_τ = ‖(∂τ/∂θ) D‖, the
transversality row −ġ − ρ_ġ, the window's span [τ − ρ_τ, τ + 2ρ_τ] against the ante mode's
extent, the first time on the extended ante branch where the mode's dynamics are not
finite; then every row block with a non-finite value, radius or derivative.

    python -m benchmarks.studies.window_diagnosis examples/jumping_leg.json \\
        --model-file examples/jumping_leg.py --plan nominal.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem import TubeOptions
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.tubes.continuous import _switch_side, switch_time_tube
from sqp_robust.tubes.nonfinite import branch_breakdown, non_finite_blocks
from sqp_robust.tubes.transversality import guard_rate_tube


def switch_report(nlp, traj, j: int) -> dict:
    """The numbers of switch j (module docstring)."""
    model, unc = nlp.model, nlp.uncertainty
    mt, _, st = _switch_side(model, traj, j, post=False)
    tr = model.transition(mt.name, traj.layout.modes[j + 1])
    y = model.stack(st.x[0], st.u[0], traj.p, st.t[0])
    g = tr.guard(y, 1)
    xs, ps = model.x_slice, model.p_slice
    g_theta = g.jac[xs] @ st.theta[0] + g.jac[ps] @ traj.sensitivity.p_select
    dtau, rho_tau, _, _ = switch_time_tube(model, traj, j, unc)
    rate_v, rho_rate, _, _ = guard_rate_tube(model, traj, j, unc)
    tau, start = float(mt.t[-1, -1]), float(mt.t[0, 0])
    breakdown = branch_breakdown(model, traj, j, 2.0 * rho_tau)
    return {"switch": f"{mt.name} -> {traj.layout.modes[j + 1]}", "tau": tau,
            "mode_extent": [start, tau], "g_dot": rate_v, "g_theta": g_theta.tolist(),
            "g_theta_D_norm": float(unc.radius(g_theta)), "dtau_dtheta": dtau.tolist(),
            "rho_tau": rho_tau, "window": [tau - rho_tau, tau + 2.0 * rho_tau],
            "transversality_row": -rate_v - rho_rate, "rho_g_dot": rho_rate,
            "ante_branch_breaks_at": breakdown}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem")
    ap.add_argument("--model-file", required=True)
    ap.add_argument("--plan", required=True, help="a result JSON (its z is evaluated)")
    args = ap.parse_args(argv)
    model = load_model_file(args.model_file)
    problem = sr.load_problem(args.problem, model=model)
    if problem.tube_options.is_first_order:
        problem = dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())
    with open(args.plan) as fh:
        plan = SolveResult.from_json(json.load(fh), model=model)
    nlp = sr.PlanningNLP(problem, "robust")
    z = np.asarray(plan.z, dtype=float)
    with np.errstate(all="ignore"):
        traj = sr.simulate_plan(nlp.model, nlp.layout, problem.x0, problem.p_nominal, z,
                                sensitivity=nlp.sensitivity)
        for j in range(len(traj.switches)):
            print(json.dumps(switch_report(nlp, traj, j), indent=1))
        try:
            values = nlp.evaluate(z, nlp.feedback_gains(z), linearise=True)
            constraints = values.constraints
        except sr.solver.nlp.NUMERICAL_FAILURES as exc:
            print("evaluation raised:", exc)
            constraints = getattr(exc, "constraints", ())
    for line in non_finite_blocks(constraints):
        print("non-finite:", line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
