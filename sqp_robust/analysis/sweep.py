"""Uncertainty and design sweeps: solve nominal and robust at each point, replay each.

A sweep is the Cartesian product of the uncertainty scales (Δp_max, and the initial-state
half-widths if any, multiplied by s) and of the values of each ``--set KEY=V1,V2,…`` field
(a path into the problem JSON such as ``x0[1]`` or ``modes[2].intervals``; only numbers,
only existing fields, never evaluated).  Each point is one task — build the problem, solve
each formulation, replay each plan on the true hybrid system — so the points run in parallel
on the backends of :mod:`sqp_robust.common.parallel`; inside a task the replay is serial.

For each plan the table records cost, status, failures and the failure probability with its
two-sided Clopper–Pearson interval (exact binomial; 95 % unless told otherwise).
"""

from __future__ import annotations

import copy
import itertools
import re
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.statistics import CONFIDENCE, clopper_pearson
from sqp_robust.common.version import SCHEMA_VERSION

DEFAULT_FORMULATIONS = ("nominal", "robust")   # what a sweep solves unless told
_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class SweepError(ValueError):
    """A malformed sweep option; the message is one line naming the option."""


def field_path(key: str) -> list:
    """``modes[2].intervals`` → ['modes', 2, 'intervals']."""
    steps: list = []
    for token in key.split("."):
        match = _TOKEN.match(token)
        if not match:
            raise SweepError(f"--set {key}: {token!r} is not a field name with optional [index]")
        steps.append(match.group(1))
        steps += [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]
    return steps


def set_field(data: dict, key: str, value: float) -> None:
    """Set the existing number at path ``key`` of the problem dict to ``value`` (in place)."""
    path = field_path(key)
    parent, node = None, data
    for step in path:
        ok = (isinstance(node, dict) and isinstance(step, str) and step in node) or \
            (isinstance(node, list) and isinstance(step, int) and step < len(node))
        if not ok:
            raise SweepError(f"--set {key}: the problem has no field {step!r} there")
        parent, node = node, node[step]
    last = path[-1]
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise SweepError(f"--set {key}: the field holds {type(node).__name__}, not a number")
    if isinstance(node, int) and not float(value).is_integer():
        raise SweepError(f"--set {key}: the field is an integer, got {value:g}")
    parent[last] = int(value) if isinstance(node, int) else float(value)
    if len(path) == 3 and path[0] == "modes" and last == "intervals" and value >= 1:
        resample_guess(parent, int(node), int(value))


def resample_guess(mode: dict, old: int, new: int) -> None:
    """A mode's initial guess for ``new`` intervals instead of ``old`` (in place): the input
    rows resampled piecewise constant (new interval j takes the row of the old interval that
    holds its midpoint), δt scaled by old/new so that the guessed mode duration stays."""
    guess = mode.get("initial_guess")
    if not isinstance(guess, dict) or old == new:
        return
    rows = guess.get("u")
    if isinstance(rows, list) and len(rows) == old and all(isinstance(r, list) for r in rows):
        guess["u"] = [list(rows[int((j + 0.5) * old / new)]) for j in range(new)]
    dt = guess.get("dt")
    if isinstance(dt, (int, float)) and not isinstance(dt, bool):
        guess["dt"] = float(dt) * old / new


def scale_uncertainty(data: dict, scale: float) -> None:
    """Multiply Δp_max (and the initial-state half-widths, if any) by ``scale`` (in place)."""
    if scale < 0:
        raise SweepError(f"--scale: scales must be non-negative, got {scale:g}")
    params = data["parameters"]
    params["delta_max"] = [scale * float(d) for d in params["delta_max"]]
    x0_set = data.get("initial_state_uncertainty")
    if isinstance(x0_set, dict) and "delta_max" in x0_set:
        x0_set["delta_max"] = [scale * float(d) for d in x0_set["delta_max"]]


# ---------------------------------------------------------------------------------------
# points

@dataclass(frozen=True)
class SweepTask:
    """One point of a sweep, self-contained (it travels to worker processes or a cluster)."""

    index: int
    model: Optional[ModelRef]        # None: the built-in model named in the problem
    problem: dict                    # the point's problem JSON (already scaled / set)
    scale: float
    settings: tuple                  # ((key, value), …)
    samples: int
    sampling: str = "ellipsoid"
    seed: int = 0
    formulations: tuple = DEFAULT_FORMULATIONS
    confidence: float = CONFIDENCE


