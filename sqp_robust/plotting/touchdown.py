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
from sqp_robust.plotting.figures import _png, _pyplot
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


def touchdown_figure(problem, z: np.ndarray, samples: int = 40, seed: int = 0,
                     fine: int = 16, span: Optional[float] = None) -> bytes:
    """PNG of the constraints around each touchdown of the plan z of ``problem``.

    ``samples`` replayed trials (ellipsoid, ``seed``) at ``fine`` replay steps per plan
    sub-step; ``span``: the zoom half-width in s (default: 1.5 sub-steps of the post mode
    or 3 ρ_τ, whichever is larger).
    """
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
    fig, axes = _pyplot().subplots(len(panels), 1, figsize=(8.0, 2.2 * len(panels)),
                                   squeeze=False)          # each switch its own zoom
    axes = axes[:, 0]
    for ax, (j, i, name) in zip(axes, panels):
        tau = traj.modes[j].t[-1, -1]
        _, rho_tau, _, _ = switch_time_tube(model, traj, j, unc)
        half = span or max(1.5 * traj.modes[j + 1].dt / layout.substeps, 3 * rho_tau)
        lo, hi = tau - half, tau + half
        ax.axvspan(tau - rho_tau, tau + rho_tau, color="tab:orange", alpha=0.15,
                   label="τ ± ρ_τ")
        ax.axvline(tau, color="k", lw=0.6, ls=":")
        rec = rep.modes[i]
        if name in rec.constraint_names:
            k = rec.constraint_names.index(name)
            t = rec.t.reshape(-1)
            for b in range(samples):
                v = np.where(rec.in_mode[b].reshape(-1), rec.constraints[b, ..., k].reshape(-1),
                             np.nan)
                ax.plot(t, v, color="0.55", lw=0.5, label="replays" if b == 0 else None)
        c = plan_rows[(i, name)]
        ax.plot(c.t, c.value, "o-", color="tab:blue", ms=3, lw=1, label="plan c")
        ax.plot(c.t, c.value - c.radius, "v", color="tab:blue", ms=3, label="plan c − ρ")
        cb = inside.get((i, name))
        if cb is not None:
            ax.plot(cb.t, cb.value - cb.radius, ".", color="tab:cyan", ms=3,
                    label="c − ρ inside sub-steps")
        ante, post, _ = window_points(model, traj, j, unc, np.linspace(0.02, 3.0, 60))
        (e,) = evaluate_check_points(model, traj, post if i == j + 1 else ante, [name], unc)
        ax.plot(e.t, e.value, "--", color="tab:purple", lw=1.2,
                label="extended branch c" + (" (post, eq. 18)" if i == j + 1 else " (ante)"))
        ax.fill_between(e.t, e.value - e.radius, e.value + e.radius, color="tab:purple",
                        alpha=0.15, label="its tube")
        ax.axhline(0.0, color="r", lw=0.6)
        ax.set_xlim(lo, hi)
        ax.set_ylabel(f"{layout.modes[i]}\n{name}", fontsize=8)
        ax.set_title(f"switch {layout.modes[j]} → {layout.modes[j + 1]}: τ = {tau:.4f} s, "
                     f"ρ_τ = {1e3 * rho_tau:.2f} ms", fontsize=8)
        ax.legend(fontsize=6, loc="upper right", ncol=3)
        _autoscale(ax, lo, hi)
    axes[-1].set_xlabel("t [s]")
    return _png(fig)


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
