"""Write the README's performance table from a benchmark JSON (never typed by hand)::

    python benchmarks/compare_ipopt.py            # → out/compare_ipopt.json
    cp out/compare_ipopt.json benchmarks/results/ # the run the README shows, kept in git
    python benchmarks/readme_table.py             # rewrites README.md between the markers
    python benchmarks/readme_table.py --check     # exit 1 if README.md is not what the JSON gives

The table sits between ``<!-- perf-table:start -->`` and ``<!-- perf-table:end -->``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sqp_robust.common.io import write_text_atomic  # noqa: E402

START, END = "<!-- perf-table:start -->", "<!-- perf-table:end -->"
NAMES = {"slip_hopper": "SLIP", "planar_quadruped": "quadruped"}


def _ratio(speedup: float) -> str:
    return f"**{speedup:.1f}× faster**" if speedup >= 1 else f"Ipopt {1 / speedup:.1f}× faster"


def table(report: dict) -> str:
    """The Markdown table (and its provenance line) for ``report``."""
    lines = ["| problem | plan | ours (forward Π + DAQP SQP) | Ipopt (Π as variables) | ratio | "
             "cost ours / Ipopt | MC failures ours / Ipopt |",
             "|---|---|---:|---:|---:|---|---|"]
    for prob in report["problems"]:
        for plan_name, plan in prob["plans"].items():
            ours, ip = plan["ours"], plan["ipopt"]
            mo, mi = ours["montecarlo"], ip["montecarlo"]
            lines.append(
                f"| {NAMES.get(prob['problem'], prob['problem'])} | {plan_name} | "
                f"{ours['time']['median_s']:.3g} s, {ours['iterations']} it | "
                f"{ip['time']['median_s']:.3g} s, {ip['iterations']} it | "
                f"{_ratio(plan['speedup_median'])} | {ours['cost']:.6g} / {ip['cost']:.6g} | "
                f"{mo['failed']} / {mi['failed']} of {mo['samples']} |")
    jit = report.get("jit", {})
    note = [f"Kernels: {jit.get('kernels', 'numpy')}; medians of "
            + ", ".join(f"{NAMES.get(p['problem'], p['problem'])} {p['repeats']}"
                        for p in report["problems"]) + " alternating repetitions."]
    for key in ("cold", "cached"):
        if key in jit:
            total = jit[key].get("process_s", 0.0)
            note.append(f"JIT {key} (fresh process, excluded above): {total:.1f} s.")
    loads = [report.get(k) for k in ("load_average_start", "load_average_end")]
    if all(loads):
        note.append(f"Machine load (1-min average) {loads[0][0]:.1f} at the start, "
                    f"{loads[1][0]:.1f} at the end.")
    sizes = []
    for prob in report["problems"]:
        plan = prob["plans"]["robust"]
        ours, ip = plan["ours"], plan["ipopt"]
        sizes.append(f"{NAMES.get(prob['problem'], prob['problem'])}: ours "
                     f"{ours['decision_variables']} decision variables, the paper's formulation "
                     f"{ip['decision_variables']} × {ip['constraints']}, Ipopt "
                     f"{ip['time']['median_s'] / ip['iterations']:.3g} s per robust iteration")
    return "\n".join(lines + ["", " ".join(note), "", "NLP sizes (robust plans): "
                              + "; ".join(sizes) + "."])


def render(readme: str, report: dict) -> str:
    if START not in readme or END not in readme:
        raise SystemExit(f"README.md has no {START} … {END} block")
    head, rest = readme.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{table(report)}\n{END}{tail}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", nargs="+", default=["benchmarks/results/compare_ipopt.json"],
                        help="one or more compare_ipopt reports (their problems in order)")
    parser.add_argument("--readme", default="README.md")
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    reports = [json.loads(Path(name).read_text()) for name in args.json]
    report = {**reports[0], "problems": [p for r in reports for p in r["problems"]]}
    path = Path(args.readme)
    text = path.read_text()
    new = render(text, report)
    if args.check:
        return 0 if new == text else 1
    if new != text:
        write_text_atomic(path, new)
    print(f"readme_table: {path} {'updated' if new != text else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
