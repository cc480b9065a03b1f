"""The constraints around each planned touchdown, zoomed: drawn here, computed in
:func:`sqp_robust.analysis.touchdown.touchdown_zoom` (the plan's own NLP rows, the extended
branches, replayed trials).

Per switch j and per robust constraint of the post-event mode (and of the ante-event mode,
other than its guard): the planned value c and its tube c − ρ at the plan's sub-step points
and at the problem's between points; the event-timing window τ ± ρ_τ (eq. 15); the extended
branches (eqs. 18–20) with their tubes (post branch before τ, ante branch after); and
replayed trials of the true hybrid system (a fine fixed-step replay recorded at every fine
step, drawn only where the trial is in that mode).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.analysis.touchdown import Panel, SwitchWindow, TouchdownZoom, touchdown_zoom
from sqp_robust.plotting.common import (
    FONT,
    LABEL_FONT,
    page_size,
    png,
    pyplot,
    style_axes,
    with_unit,
)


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
                   label="c − ρ at the between points inside sub-steps"),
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
    return png(zoom_figure(touchdown_zoom(problem, z, samples, seed, fine), span, plan_name))


def zoom_figure(zoom: TouchdownZoom, span: Optional[float] = None,
                plan_name: Optional[str] = None):
    """The figure of a computed :class:`~sqp_robust.analysis.touchdown.TouchdownZoom`."""
    by_switch = [[p for p in zoom.panels if p.switch == w.index] for w in zoom.switches]
    by_switch = [group for group in by_switch if group]
    cols = min(GRID_COLUMNS, max(len(group) for group in by_switch))
    heights = [-(-len(group) // cols) for group in by_switch]
    fig = pyplot().figure(figsize=page_size(sum(heights), PANEL_HEIGHT, PANEL_WIDTH * cols,
                                            1.3 + 0.3 * len(heights)), layout="constrained")
    parts = fig.subfigures(len(by_switch), 1, height_ratios=heights, squeeze=False)[:, 0]
    for part, group, rows in zip(parts, by_switch, heights):
        axes = part.subplots(rows, cols, squeeze=False)
        switch = zoom.switches[group[0].switch]
        j = switch.index
        part.suptitle(f"switch {zoom.modes[j]} → {zoom.modes[j + 1]}: τ = {switch.tau:.4f} s, "
                      f"ρ_τ = {1e3 * switch.rho_tau:.2f} ms", fontsize=LABEL_FONT)
        for ax, panel in zip(axes.flat, group):
            _panel(ax, zoom, switch, panel, span)
            ax.set_title(f"{panel.name} — {zoom.modes[panel.mode_index]}", fontsize=FONT)
            ax.set_ylabel(with_unit(panel.name, zoom.units.get(panel.name)))
        for ax in list(axes.flat)[len(group):]:
            ax.set_visible(False)
        style_axes(axes.flat)
    fig.legend(handles=_legend_handles(), loc="outside lower center", ncol=3, fontsize=FONT,
               frameon=False)
    which = f", {plan_name} plan" if plan_name else ""
    fig.suptitle(f"{zoom.problem}{which}: the constraints around each planned switch",
                 fontsize=10)
    return fig


def _panel(ax, zoom: TouchdownZoom, switch: SwitchWindow, panel: Panel, span) -> None:
    """One zoomed panel: a constraint of one mode around one switch; time in ms from τ."""
    tau, rho_tau = switch.tau, switch.rho_tau
    half = span or max(1.5 * switch.post_substep, 3 * rho_tau)

    def ms(t):
        return 1e3 * (np.asarray(t) - tau)

    ax.axvspan(ms(tau - rho_tau), ms(tau + rho_tau), color="tab:orange", alpha=0.15)
    ax.axvline(0.0, color="k", lw=0.6, ls=":")
    rec = zoom.replay.modes[panel.mode_index]
    if panel.name in rec.constraint_names:
        k = rec.constraint_names.index(panel.name)
        t = ms(rec.t.reshape(-1))
        for b in range(zoom.samples):
            v = np.where(rec.in_mode[b].reshape(-1), rec.constraints[b, ..., k].reshape(-1),
                         np.nan)
            ax.plot(t, v, color="0.55", lw=0.5)
    c = panel.plan
    ax.plot(ms(c.t), c.value, "o-", color="tab:blue", ms=3, lw=1)
    ax.plot(ms(c.t), c.value - c.radius, "v", color="tab:blue", ms=3)
    if panel.between is not None:
        cb = panel.between
        ax.plot(ms(cb.t), cb.value - cb.radius, ".", color="tab:cyan", ms=3)
    e = panel.branch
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
