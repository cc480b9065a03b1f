"""The planar quadruped landing of the paper's Table II: nominal vs robust, 625 replays.

Part of `make demo`; writes out/quadruped_{nominal,first_order,contact_robust}.json and
_mc.json, out/quadruped_fig5.png (contact forces and friction margins with tubes and replays:
the nominal, the first-order robust and the contact-robust plan that `sqp-robust solve
planar_quadruped` gives), out/quadruped_snapshots.png (stick-figure strips of the three) and
out/quadruped_touchdowns.png (the contact-robust plan around each touchdown, named in its
title).
"""

from demo import LEGEND, OUT, header, row, solve_and_replay  # examples/: the script's directory

import sqp_robust as sr
from sqp_robust.common.io import write_bytes_atomic
from sqp_robust.plotting.touchdown import touchdown_figure

PAPER = {"front_liftoff": 181, "rear_liftoff": 6, "front_slip": 333, "rear_slip": 96}


def main() -> None:
    rows = solve_and_replay(sr.load_problem("planar_quadruped"), "quadruped", 625)
    print("\nPlanar quadruped, 625 ellipsoid samples (seed 0) — paper Table II: "
          "baseline 616 (98.6 %), robust (first-order tube) 12 (1.9 %)")
    print(LEGEND)
    print(header(rows, ["paper baseline"]))
    for label in rows[0][2]["failures"]:
        print(row(label, [r[2]["failures"].get(label, 0) for r in rows] + [PAPER.get(label, 0)],
                  "d"))
    print(row("total", [r[2]["failed"] for r in rows] + [616], "d"))
    print(row("cost", [r[0].cost for r in rows], ".4f"))
    print(row("iterations", [r[0].iterations for r in rows], "d"))
    print(row("solve time [s]", [r[0].solve_time_s for r in rows], ".2f"))
    durations = [[m["dt"] * len(m["u"]) for m in r[1]["modes"]] for r in rows]
    print(row("durations [ms]", ["/".join(f"{1e3 * d:.0f}" for d in ds) for ds in durations],
              "s"))
    write_bytes_atomic(OUT / "quadruped_fig5.png",
                       sr.plotting.render([r[1] for r in rows], [r[2] for r in rows]))
    write_bytes_atomic(OUT / "quadruped_snapshots.png",
                       sr.plotting.quadruped_snapshots([r[1] for r in rows]))
    contact, contact_json = rows[2][0], rows[2][1]
    write_bytes_atomic(OUT / "quadruped_touchdowns.png",
                       touchdown_figure(contact.problem, contact.z, samples=40,
                                        plan_name=sr.plotting.plan_label(contact_json)))
    print(f"figures: {OUT / 'quadruped_fig5.png'}, {OUT / 'quadruped_snapshots.png'}, "
          f"{OUT / 'quadruped_touchdowns.png'}")


if __name__ == "__main__":
    main()
