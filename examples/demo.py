"""`make demo`: the SLIP hopper of the paper's Table I replayed 100 times, by tube: no tube
(the nominal plan), the paper's first-order tube, the contact-robust tube (the default).

Writes out/slip_{nominal,robust,contact_robust}.json, the Monte Carlo reports,
out/slip_table1.png (Figs. 3–4) and the bouncing-ball Fig. 2 (out/ball_fig2.png); prints a
Table I-style comparison whose columns name the tube.
"""

from pathlib import Path

import sqp_robust as sr
from sqp_robust.common.io import dumps_json, write_bytes_atomic, write_text_atomic

OUT = Path("out")


def solve_and_replay(problem, prefix: str, samples: int):
    """The nominal plan (no tube), the robust plan with the paper's first-order tube and with
    the contact-robust tube (the problem's own, docs/contact-robust.md), each replayed on the same
    samples (ellipsoid, seed 0), with out/<prefix>_<plan>.json and _mc.json written; returns
    [(result, data, report)] in that order."""
    OUT.mkdir(exist_ok=True)
    rows = []
    plans = (("nominal", problem.first_order(), "nominal"),
             ("robust", problem.first_order(), "robust"),
             ("contact_robust", problem, "robust"))
    for name, prob, formulation in plans:
        result = sr.solve(prob, formulation)
        data = result.to_json()
        report = sr.monte_carlo(prob, data, samples=samples, sampling="ellipsoid", seed=0)
        write_text_atomic(OUT / f"{prefix}_{name}.json", dumps_json(data))
        write_text_atomic(OUT / f"{prefix}_{name}_mc.json", dumps_json(report.to_json()))
        rows.append((result, data, report))
    return rows


# the columns by tube: the nominal plan (none), the paper's (eqs. 6–7), the default
HEADER = f"{'':24s}{'no tube':>15s}{'first-order':>15s}{'contact-robust':>15s}"
WIDTH = 15


def main() -> None:
    rows = solve_and_replay(sr.load_problem("slip_hopper"), "slip", 100)
    results = [r[0] for r in rows]
    reports = [(r[1], r[2]) for r in rows]
    print("\nSLIP hopper, 100 ellipsoid samples (seed 0) — paper Table I: nominal (no tube) 91, "
          "first-order tube 12")
    print(HEADER)
    labels = list(reports[0][1]["failures"])
    for label in labels:
        print(f"{label:24s}" + "".join(f"{rep['failures'].get(label, 0):{WIDTH}d}"
                                        for _, rep in reports))
    print(f"{'total':24s}" + "".join(f"{rep['failed']:{WIDTH}d}" for _, rep in reports))
    print(f"{'cost':24s}" + "".join(f"{r.cost:{WIDTH}.4f}" for r in results))
    print(f"{'status':24s}" + "".join(f"{r.status:>{WIDTH}s}" for r in results))
    print(f"{'iterations':24s}" + "".join(f"{r.iterations:{WIDTH}d}" for r in results))
    print(f"{'solve time [s]':24s}" + "".join(f"{r.solve_time_s:{WIDTH}.3f}" for r in results))
    print(f"{'tube coverage':24s}" + "".join(f"{rep['coverage'] or float('nan'):{WIDTH}.3f}"
                                            for _, rep in reports))
    write_bytes_atomic(OUT / "slip_table1.png", sr.plotting.render(
        [d for d, _ in reports[:2]], [m for _, m in reports[:2]]))
    ball = sr.sensitivity_report(sr.load_problem("bouncing_ball"),
                                 [[0.8, 0.95, -0.02], [1.2, 1.05, 0.02]])
    write_bytes_atomic(OUT / "ball_fig2.png", sr.plotting.render(ball))
    for pert in ball["perturbations"]:
        print(f"ball p = {pert['p']}: max |error| first order {pert['max_error_first_order']:.4f},"
              f" extended {pert['max_error_extended']:.4f}")
    print(f"\nfigures: {OUT / 'slip_table1.png'}, {OUT / 'ball_fig2.png'}")


if __name__ == "__main__":
    main()
