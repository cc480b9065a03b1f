"""The constraints around each touchdown of a plan, zoomed: plan, tubes, check points inside
sub-steps, the event-timing window τ ± ρ_τ, the extended branches and replays (issue 12).

    python examples/touchdown_figure.py RESULT.json [-o touchdowns.png] [--samples 40]
"""

import argparse
import json
from pathlib import Path

from sqp_robust.results.solve_result import SolveResult
from sqp_robust.plotting.touchdown import touchdown_figure


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("result")
    parser.add_argument("-o", "--out", default="touchdowns.png")
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    result = SolveResult.from_json(json.loads(Path(args.result).read_text()))
    png = touchdown_figure(result.problem, result.z, args.samples, args.seed)
    Path(args.out).write_bytes(png)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
