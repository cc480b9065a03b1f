"""Every measured number of the README's results, written from one run (never typed by hand).

    python benchmarks/readme_numbers.py --collect   # solve, replay → benchmarks/results/readme_numbers.json
    python benchmarks/readme_numbers.py             # rewrite README.md's blocks from that JSON
    python benchmarks/readme_numbers.py --check     # exit 1 if README.md is not what the JSON gives

A block of README.md sits between ``<!-- numbers:NAME:start -->`` and
``<!-- numbers:NAME:end -->``; its text is ``benchmarks/readme/NAME.md`` with every
``{dotted.key:format}`` filled from the JSON (``{slip.plans.baseline.cost:.3f}``).  The
collection (about 10 minutes on 2 cores) solves the built-in problems and variants with the
public API and replays every plan with ``sr.monte_carlo`` (accurate replay unless a key says
``plan_grid``); solve times are CPU seconds of this run (``time.process_time``), with the
machine's load average recorded next to them.  The paper's and the specification's own
numbers (Tables I and II, REFERENCE-COUNTS.md) are quoted in the templates as quotations.
"""

from __future__ import annotations

import argparse
import json
import os
import string
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import sqp_robust as sr
from sqp_robust.analysis.statistics import clopper_pearson
from sqp_robust.common.io import write_text_atomic
from sqp_robust.problem.description import TubeOptions
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.replays.options import Integrator, IntegratorOptions

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEMPLATES = ROOT / "benchmarks" / "readme"
NUMBERS = ROOT / "benchmarks" / "results" / "readme_numbers.json"
VARIANTS = ROOT / "tests" / "data" / "variants"
SEEDS = (0, 1, 2)
PLAN_GRID = IntegratorOptions(integrator=Integrator.PLAN)
# REFERENCE-COUNTS.md (an independent fixed-step replay), seeds 0 / 1 / 2: quoted, compared
REFERENCE = {"slip": (970, 966, 973), "quadruped": (12, 19, 11), "quad_N6": (55, 57, 59)}


# --- collection --------------------------------------------------------------------------

def solved(problem, formulation: str) -> tuple[object, dict]:
    """The plan and its record; timed on a second solve (the first compiles and caches)."""
    sr.solve(problem, formulation)
    start = time.process_time()
    result = sr.solve(problem, formulation)
    _, dts = result.inputs_and_dts()
    durations = {m.name: float(m.intervals * dt) for m, dt in zip(problem.modes, dts)}
    print(f"  {problem.name} {formulation} ({problem.tube_options.name}): {result.status}, "
          f"cost {result.cost:.6g}, {result.iterations} it", file=sys.stderr, flush=True)
    return result, {"status": result.status, "cost": float(result.cost),
                    "iterations": int(result.iterations),
                    "cpu_s": time.process_time() - start, "durations": durations}


def replayed(problem, result, samples: int, seed: int, options=None, sampling="ellipsoid"):
    mc = sr.monte_carlo(problem, result, samples=samples, seed=seed, progress=False,
                        max_traces=0, options=options, sampling=sampling)
    lo, hi = clopper_pearson(mc.failed, samples)
    return {"failed": int(mc.failed), "samples": samples, "labels": dict(mc.failures),
            "percent": 100.0 * mc.failed / samples, "ci95_percent": [100 * lo, 100 * hi],
            "coverage": mc.coverage}


def plan_record(problem, formulation: str, samples: int, grid: bool = True, checked=None,
                small: int = 0) -> dict:
    """One plan: its solve and its replays at every seed — accurate (``mc``), on the plan
    grid (``plan_grid``), with the checks of ``checked`` (its impacts: ``impacts_checked``),
    and with ``small`` samples (``mc_small``)."""
    result, record = solved(problem, formulation)
    runs = {"mc": (problem, samples, None)}
    if grid:
        runs["plan_grid"] = (problem, samples, PLAN_GRID)
    if checked is not None:
        runs["impacts_checked"] = (checked, samples, None)
    if small:
        runs["mc_small"] = (problem, small, None)
        if grid:
            runs["plan_grid_small"] = (problem, small, PLAN_GRID)
    for key, (p, n, options) in runs.items():
        record[key] = {f"seed{s}": replayed(p, result, n, s, options) for s in SEEDS}
    return record


def slip() -> dict:
    problem = sr.load_problem("slip_hopper")
    paper = problem.first_order()
    plans = {"baseline": plan_record(paper, "nominal", 1000, small=100),
             "first_order": plan_record(paper, "robust", 1000, small=100),
             "contact_robust": plan_record(problem, "robust", 1000, grid=False, small=100),
             "nominal_default_tube": plan_record(problem, "nominal", 1000, grid=False)}
    box = replace(paper, tube="box")
    result, record = solved(box, "robust")
    record["mc_small_box_sampling"] = replayed(box, result, 100, 0, sampling="box")
    return {"plans": plans, "box": record}


