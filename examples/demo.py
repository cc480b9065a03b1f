"""`make demo`: the SLIP hopper of the paper's Table I, nominal vs robust, replayed 100 times.

Writes out/slip_{nominal,first_order,contact_robust}.json, the Monte Carlo reports,
out/slip_table1.png (Figs. 3–4: one column per plan — the nominal plan, the paper's
first-order robust plan and the contact-robust plan that `sqp-robust solve slip_hopper`
gives — with their replays) and the bouncing-ball Fig. 2 (out/ball_fig2.png); prints a Table
I-style comparison whose columns name the robust plans by their tube.
"""

from pathlib import Path

import sqp_robust as sr
from sqp_robust.common.io import dumps_json, write_bytes_atomic, write_text_atomic

OUT = Path("out")


def solve_and_replay(problem, prefix: str, samples: int):
    """The nominal plan, the robust plan with the paper's first-order tube and the robust
    plan with the contact-robust tube (the problem's own tube options, docs/contact-robust.md),
    each replayed on the same samples (ellipsoid, seed 0), with out/<prefix>_<plan>.json and
    _mc.json written (<plan>: nominal, first_order, contact_robust); returns
    [(result, data, report)] in that order."""
    OUT.mkdir(exist_ok=True)
    rows = []
    plans = (("nominal", problem.first_order(), "nominal"),
             ("first_order", problem.first_order(), "robust"),
             ("contact_robust", problem, "robust"))
    for name, prob, formulation in plans:
        result = sr.solve(prob, formulation)
        data = result.to_json()
        report = sr.monte_carlo(prob, data, samples=samples, sampling="ellipsoid", seed=0)
        write_text_atomic(OUT / f"{prefix}_{name}.json", dumps_json(data))
        write_text_atomic(OUT / f"{prefix}_{name}_mc.json", dumps_json(report.to_json()))
        rows.append((result, data, report))
    return rows


WIDTH = 16
LEGEND = ("columns: nominal = the paper's baseline plan (c ≥ 0 at the sub-step points);\n"
          "  robust plans by tube: first-order = the paper's tube ρ_c = ‖Π_c D‖ at the sub-step "
          "points (\"tube\": \"ellipsoid\"),\n  contact-robust = the built-ins' default "
          "(docs/contact-robust.md), the plan `sqp-robust solve` gives")


def header(rows, extra=()) -> str:
    """The table's column names: each plan by formulation and tube (plotting.short_plan_label,
    the names the figures use), then ``extra``."""
    names = [sr.plotting.short_plan_label(r[1]) for r in rows] + list(extra)
    return f"{'':24s}" + "".join(f"{name:>{WIDTH}s}" for name in names)


def row(label: str, values, fmt: str) -> str:
    return f"{label:24s}" + "".join(f"{v:>{WIDTH}{fmt}}" for v in values)


def main() -> None:
    rows = solve_and_replay(sr.load_problem("slip_hopper"), "slip", 100)
    results = [r[0] for r in rows]
    reports = [(r[1], r[2]) for r in rows]
    print("\nSLIP hopper, 100 ellipsoid samples (seed 0) — paper Table I: baseline 91, robust "
          "(first-order tube) 12")
    print(LEGEND)
    print(header(rows))
    for label in reports[0][1]["failures"]:
        print(row(label, [rep["failures"].get(label, 0) for _, rep in reports], "d"))
    print(row("total", [rep["failed"] for _, rep in reports], "d"))
    print(row("cost", [r.cost for r in results], ".4f"))
    print(row("status", [r.status for r in results], "s"))
    print(row("iterations", [r.iterations for r in results], "d"))
    print(row("solve time [s]", [r.solve_time_s for r in results], ".3f"))
    print(row("tube coverage", [rep["coverage"] or float("nan") for _, rep in reports], ".3f"))
    write_bytes_atomic(OUT / "slip_table1.png", sr.plotting.render(
        [d for d, _ in reports], [m for _, m in reports]))
    ball = sr.sensitivity_report(sr.load_problem("bouncing_ball"),
                                 [[0.8, 0.95, -0.02], [1.2, 1.05, 0.02]])
    write_bytes_atomic(OUT / "ball_fig2.png", sr.plotting.render(ball))
    names = ball["parameters"]["names"]
    for pert in ball["perturbations"]:
        p = ", ".join(f"{n} {v:g}" for n, v in zip(names, pert["p"]))
        print(f"ball ({p}): max |error| of x, first order {pert['max_error_first_order']:.4f}, "
              f"extended {pert['max_error_extended']:.4f}")
    print(f"\nfigures: {OUT / 'slip_table1.png'}, {OUT / 'ball_fig2.png'}")


if __name__ == "__main__":
    main()
