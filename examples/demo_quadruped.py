"""The planar quadruped landing of the paper's Table II: nominal vs robust, 625 replays.

Part of `make demo`; writes out/quadruped_{nominal,robust}.json and _mc.json,
out/quadruped_fig5.png (contact forces and friction margins with tubes and replays) and
out/quadruped_snapshots.png (stick-figure strip).
"""

from demo import HEADER, OUT, solve_and_replay      # examples/ is the script's directory

import sqp_robust as sr
from sqp_robust.common.io import write_bytes_atomic
from sqp_robust.plotting.touchdown import touchdown_figure

PAPER = {"front_liftoff": 181, "rear_liftoff": 6, "front_slip": 333, "rear_slip": 96}


def main() -> None:
    rows = solve_and_replay(sr.load_problem("planar_quadruped"), "quadruped", 625)
    print("\nPlanar quadruped, 625 ellipsoid samples (seed 0) — paper Table II: "
          "baseline 616 (98.6 %), robust 12 (1.9 %)")
    print(HEADER + f"{'paper base':>12s}")
    for label in rows[0][2]["failures"]:
        print(f"{label:24s}" + "".join(f"{r[2]['failures'].get(label, 0):12d}" for r in rows)
              + f"{PAPER.get(label, 0):12d}")
    print(f"{'total':24s}" + "".join(f"{r[2]['failed']:12d}" for r in rows) + f"{616:12d}")
    print(f"{'cost':24s}" + "".join(f"{r[0].cost:12.4f}" for r in rows))
    print(f"{'iterations':24s}" + "".join(f"{r[0].iterations:12d}" for r in rows))
    print(f"{'solve time [s]':24s}" + "".join(f"{r[0].solve_time_s:12.2f}" for r in rows))
    durations = [[m["dt"] * len(m["u"]) for m in r[1]["modes"]] for r in rows]
    print(f"{'durations [s]':24s}" + "".join(f"{'/'.join(f'{d:.3f}' for d in ds):>24s}"
                                             for ds in durations))
    write_bytes_atomic(OUT / "quadruped_fig5.png",
                       sr.plotting.render([r[1] for r in rows[:2]], [r[2] for r in rows[:2]]))
    write_bytes_atomic(OUT / "quadruped_snapshots.png",
                       sr.plotting.quadruped_snapshots([r[1] for r in rows[:2]]))
    contact = rows[2][0]
    write_bytes_atomic(OUT / "quadruped_touchdowns.png",
                       touchdown_figure(contact.problem, contact.z, samples=40))
    print(f"figures: {OUT / 'quadruped_fig5.png'}, {OUT / 'quadruped_snapshots.png'}, "
          f"{OUT / 'quadruped_touchdowns.png'}")


if __name__ == "__main__":
    main()
