"""Why a solve stalls at an iterate: which rows carry its violation, whether their z-Jacobians
are right, and how the rows bend along the QP step (issue 35 item 5;
docs/notes/2026-12-25-solo12-3d-stall.md).

    python -m benchmarks.studies.stall_rows PROBLEM RESULT [--model-file F] [--formulation robust]
        [--scaling-from START] [--penalty NU] [--out F.json]

RESULT is a result JSON of ``sqp-robust solve`` (a ``max_iterations`` one keeps its last
iterate z and its β).  Printed, at that z with the result's β:

1. every violated inequality row: kind, phase, constraint, point, time, c − s·ρ − β;
2. the Jacobian of every row within 2·10⁻² of its bound against central finite differences
   (h = 10⁻⁴ and 10⁻⁵, the latter's difference as the noise floor) along each time-step column
   and four random directions (variables scaled by their bound widths);
3. the elastic QP step d of a fresh run at z (the scaling of ``--scaling-from``, by default
   of z itself; ``--penalty`` the QP's starting penalty), J·d against the central difference
   along d, and for α = 1, ½, … 1/512 the ℓ1 merit against the QP's predicted decrease and the
   worst rows' actual change against the linear prediction α·J·d.
"""

from __future__ import annotations

import argparse
import json
import sys
from types import SimpleNamespace

import numpy as np

from sqp_robust.common.io import write_text_atomic

FOCUS = 2e-2            # rows within this of their bound are checked
STEPS = (1e-4, 1e-5)    # central-difference steps along a direction (the second: the noise floor)


def load(args):
    """(problem, the result, the NLP, its data with the result's β)."""
    from sqp_robust.cli.inputs import user_model
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.results.solve_result import SolveResult
    from sqp_robust.solver.nlp import PlanningNLP

    model, origin = user_model(SimpleNamespace(model_file=args.model_file, problem=args.problem))
    problem = load_problem(args.problem, model=model, model_origin=origin)
    with open(args.result) as fh:
        result = SolveResult.from_json(json.load(fh), problem.compiled_model())
    nlp = PlanningNLP(problem, args.formulation)
    return problem, result, nlp, nlp.data.with_backoff(dict(result.backoff or {}))


def row_labels(nlp, values) -> list[tuple]:
    """(kind, phase, constraint, point, t) of every stacked inequality row."""
    by_key = {(c.mode_index, c.name, c.kind): c for c in values.constraints}
    labels = []
    for block in nlp.structure.blocks:
        c = by_key[block.key]
        labels += [(block.kind, block.mode_index, block.name, j, float(c.t[j]))
                   for j in range(block.size)]
    return labels


def violated_rows(values, labels) -> list[dict]:
    rows = np.where(values.tightened < 0)[0]
    return [dict(row=int(r), label=labels[r], margin=float(values.tightened[r]))
            for r in rows[np.argsort(values.tightened[rows])]]


def directional_check(nlp, data, z, values, labels, directions) -> list[dict]:
    """J·v against central differences along every (name, v) for the rows near their bound."""
    focus = np.where(values.tightened < FOCUS)[0]
    out = []
    for name, v in directions:
        fd = {}
        for h in STEPS:
            plus = nlp.evaluate(z + h * v, data=data).tightened
            minus = nlp.evaluate(z - h * v, data=data).tightened
            fd[h] = (plus - minus) / (2.0 * h)
        lin, best = values.tightened_z @ v, fd[STEPS[-1]]
        err, noise = np.abs(lin - best), np.abs(fd[STEPS[0]] - best)
        rel = err / (np.abs(lin) + np.abs(best) + 1e-12)
        bad = [int(r) for r in focus if err[r] > 10.0 * noise[r] + 1e-9 and rel[r] > 1e-3]
        worst = int(focus[np.argmax(rel[focus])]) if focus.size else -1
        out.append(dict(direction=name, rows=int(focus.size), max_rel_error=float(rel[focus].max())
                        if focus.size else 0.0, worst=labels[worst] if worst >= 0 else None,
                        beyond_noise=[(labels[r], float(lin[r]), float(best[r])) for r in bad]))
        print(f"  {name}: {focus.size} rows, largest relative error {out[-1]['max_rel_error']:.2e}"
              f" ({out[-1]['worst']}); beyond the FD noise: {len(bad)}")
    return out