def quadruped() -> dict:
    problem = sr.load_problem("planar_quadruped")
    paper = problem.first_order()
    plans = {"baseline": plan_record(paper, "nominal", 625, checked=problem),
             "first_order": plan_record(paper, "robust", 625, checked=problem),
             "contact_robust": plan_record(problem, "robust", 625, checked=problem)}
    variants = {}
    for name in ("quad_N6", "quad_N15"):
        own = sr.load_problem(VARIANTS / f"{name}.json")
        robust = replace(own, tube_options=TubeOptions())
        variants[name] = {"first_order": plan_record(own, "robust", 625, grid=name == "quad_N6"),
                          "contact_robust": plan_record(robust, "robust", 625, grid=False)}
    return {"plans": plans, "variants": variants}


def closed_loop() -> dict:
    open_loop = sr.load_problem("slip_hopper").first_order()     # as slip_closed_loop
    closed = sr.load_problem("slip_closed_loop")
    x0 = {"delta_max": [0.01, 0.1]}     # 1 cm of height, 0.1 m/s at the start
    out = {}
    for name, problem in (("open", open_loop), ("closed", closed)):
        for suffix, p in (("", problem), ("_x0", problem_from_dict(
                {**problem.to_json(), "initial_state_uncertainty": x0}))):
            result, record = solved(p, "robust")
            data = result.to_json()
            record["radius_mean"] = {c["name"]: float(np.mean(c["radius"]))
                                     for c in data["constraints"]}
            record["mc"] = replayed(p, result, 1000, 0)
            out[name + suffix] = record
    return out


def ball() -> dict:
    report = sr.sensitivity_report(sr.load_problem("bouncing_ball"),
                                   [[0.8, 0.95, -0.02], [1.2, 1.05, 0.02]])
    out = {}
    for k, pert in enumerate(report["perturbations"], start=1):
        (lo, hi), = pert["switch_mismatch"]
        out[f"p{k}"] = {"p": pert["p"], "max_error": pert["max_error_by_state"],
                        "near_switch": pert["max_error_near_switch_by_state"],
                        "mismatch": pert["max_error_switch_mismatch_by_state"],
                        "mismatch_ms": 1e3 * (hi - lo)}
    return out


def cold_start() -> dict:
    def slip_guess(u: float):
        data = sr.load_problem("slip_hopper").to_json()
        data["modes"][1]["initial_guess"]["u"] = [u]
        data["name"] = f"slip_u{u:+.0f}"
        return sr.load_problem(data)

    from sqp_robust.model.usermodel import load_model_file
    cases = {"slip_plus": slip_guess(100.0), "slip_minus": slip_guess(-100.0),
             "pogo_cart": sr.load_problem(ROOT / "examples" / "pogo_cart.json",
                                          model=load_model_file(ROOT / "examples" /
                                                                "pogo_cart.py"))}
    for name in ("slip_N30_guess", "quad_N6", "quad_N15", "quad_N6_fixedbounds", "quad_z0.225"):
        cases[name] = sr.load_problem(VARIANTS / f"{name}.json")
    out = {}
    for name, problem in cases.items():
        row = {}
        for label, formulation, strategy in (("nominal", "nominal", "auto"),
                                             ("robust", "robust", "auto"),
                                             ("continuation", "robust", "continuation")):
            result = sr.solve(problem, formulation, strategy=strategy)
            row[label] = {"status": result.status, "iterations": int(result.iterations),
                          "cost": float(result.cost)}
        row["tube"] = problem.tube_options.name
        out[name.replace(".", "_")] = row     # a dotted key cannot be looked up
        print(f"  cold start {name}: {row}", file=sys.stderr, flush=True)
    return out


def collect() -> dict:
    started = time.time()
    numbers = {"load_start": os.getloadavg()[0]}
    for name, part in (("slip", slip), ("quadruped", quadruped), ("closed_loop", closed_loop),
                       ("ball", ball), ("cold_start", cold_start)):
        print(f"{name}:", file=sys.stderr, flush=True)
        numbers[name] = part()
    numbers["load_end"] = os.getloadavg()[0]
    numbers["wall_s"] = time.time() - started
    numbers["version"] = sr.__version__
    return numbers


# --- rendering ---------------------------------------------------------------------------

class DottedFormatter(string.Formatter):
    """``{a.b.c:fmt}`` looks up numbers["a"]["b"]["c"] (lists by index: ``seeds.0``)."""

    def get_field(self, field_name, args, kwargs):
        value = kwargs
        for part in field_name.split("."):
            try:
                value = value[int(part)] if isinstance(value, list) else value[part]
            except (KeyError, IndexError, ValueError) as exc:
                raise KeyError(f"{field_name}: no {part!r}") from exc
        return value, field_name


