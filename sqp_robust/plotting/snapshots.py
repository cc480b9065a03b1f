"""A stick-figure strip of each plan's motion (the drawing comes from the model)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.plotting.common import (
    FONT,
    LABEL_FONT,
    PAGE_WIDTH,
    as_json,
    plan_label,
    png,
    subplots,
)

FRAME_SPACING = 0.6       # m between stick-figure frames


def snapshots(results: Sequence[dict], frames: int = 8) -> bytes:
    """A stick-figure strip of each plan's motion, one row per plan.

    The drawing comes from the model: its definition module's ``stick_figure(q)`` (see
    :func:`sqp_robust.models.stick_figure_of`) returns the body and leg polylines.
    """
    from sqp_robust.models import stick_figure_of

    results = as_json(list(results))
    fig, axes = subplots(len(results), 1, row_height=1.05, width=PAGE_WIDTH, extra=0.1)
    for ax, res in zip(axes[:, 0], results):
        figure = stick_figure_of(res["model"])
        if figure is None:
            raise ValueError(f"model {res['model']} has no stick_figure(q) drawing")
        t = np.concatenate([m["t"] for m in res["modes"]])
        x = np.concatenate([m["x"] for m in res["modes"]])
        picks = np.unique(np.linspace(0, len(t) - 1, frames).round().astype(int))
        for n, idx in enumerate(picks):
            shift = FRAME_SPACING * n - x[idx][0]     # spread the frames along the strip
            for line in figure(np.asarray(x[idx])):
                pts = np.asarray(line["points"])
                ax.plot(pts[:, 0] + shift, pts[:, 1], color=line.get("colour", "k"),
                        lw=line.get("width", 1.5), marker=line.get("marker"), ms=2,
                        label=line.get("label") if n == 0 else None)
            ax.text(FRAME_SPACING * n, 0.345, f"{t[idx]:.3f} s", ha="center", fontsize=FONT)
        ax.axhline(0.0, color="0.4", lw=1, label="ground")
        ax.set_aspect("equal")
        ax.set_ylim(-0.03, 0.39)
        ax.set_yticks([])
        ax.set_xticks([])
        ax.set_title(f"{res['problem']}, {plan_label(res)}: cost {res['cost']:.4g} (frames "
                     f"{FRAME_SPACING} m apart, at the times shown)", fontsize=LABEL_FONT)
        ax.legend(fontsize=FONT, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=5,
                  frameon=False)
    return png(fig)


quadruped_snapshots = snapshots      # the name used before drawing came from the model