def qp_step(problem, result, args):
    """(solver, run state, scaling, the linearised values at z, the QP direction)."""
    from sqp_robust.solver.iteration import SQPIteration
    from sqp_robust.solver.records import Scaling
    from sqp_robust.results.solve_result import SolveResult

    solver = SQPIteration(problem, args.formulation, backoff=dict(result.backoff or {}))
    state = solver.begin()
    start = result.z
    if args.scaling_from:
        with open(args.scaling_from) as fh:
            start = SolveResult.from_json(json.load(fh), problem.compiled_model()).z
    scaling = Scaling.at(solver.linearise(start, state), state.lower, state.upper)
    state.values = solver.linearise(result.z, state)
    scaling = scaling.with_cost(state.values)
    penalty = args.penalty if args.penalty else solver.options.penalty
    return solver, state, scaling, solver.direction(state, state.values, scaling, penalty)


def along_step(solver, state, scaling, direction, labels) -> list[dict]:
    """The merit and the worst rows at z + α·d against the QP's linear model."""
    values = direction.values if direction.values is not None else state.values
    c0, jd = values.tightened, values.tightened_z @ direction.step
    phi0 = solver.merit(state.values, scaling, direction.penalty)
    print(f"  QP {direction.qp.status}: scaled ‖d‖ {direction.norm:.3g}, penalty "
          f"{direction.penalty:.4g}, predicted merit decrease {direction.predicted:.4g}, "
          f"merit {phi0:.6g}")
    out, alpha = [], 1.0
    for _ in range(10):
        trial = solver.nlp.evaluate(state.values.z + alpha * direction.step, data=state.data)
        phi = solver.merit(trial, scaling, direction.penalty)
        worst = np.argsort(trial.tightened)[:4]
        rows = [dict(label=labels[r], actual=float(trial.tightened[r] - c0[r]),
                     linear=float(alpha * jd[r]), value=float(trial.tightened[r])) for r in worst]
        out.append(dict(alpha=alpha, merit_change=float(phi - phi0),
                        predicted=float(-alpha * direction.predicted), cost=trial.cost,
                        max_violation=trial.max_violation(), rows=rows))
        print(f"  α={alpha:.4g}: Δmerit {phi - phi0:+.3e} (model {-alpha * direction.predicted:+.3e})"
              f", cost {trial.cost:.6g}, max violation {trial.max_violation():.3e}")
        for row in rows:
            print(f"      {row['label'][:4]}: {row['value']:.3e}; change {row['actual']:+.3e}, "
                  f"linear {row['linear']:+.3e}")
        alpha *= 0.5
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("problem")
    parser.add_argument("result")
    parser.add_argument("--model-file")
    parser.add_argument("--formulation", default="robust")
    parser.add_argument("--scaling-from", metavar="START")
    parser.add_argument("--penalty", type=float)
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    from sqp_robust.problem.layout import decision_bounds

    problem, result, nlp, data = load(args)
    z = result.z
    values = nlp.evaluate(z, linearise=True, data=data)
    labels = row_labels(nlp, values)
    report = dict(max_violation=values.max_violation(), violated=violated_rows(values, labels))
    print(f"max violation {report['max_violation']:.4e}; violated rows:")
    for row in report["violated"]:
        print(f"  {row['label']}: {row['margin']:.4e}")
    lower, upper = decision_bounds(problem)
    width = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    n_in, rng = nlp.layout.n_inputs, np.random.default_rng(0)
    directions = [(f"dt{i}", np.eye(z.size)[n_in + i] * width[n_in + i])
                  for i in range(nlp.layout.n_modes)]
    directions += [(f"random{k}", rng.standard_normal(z.size) * width / np.sqrt(z.size))
                   for k in range(4)]
    print("Jacobian against central differences:")
    report["jacobian"] = directional_check(nlp, data, z, values, labels, directions)
    solver, state, scaling, direction = qp_step(problem, result, args)
    print("the QP step d:")
    report["jacobian_along_step"] = directional_check(nlp, data, z, values, labels,
                                                      [("d", direction.step)])
    report["along_step"] = along_step(solver, state, scaling, direction, labels)
    if args.out:
        write_text_atomic(args.out, json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