def sweep_tasks(problem_json: dict, scales, settings, samples: int, sampling: str = "ellipsoid",
                seed: int = 0, model: Optional[ModelRef] = None,
                formulations=DEFAULT_FORMULATIONS, confidence: float = CONFIDENCE) -> list[SweepTask]:
    """The points of a sweep, validated here (so that a bad field fails before any work)."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.problem.schema import problem_from_dict

    compiled = None if model is None else model.load()
    keys = [key for key, _ in settings]
    twice = next((k for i, k in enumerate(keys) if k in keys[:i]), None)
    if twice is not None:
        raise SweepError(f"--set {twice}: given twice (only one would count); give every "
                         f"value in one --set {twice}=V1,V2,…")
    tasks = []
    for index, (scale, *values) in enumerate(itertools.product(scales, *[v for _, v in settings])):
        data = copy.deepcopy(problem_json)
        scale_uncertainty(data, scale)
        for key, value in zip(keys, values):
            set_field(data, key, value)
        label = ", ".join([f"scale {scale:g}"] + [f"{k}={v:g}" for k, v in zip(keys, values)])
        try:
            problem = problem_from_dict(data, model=compiled, model_origin="the model file")
        except ProblemError as exc:
            raise SweepError(f"point {label}: {exc}") from None
        _check_sampling(problem, samples, sampling, seed)
        tasks.append(SweepTask(index, model, data, float(scale), tuple(zip(keys, values)),
                               samples, sampling, seed, tuple(formulations), confidence))
    return tasks


def _check_sampling(problem, samples: int, sampling: str, seed: int) -> None:
    """The point's samples can be drawn (``grid`` needs n^k of them), as montecarlo checks."""
    from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters

    if sampling != "grid":          # the other samplings take any count
        return
    try:
        sample_parameters(problem.p_nominal, problem.delta_max, samples, sampling, seed)
        sample_initial_states(problem.x0, problem.x0_delta, samples, sampling, seed)
    except ValueError as exc:
        raise SweepError(f"--samples {samples}: {exc}") from None


def _plan_row(problem, formulation: str, task: SweepTask) -> dict:
    """Solve one formulation at the point and replay the plan (serially, in this process)."""
    from sqp_robust.analysis.montecarlo import monte_carlo
    from sqp_robust.solver.api import solve

    result = solve(problem, formulation)
    mc = monte_carlo(problem, result, samples=task.samples, sampling=task.sampling,
                     seed=task.seed, progress=False, max_traces=0)
    lo, hi = clopper_pearson(mc["failed"], mc["samples"], task.confidence)
    return {"status": result.status, "cost": float(result.cost), "tube": problem.tube_json,
            "iterations": int(result.iterations), "solve_time_s": float(result.solve_time_s),
            "failures": mc["failures"], "failed": mc["failed"],
            "failure_probability": mc["failure_rate"], "interval": [lo, hi],
            "coverage": mc["coverage"], "integrator": mc["integrator"],
            "self_check_agree": None if mc["self_check"] is None else mc["self_check"]["agree"],
            "replay_time_s": mc["time_s"]}


def run_point(task: SweepTask) -> dict:
    """The table row of one point (a pure function of the task)."""
    from sqp_robust.problem.schema import problem_from_dict

    start = time.perf_counter()
    compiled = None if task.model is None else task.model.load()
    problem = problem_from_dict(task.problem, model=compiled, model_origin="the model file")
    row = {"index": task.index, "scale": task.scale,
           "set": {key: value for key, value in task.settings}}
    for formulation in task.formulations:
        try:
            row[formulation] = _plan_row(problem, formulation, task)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            row[formulation] = {"status": "error",
                                "message": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    row["time_s"] = time.perf_counter() - start
    return row


def run_sweep(tasks, workers=1, progress=False, on_row=None) -> list[dict]:
    """Every point's row, in point order; the points run as parallel tasks on ``workers``
    (an int, −1, or a map-like callable, as in :func:`sqp_robust.analysis.montecarlo.monte_carlo`).
    ``progress``: the library's convention (:mod:`sqp_robust.common.progress`), one line per
    point; ``on_row(row, total)`` is called with every row as it arrives."""
    from sqp_robust.common.parallel import executor
    from sqp_robust.common.progress import per_item_callback, progress_lines

    on_row = on_row or per_item_callback(progress, "run_sweep", "on_row")
    lines = None if on_row is progress else progress_lines(progress)
    rows = []
    with executor(workers) as mapper:
        for row in mapper(run_point, tasks):
            rows.append(row)
            if on_row is not None:
                on_row(row, len(tasks))
            if lines is not None:
                lines(f"sweep: point {len(rows)}/{len(tasks)} done")
    return rows


def sweep_table(problem_name: str, tasks, rows, elapsed: float) -> dict:
    """The sweep JSON: axes, one row per point, and the settings every point shares."""
    first = tasks[0]
    axes = {"scale": sorted({t.scale for t in tasks})}
    for key, _ in first.settings:
        axes[key] = sorted({dict(t.settings)[key] for t in tasks})
    return {"schema_version": SCHEMA_VERSION, "kind": "sweep", "problem": problem_name, "samples": first.samples,
            "sampling": first.sampling, "seed": first.seed, "confidence": first.confidence,
            "formulations": list(first.formulations), "axes": axes, "points": rows,
            "time_s": elapsed}


def __getattr__(name: str):
    if name == "FORMULATIONS":       # 0.2's name of DEFAULT_FORMULATIONS (removed in 0.4)
        import warnings

        warnings.warn("sqp_robust.analysis.sweep.FORMULATIONS is deprecated (removed in 0.4); "
                      "use DEFAULT_FORMULATIONS", DeprecationWarning, stacklevel=2)
        return DEFAULT_FORMULATIONS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
