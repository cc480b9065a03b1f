"""What the touchdown zoom draws (:func:`sqp_robust.plotting.touchdown_figure`), computed here.

Per planned switch j: the switch time τ and its window τ ± ρ_τ (eq. 15); per robust
constraint on either side of it (the constraints of the post-event mode, and those of the
ante-event mode other than its guard — the NLP's own choice, :func:`sqp_robust.solver.nlp.
row_context`): the planned value c and its radius ρ at the plan's sub-step points, at the
problem's own between points (``tube.between_points``), and on the extended branch
(eqs. 18–20: post branch before τ, ante branch after it) as a dense curve out to 3 ρ_τ
(``BRANCH_FRACTIONS``); and replayed trials of the true hybrid system (a fine fixed-step replay
recorded at every fine step).  The rows are those of the plan's NLP
(:func:`~sqp_robust.solver.nlp.evaluate_plan`, robust formulation), so the figure shows what
the solver imposed, not a copy of it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.outcome import Replay
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.solver.nlp import evaluate_plan, row_context
from sqp_robust.tubes.continuous import evaluate_check_points, switch_time_tube, window_points
from sqp_robust.tubes.path import PathConstraint

# the drawn extended branch: at these fractions of ρ_τ past the planned switch (a curve)
BRANCH_FRACTIONS = np.linspace(0.02, 3.0, 60)


@dataclass(frozen=True)
class SwitchWindow:
    """Planned switch j (mode index j → j + 1): its time τ, ρ_τ (eq. 15), and the length of
    one RK4 sub-step of the post-event mode."""

    index: int
    tau: float
    rho_tau: float
    post_substep: float


@dataclass(frozen=True)
class Panel:
    """One constraint ``name`` of planned mode index ``mode_index`` around switch ``switch``:
    the plan's rows at its sub-step points (``plan``) and between points (``between``, None
    for a tube without them), and the extended branch (``branch``)."""

    switch: int
    mode_index: int
    name: str
    plan: PathConstraint
    between: PathConstraint | None
    branch: PathConstraint


@dataclass(frozen=True)
class TouchdownZoom:
    """Everything the touchdown figure draws of one plan: ``switches`` (one
    :class:`SwitchWindow` each), ``panels`` (post-event mode first, then ante, switch by
    switch), ``replay`` (``samples`` trials recorded at every fine step), the planned mode
    names and the constraint units."""

    problem: str
    modes: tuple[str, ...]
    switches: tuple[SwitchWindow, ...]
    panels: tuple[Panel, ...]
    replay: Replay
    samples: int
    units: dict


def _panel_keys(windows) -> list[tuple[int, int, str]]:
    """(switch j, mode index, constraint name) of every panel: post-mode, then ante-mode."""
    out = []
    for j, (ante, post) in enumerate(windows):
        out += [(j, j + 1, c) for c in post] + [(j, j, c) for c in ante]
    return out


def touchdown_zoom(problem: Problem, z: np.ndarray, samples: int = 40, seed: int = 0,
                   fine: int = 16) -> TouchdownZoom:
    """The touchdown zoom of the plan ``z`` of ``problem``: its robust rows from the NLP, the
    extended branches, and ``samples`` replayed trials (ellipsoid, ``seed``) at ``fine``
    replay steps per plan sub-step."""
    from sqp_robust.models import units_of

    planned = evaluate_plan(problem, "robust", z)
    problem, traj = planned.problem, planned.trajectory
    model = problem.compiled_model()
    layout = plan_layout(problem)
    _, unc = uncertainty_of(problem, model)
    # the windows the NLP checks, also for a tube that does not impose them (first order)
    windows = row_context(dataclasses.replace(problem, tube_options=dataclasses.replace(
        problem.tube_options, event_timing=True)), "robust").windows
    rows = {(c.kind, c.mode_index, c.name): c for c in planned.constraints}
    panels = []
    for j, i, name in _panel_keys(windows):
        ante, post, _ = window_points(model, traj, j, unc, BRANCH_FRACTIONS)
        (branch,) = evaluate_check_points(model, traj, post if i == j + 1 else ante, [name], unc)
        panels.append(Panel(j, i, name, rows[("constraint", i, name)],
                            rows.get(("between", i, name)), branch))
    switches = tuple(SwitchWindow(j, float(traj.modes[j].t[-1, -1]),
                                  float(switch_time_tube(model, traj, j, unc)[1]),
                                  float(traj.modes[j + 1].dt / layout.substeps))
                     for j in range(len(windows)))
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * fine)
    rep = replay(model, plan, sample_parameters(problem.p_nominal, problem.delta_max, samples,
                                                "ellipsoid", seed),
                 record=True, options=IntegratorOptions.rk4_grid())
    return TouchdownZoom(problem.name, tuple(layout.modes), switches, tuple(panels), rep,
                         samples, units_of(model))
