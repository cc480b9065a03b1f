"""The constraints around each planned touchdown, zoomed (issue 12, part 5).

Per switch j and per robust constraint of the post-event mode (and of the ante-event mode,
other than its guard): the planned value c and its tube c − ρ at the plan's sub-step points
and at the check points inside sub-steps; the event-timing window τ ± ρ_τ (eq. 15); the
extended branches (eqs. 18–20) with their tubes (post branch before τ, ante branch after);
and replayed trials of the true hybrid system (a fine fixed-step replay recorded at every
fine step, drawn only where the trial is in that mode).
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.plotting.common import (
    FONT,
    LABEL_FONT,
    page_size,
    png,
    pyplot,
    style_axes,
    with_unit,
)
from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.tubes.continuous import (
    continuous_constraints,
    evaluate_check_points,
    switch_time_tube,
    window_constraints,
    window_points,
)
from sqp_robust.tubes.path import evaluate_path_constraints


def _panels(problem, windows):
    """(switch j, mode index, constraint name) of every panel: post-mode, then ante-mode."""
    out = []
    for j, (ante, post) in enumerate(windows):
        out += [(j, j + 1, c) for c in post] + [(j, j, c) for c in ante]
    return out


GRID_COLUMNS = 4           # panels per row of the grid
PANEL_WIDTH = 2.6          # in
PANEL_HEIGHT = 1.9         # in


def _legend_handles() -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [Patch(color="tab:orange", alpha=0.15, label="switch-time window τ ± ρ_τ (eq. 15)"),
            Line2D([], [], color="k", lw=0.6, ls=":", label="planned switch τ"),
            Line2D([], [], color="0.55", lw=0.5, label="replays (fine fixed-step, in that mode)"),
            Line2D([], [], color="tab:blue", marker="o", ms=3, lw=1,
                   label="plan c at its RK4 sub-step points"),
            Line2D([], [], color="tab:blue", marker="v", ms=3, lw=0,
                   label="plan c − ρ there (the imposed margin)"),
            Line2D([], [], color="tab:cyan", marker=".", ms=4, lw=0,
                   label="c − ρ at the check points inside sub-steps"),
            Line2D([], [], color="tab:purple", ls="--", lw=1.2,
                   label="extended branch c (post: eq. 18, before τ; ante: after τ)"),
            Patch(color="tab:purple", alpha=0.15, label="its tube"),
            Line2D([], [], color="r", lw=0.6, label="c = 0")]


def touchdown_figure(problem, z: np.ndarray, samples: int = 40, seed: int = 0,
                     fine: int = 16, span: Optional[float] = None,
                     plan_name: Optional[str] = None) -> bytes:
    """PNG of the constraints around each touchdown of the plan z of ``problem``: a grid of
    panels (switch by switch, post-event mode first), time in ms from the planned switch,
    each constraint with its unit, one legend below.

    ``samples`` replayed trials (ellipsoid, ``seed``) at ``fine`` replay steps per plan
    sub-step; ``span``: the zoom half-width in s (default: 1.5 sub-steps of the post mode
    or 3 ρ_τ, whichever is larger); ``plan_name``: what the plan is, for the title (e.g.
    ``plotting.plan_label`` of its result: "robust, contact-robust tube").
    """
    from sqp_robust.models import units_of

    model = problem.compiled_model()
    layout = plan_layout(problem)
    spec, unc = uncertainty_of(problem, model)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=spec)
    robust = [(c.mode, c.name) for c in problem.constraints if c.robust]
    y_ref = model.stack(problem.x0, problem.modes[0].guess_u[0], problem.p_nominal, 0.0)
    windows = window_constraints(model, layout.modes, robust, y_ref)
    plan_rows = {(c.mode_index, c.name): c for c in
                 evaluate_path_constraints(model, traj, robust, unc)}
    between = {m: [c for mm, c in robust if mm == m] for m in layout.modes}
    inside = {(c.mode_index, c.name): c for c in continuous_constraints(
        model, traj, between, (), unc, (0.25, 0.5, 0.75))}
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * fine)
    rep = replay(model, plan, sample_parameters(problem.p_nominal, problem.delta_max, samples,
                                                "ellipsoid", seed), record=True, options=IntegratorOptions.plan_grid())
    panels = _panels(problem, windows)
    by_switch = [[p for p in panels if p[0] == j] for j in range(len(windows))]
    by_switch = [group for group in by_switch if group]
    cols = min(GRID_COLUMNS, max(len(group) for group in by_switch))
    heights = [-(-len(group) // cols) for group in by_switch]
    fig = pyplot().figure(figsize=page_size(sum(heights), PANEL_HEIGHT, PANEL_WIDTH * cols,
                                            1.3 + 0.3 * len(heights)), layout="constrained")
    parts = fig.subfigures(len(by_switch), 1, height_ratios=heights, squeeze=False)[:, 0]
    units = units_of(model)
    for part, group, rows in zip(parts, by_switch, heights):
        axes = part.subplots(rows, cols, squeeze=False)
        j = group[0][0]
        tau = traj.modes[j].t[-1, -1]
        _, rho_tau, _, _ = switch_time_tube(model, traj, j, unc)
        part.suptitle(f"switch {layout.modes[j]} → {layout.modes[j + 1]}: τ = {tau:.4f} s, "
                      f"ρ_τ = {1e3 * rho_tau:.2f} ms", fontsize=LABEL_FONT)
        for ax, (j, i, name) in zip(axes.flat, group):
            _panel(ax, model, traj, layout, rep, plan_rows, inside, unc, (j, i, name), samples,
                   span)
            ax.set_title(f"{name} — {layout.modes[i]}", fontsize=FONT)
            ax.set_ylabel(with_unit(name, units.get(name)))
        for ax in list(axes.flat)[len(group):]:
            ax.set_visible(False)
        style_axes(axes.flat)
    fig.legend(handles=_legend_handles(), loc="outside lower center", ncol=3, fontsize=FONT,
               frameon=False)
    which = f", {plan_name} plan" if plan_name else ""
    fig.suptitle(f"{problem.name}{which}: the constraints around each planned switch",
                 fontsize=10)
    return png(fig)


def _panel(ax, model, traj, layout, rep, plan_rows, inside, unc, key, samples, span) -> None:
    """One zoomed panel: switch j, mode index i, constraint ``name``; time in ms from τ."""
    j, i, name = key
    tau = traj.modes[j].t[-1, -1]
    _, rho_tau, _, _ = switch_time_tube(model, traj, j, unc)
    half = span or max(1.5 * traj.modes[j + 1].dt / layout.substeps, 3 * rho_tau)

    def ms(t):
        return 1e3 * (np.asarray(t) - tau)

    ax.axvspan(ms(tau - rho_tau), ms(tau + rho_tau), color="tab:orange", alpha=0.15)
    ax.axvline(0.0, color="k", lw=0.6, ls=":")
    rec = rep.modes[i]
    if name in rec.constraint_names:
        k = rec.constraint_names.index(name)
        t = ms(rec.t.reshape(-1))
        for b in range(samples):
            v = np.where(rec.in_mode[b].reshape(-1), rec.constraints[b, ..., k].reshape(-1),
                         np.nan)
            ax.plot(t, v, color="0.55", lw=0.5)
    c = plan_rows[(i, name)]
    ax.plot(ms(c.t), c.value, "o-", color="tab:blue", ms=3, lw=1)
    ax.plot(ms(c.t), c.value - c.radius, "v", color="tab:blue", ms=3)
    cb = inside.get((i, name))
    if cb is not None:
        ax.plot(ms(cb.t), cb.value - cb.radius, ".", color="tab:cyan", ms=3)
    ante, post, _ = window_points(model, traj, j, unc, np.linspace(0.02, 3.0, 60))
    (e,) = evaluate_check_points(model, traj, post if i == j + 1 else ante, [name], unc)
    ax.plot(ms(e.t), e.value, "--", color="tab:purple", lw=1.2)
    ax.fill_between(ms(e.t), e.value - e.radius, e.value + e.radius, color="tab:purple",
                    alpha=0.15)
    ax.axhline(0.0, color="r", lw=0.6)
    ax.set_xlim(-1e3 * half, 1e3 * half)
    ax.set_xlabel("t − τ [ms]")
    _autoscale(ax, -1e3 * half, 1e3 * half)


def _autoscale(ax, lo, hi):
    """y-limits from the data inside the zoom window only."""
    ys = []
    for line in ax.get_lines():
        x, y = (np.asarray(a, dtype=float) for a in line.get_data())
        if x.size == y.size and x.size > 1:
            sel = (x >= lo) & (x <= hi) & np.isfinite(y)
            ys.append(y[sel])
    ys = np.concatenate(ys) if ys else np.zeros(1)
    if ys.size:
        pad = 0.1 * (ys.max() - ys.min() + 1e-9)
        ax.set_ylim(min(ys.min(), 0.0) - pad, ys.max() + pad)