def render_block(template: str, numbers: dict) -> str:
    return DottedFormatter().vformat(template, (), numbers)


def derived(numbers: dict) -> dict:
    """Numbers the templates print that are sums or lists of the collected ones."""
    def seeds(record, key="mc"):
        return " / ".join(str(record[key][f"seed{s}"]["failed"]) for s in SEEDS)

    def breakdown(record, key="mc"):
        parts = []
        for s in SEEDS:
            rep = record[key][f"seed{s}"]
            labels = [f"{v} {k}" for k, v in rep["labels"].items() if v]
            parts.append(f"{rep['failed']} = {' + '.join(labels)}" if len(labels) > 1
                         else f"{rep['failed']}" + (f" {labels[0].split()[1]}" if labels else ""))
        return ", ".join(parts)

    out = json.loads(json.dumps(numbers))
    for group in ("slip", "quadruped"):
        for plan in out[group]["plans"].values():
            for key in ("mc", "plan_grid", "impacts_checked", "mc_small", "plan_grid_small"):
                if key in plan:
                    plan[f"{key}_seeds"] = seeds(plan, key)
                    plan[f"{key}_breakdown"] = breakdown(plan, key)
    for variant in out["quadruped"]["variants"].values():
        for plan in variant.values():
            for key in ("mc", "plan_grid"):
                if key in plan:
                    plan[f"{key}_seeds"] = seeds(plan, key)
                    plan[f"{key}_breakdown"] = breakdown(plan, key)
    for plan in out["quadruped"]["plans"].values():
        labels = plan["mc"]["seed0"]["labels"]
        plan["other_seed0"] = sum(v for k, v in labels.items()
                                  if k not in ("front_slip", "rear_slip"))
        for k in ("front_slip", "rear_slip"):
            labels.setdefault(k, 0)
    def verdict(record, reference):
        counts = [record["mc"][f"seed{s}"]["failed"] for s in SEEDS]
        return "equal to" if counts == list(reference) else "**not** equal to"

    out["slip"]["reference_verdict"] = verdict(out["slip"]["plans"]["baseline"], REFERENCE["slip"])
    out["quadruped"]["reference_verdict"] = verdict(out["quadruped"]["plans"]["first_order"],
                                                    REFERENCE["quadruped"])
    out["quadruped"]["n6_reference_verdict"] = verdict(
        out["quadruped"]["variants"]["quad_N6"]["first_order"], REFERENCE["quad_N6"])
    odd = [f"{name} {label} {run['status']}" for name, row in out["cold_start"].items()
           for label, run in row.items() if isinstance(run, dict) and run["status"] != "solved"]
    out["cold_start_statuses"] = "all `solved`" if not odd else "not solved: " + ", ".join(odd)
    for plan in out["slip"]["plans"].values():
        for key in ("mc", "mc_small"):
            for rep in plan.get(key, {}).values():
                for k in ("body_ground_contact", "foot_liftoff"):
                    rep["labels"].setdefault(k, 0)
    return out


def reflow(markdown: str, width: int = 96) -> str:
    """Paragraphs refilled to ``width`` (filled-in numbers change line lengths); tables,
    images and headings kept line by line."""
    out = []
    for para in markdown.strip().split("\n\n"):
        if para.lstrip().startswith(("|", "!", "#", "<")):
            out.append(para)
        else:
            out.append(textwrap.fill(" ".join(para.split()), width, break_long_words=False,
                                     break_on_hyphens=False))
    return "\n\n".join(out)


def render_readme(text: str, numbers: dict) -> str:
    values = derived(numbers)
    for path in sorted(TEMPLATES.glob("*.md")):
        start, end = f"<!-- numbers:{path.stem}:start -->", f"<!-- numbers:{path.stem}:end -->"
        if start not in text or end not in text:
            raise SystemExit(f"README.md: no block {start} … {end}")
        head, rest = text.split(start, 1)
        _, tail = rest.split(end, 1)
        body = reflow(render_block(path.read_text(), values))
        text = f"{head}{start}\n{body.rstrip()}\n{end}{tail}"
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--collect", action="store_true", help="solve and replay (minutes)")
    parser.add_argument("--check", action="store_true", help="exit 1 if README.md is stale")
    parser.add_argument("--numbers", type=Path, default=NUMBERS)
    args = parser.parse_args(argv)
    if args.collect:
        write_text_atomic(args.numbers, json.dumps(collect(), indent=1) + "\n")
        print(f"wrote {args.numbers}", file=sys.stderr)
    numbers = json.loads(args.numbers.read_text())
    text = README.read_text()
    rendered = render_readme(text, numbers)
    if args.check:
        if rendered != text:
            print("README.md is stale: run python benchmarks/readme_numbers.py", file=sys.stderr)
            return 1
        return 0
    if rendered != text:
        write_text_atomic(README, rendered)
        print("README.md rewritten", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
