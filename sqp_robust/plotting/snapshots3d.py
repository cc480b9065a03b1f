"""Snapshots of a 3-D robot's motion (matplotlib 3-D): links as segments between frame
origins, the feet, the base box — drawn from :class:`~sqp_robust.analysis.pose3d.Snapshot3d`
(the numbers come from the analysis layer)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.plotting.common import FONT, LABEL_FONT, PAGE_WIDTH, png, pyplot

_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


def snapshots_3d(frames: Sequence, title: str, ground: float = 0.0,
                 colours: Sequence[str] = ("tab:blue", "tab:green", "tab:orange", "tab:red",
                                           "tab:purple")) -> bytes:
    """A PNG of the snapshots ``frames`` (each a ``Snapshot3d``) in one 3-D axes, coloured
    by time, on the ground plane z = ``ground``."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    plt = pyplot()
    fig = plt.figure(figsize=(PAGE_WIDTH, 0.75 * PAGE_WIDTH), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    points = np.concatenate([np.concatenate([f.segments.reshape(-1, 3), f.box]) for f in frames])
    low, high = points.min(axis=0) - 0.05, points.max(axis=0) + 0.05
    for n, frame in enumerate(frames):
        colour = colours[n % len(colours)]
        for a, b in frame.segments:
            ax.plot(*np.stack([a, b]).T, color=colour, lw=1.6)
        box = Poly3DCollection([frame.box[list(face)] for face in _FACES], alpha=0.25,
                               facecolor=colour, edgecolor=colour, lw=0.5)
        ax.add_collection3d(box)
        ax.scatter(*frame.feet.T, color=colour, s=10, depthshade=False,
                   label=f"t = {frame.time:.3f} s")
    gx, gy = np.meshgrid([low[0], high[0]], [low[1], high[1]])
    ax.plot_surface(gx, gy, np.full_like(gx, ground), color="0.6", alpha=0.25)
    span = (high - low).max() / 2
    centre = (high + low) / 2
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_zlim(max(ground - 0.02, centre[2] - span), centre[2] + span)
    ax.set_box_aspect((1, 1, 1))
    for setter, name in ((ax.set_xlabel, "x [m]"), (ax.set_ylabel, "y [m]"),
                         (ax.set_zlabel, "z [m]")):
        setter(name, fontsize=FONT)
    ax.tick_params(labelsize=FONT)
    ax.view_init(elev=18, azim=-60)
    ax.set_title(title, fontsize=LABEL_FONT)
    ax.legend(fontsize=FONT, loc="upper left", frameon=False)
    return png(fig)
