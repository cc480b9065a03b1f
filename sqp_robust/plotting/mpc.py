"""Open-loop against closed-loop contact forces (issue 36): per robust checked constraint of
the plan, the planned value c with its tube c ± ρ_c (the initial plan, at its sub-step
points), the open-loop replays of the plan under parameter samples (the accurate replay,
recorded at the plan's sub-step points, drawn where the sample is in that mode) and the
closed-loop runs of the same samples (``mpc(..., trace=K)``: K points per period)."""

from __future__ import annotations

import numpy as np

from sqp_robust.plotting.common import (
    LABEL_FONT,
    PLAN_COLOURS,
    legend_beside,
    png,
    style_axes,
    subplots,
    with_unit,
)

OPEN_COLOUR = "0.55"
CLOSED_COLOUR = "#d7191c"


def force_panels(problem, result) -> list:
    """(mode index, mode, constraint) of every robust checked constraint of ``result``."""
    checked = {(c.mode, c.name) for c in problem.constraints if c.tightened and c.failure}
    return [(c.mode_index, c.mode, c.name) for c in result.constraints
            if c.kind == "constraint" and (c.mode, c.name) in checked]


def mpc_figure(problem, result, open_replay, closed, units: dict) -> bytes:
    """The PNG: one panel per robust checked constraint (:func:`force_panels`); ``open_replay``
    a recorded :class:`~sqp_robust.replays.outcome.Replay` of ``result``'s plan, ``closed`` an
    :class:`~sqp_robust.control.closed_loop.MPCResult` with traces of the same samples."""
    panels = force_panels(problem, result)
    fig, axes = subplots(len(panels), 1, row_height=1.9)
    axes = axes[:, 0]
    rows = {(c.mode_index, c.name): c for c in result.constraints if c.kind == "constraint"}
    for ax, (i, mode, name) in zip(axes, panels):
        c = rows[(i, name)]
        ax.fill_between(c.t, c.value - c.radius, c.value + c.radius, color=PLAN_COLOURS["robust"],
                        alpha=0.2, lw=0, label="plan c ± ρ_c (tube)")
        ax.plot(c.t, c.value, color=PLAN_COLOURS["robust"], lw=1.2, label="plan c (nominal p)")
        rec = open_replay.modes[i]
        k = rec.constraint_names.index(name)
        t = rec.t.reshape(-1)
        for b in range(rec.x.shape[0]):
            v = np.where(rec.in_mode[b].reshape(-1), rec.constraints[b, ..., k].reshape(-1),
                         np.nan)
            ax.plot(t, v, color=OPEN_COLOUR, lw=0.5, alpha=0.6,
                    label="open-loop replays" if b == 0 else None)
        for b, run in enumerate(closed.runs):
            pts = [(q["t"], q["checks"][name]) for q in run.trace
                   if q["mode"] == i and name in q["checks"]]
            if pts:
                tt, vv = zip(*pts)
                ax.plot(tt, vv, color=CLOSED_COLOUR, lw=0.6, alpha=0.7,
                        label="closed-loop (MPC) runs" if b == 0 else None)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"{mode}: {name}", fontsize=LABEL_FONT)
        ax.set_ylabel(with_unit(name, units.get(name)), fontsize=LABEL_FONT)
    axes[-1].set_xlabel("time [s]", fontsize=LABEL_FONT)
    style_axes(axes)
    legend_beside(axes[0])
    return png(fig)


def mpc_comparison(problem, samples: int = 6, period: float = 0.02, seed: int = 7,
                   trace: int = 8) -> tuple[bytes, str]:
    """Solve ``problem``'s contact-robust plan, replay it open loop under ``samples`` draws
    of its set and run the RTI closed loop on the same draws (``trace`` points per period):
    the PNG of :func:`mpc_figure` and one line saying what it shows."""
    from sqp_robust.analysis.sampling import sample_parameters
    from sqp_robust.control.closed_loop import initial_plan, mpc
    from sqp_robust.models import units_of
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan

    init = initial_plan(problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, seed=seed)
    rp = replay(problem.compiled_model(), ReplayPlan.from_result(init, problem), P,
                options=IntegratorOptions())
    closed = mpc(problem, p_samples=P, period=period, rti=True, initial=init, trace=trace)
    text = (f"{problem.name}: {samples} samples, open loop {int(rp.failed.sum())} failed, "
            f"closed loop (RTI, T={period:g} s) {closed.failures} failed")
    return mpc_figure(problem, init, rp, closed, units_of(problem.compiled_model())), text
