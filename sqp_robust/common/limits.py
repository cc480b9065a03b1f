"""Size limits checked before the work starts: a solve or a plot that would take hours or
gigabytes is refused with its estimate (and the CLI's ``--force`` to run it anyway).

The solve limit is about 8× the largest built-in problem (the robust quadruped, 1.3 × 10⁶ work
units per SQP iteration; 1000 substeps on the SLIP, 5.8 × 10⁶, took 169 s); a 300-panel plot
was 880 × 79 464 px and took 6 min 41 s.
"""

from __future__ import annotations

import math

# One SQP iteration simulates every sub-step with the second-order sensitivities ∂Θ/∂z
# (Θ = [Π | Ψ], eqs. 13-15): work ∝ points × n_x × (1 + n_θ) × n_z.
MAX_SOLVE_WORK = 1e7
MAX_SOLVE_POINTS = 20_000     # simulated sub-step points per iteration
MAX_PLOT_PANELS = 40
MAX_PLOT_POINTS = 2_000_000


class LimitError(ValueError):
    """A solve or plot above its size limit; the message is one line with the estimate."""


def solve_work(problem, formulation: str) -> tuple[float, str]:
    """The work of one SQP iteration and how it is made up (for the message)."""
    model = problem.compiled_model()
    intervals = sum(m.intervals for m in problem.modes)
    points = intervals * (problem.substeps + 1)
    n_z = intervals * model.n_u + len(problem.modes)
    n_theta = 0 if formulation == "nominal" else \
        model.n_p + (model.n_x if problem.x0_delta is not None else 0)
    work = float(points) * model.n_x * (1 + n_theta) * n_z
    return work, (f"{intervals} intervals × {problem.substeps + 1} points × {model.n_x} states "
                  f"× {1 + n_theta} sensitivity directions × {n_z} decision variables")


def check_solve_size(problem, formulation: str) -> None:
    work, parts = solve_work(problem, formulation)
    points = sum(m.intervals for m in problem.modes) * (problem.substeps + 1)
    if work > MAX_SOLVE_WORK or points > MAX_SOLVE_POINTS:
        raise LimitError(f"the plan is large: {parts} = {work:.3g} per SQP iteration (limits "
                         f"{MAX_SOLVE_WORK:.0e} and {MAX_SOLVE_POINTS} points, about 8× the "
                         "largest built-in problem); a solve may take hours — use fewer "
                         "intervals or substeps, or pass --force")


def _length(value) -> int:
    return len(value) if isinstance(value, list) else 0


def _result_size(result: dict) -> tuple[set, int]:
    """Constraint panel names and points drawn for one solve result."""
    names, points = set(), 0
    for c in result.get("constraints") or []:
        if isinstance(c, dict):
            names.add(str(c.get("name")))
            points += 3 * _length(c.get("value"))
    for mode in result.get("modes") or []:
        if isinstance(mode, dict):
            u = mode.get("u")
            points += _length(u) * (_length(u[0]) if _length(u) else 0)
    for tube in result.get("input_tubes") or []:
        if isinstance(tube, dict):
            points += 3 * _length(tube.get("value"))
    return names, points


def _montecarlo_points(report: dict) -> int:
    points = 0
    for trial in report.get("trials") or []:
        for mode in (trial.get("modes") or []) if isinstance(trial, dict) else []:
            if isinstance(mode, dict) and isinstance(mode.get("constraints"), dict):
                points += sum(_length(v) for v in mode["constraints"].values())
    return points


def plot_size(data: list[dict], montecarlo: list[dict]) -> tuple[int, int]:
    """(panels, points) of the figure of ``data`` (one sensitivity report or solve results)."""
    if len(data) == 1 and data[0].get("kind") == "sensitivity":
        report = data[0]
        n_state = _length(report.get("states"))
        curves = 1 + 3 * _length(report.get("perturbations"))
        return n_state, n_state * curves * _length(report.get("t"))
    names, points = set(), 0
    for result in data:
        more, count = _result_size(result)
        names |= more
        points += count
    n_u = 0
    modes = data[0].get("modes") or []
    if modes and isinstance(modes[0], dict) and _length(modes[0].get("u")):
        n_u = _length(modes[0]["u"][0])
    points += sum(_montecarlo_points(report) for report in montecarlo)
    return n_u + len(names), points


def check_plot_size(data: list[dict], montecarlo: list[dict]) -> None:
    panels, points = plot_size(data, montecarlo)
    if panels > MAX_PLOT_PANELS:
        raise LimitError(f"the figure would have {panels} panels (limit {MAX_PLOT_PANELS}; "
                         f"about {math.ceil(panels * 264):d} px tall); plot fewer constraints, "
                         "or pass --force")
    if points > MAX_PLOT_POINTS:
        raise LimitError(f"the figure would draw {points:.3g} points (limit "
                         f"{MAX_PLOT_POINTS:.0e}); plot fewer results or Monte Carlo trials, "
                         "or pass --force")
