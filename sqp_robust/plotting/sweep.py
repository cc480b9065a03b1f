"""The sweep figure (``sqp-robust sweep``): cost against failure probability of every plan."""

from __future__ import annotations

import numpy as np

from sqp_robust.plotting.common import (
    FONT,
    FORMULATION_NAMES,
    LABEL_FONT,
    PLAN_COLOURS,
    png,
    style_axes,
    subplots,
    tube_name,
)

MARKERS = {"nominal": "o", "robust": "s", "zero_order": "^"}
CLOSE = 0.04              # labels of points closer than this (axes fraction) are merged


def _point_text(point: dict, table: dict) -> str:
    scaled = len(table["axes"].get("scale", [])) > 1
    return ", ".join([f"×{point['scale']:g}"] * scaled +
                     [f"{k}={v:g}" for k, v in point["set"].items()])


def _label_clusters(xs, ys, texts, xlim, ylim) -> list[tuple[float, float, str]]:
    """Points that would overprint their labels (within :data:`CLOSE` of each other in axes
    fractions) share one label, ``×0.5 … ×2.5`` or the list, at the cluster's top point."""
    fx = (np.asarray(xs) - xlim[0]) / (xlim[1] - xlim[0])
    fy = (np.asarray(ys) - ylim[0]) / (ylim[1] - ylim[0])
    order = np.argsort(fy)
    clusters: list[list[int]] = []
    for i in order:
        if clusters and any(abs(fx[i] - fx[j]) < 3 * CLOSE and abs(fy[i] - fy[j]) < CLOSE
                            for j in clusters[-1]):
            clusters[-1].append(i)
        else:
            clusters.append([i])
    out = []
    for members in clusters:
        top = max(members, key=lambda i: fy[i])
        names = [texts[i] for i in sorted(members)]
        text = names[0] if len(names) == 1 else (
            f"{names[0]} … {names[-1]} ({len(names)} points)" if len(names) > 3
            else "; ".join(names))
        out.append((xs[top], ys[top], text))
    return out


def sweep_figure(table: dict) -> bytes:
    """The sweep figure as PNG (:func:`draw_sweep`)."""
    return png(draw_sweep(table))


def draw_sweep(table: dict):
    """Cost against failure probability of every plan of a sweep (a matplotlib Figure).

    One marker per point and formulation, with a horizontal bar over its Clopper–Pearson
    interval (``table['confidence']``), labelled with the point's scale and set fields
    (points whose labels would overprint share one label).
    """
    fig, axes = subplots(1, 1, row_height=4.2, extra=0.6)
    ax = axes[0, 0]
    ylo, yhi = np.inf, -np.inf
    series = []
    for formulation in table["formulations"]:
        rows = [(p, p[formulation]) for p in table["points"]
                if p.get(formulation, {}).get("status") not in (None, "error")]
        if rows:
            series.append((formulation, rows))
            costs = [r["cost"] for _, r in rows]
            ylo, yhi = min(ylo, min(costs)), max(yhi, max(costs))
    if not series:                              # no plan solved: an empty, labelled frame
        ylo, yhi = 0.0, 1.0
    pad = 0.08 * max(yhi - ylo, 1e-9)
    xlim, ylim = (-0.03, 1.03), (ylo - pad, yhi + 2 * pad)
    confidence = f"{100 * table['confidence']:g} %"
    for formulation, rows in series:
        colour = PLAN_COLOURS.get(formulation, "gray")
        prob = np.array([r["failure_probability"] for _, r in rows])
        cost = np.array([r["cost"] for _, r in rows])
        lo = np.array([r["interval"][0] for _, r in rows])
        hi = np.array([r["interval"][1] for _, r in rows])
        name = FORMULATION_NAMES.get(formulation, formulation)
        if formulation != "nominal" and "tube" in rows[0][1]:
            name += f", {tube_name(rows[0][1]['tube'])}"
        ax.errorbar(prob, cost, xerr=[prob - lo, hi - prob], fmt=MARKERS.get(formulation, "D"),
                    color=colour, capsize=3,
                    label=f"{name} plans (bar: {confidence} Clopper–Pearson interval)")
        texts = [_point_text(p, table) for p, _ in rows]
        for x, y, text in _label_clusters(prob, cost, texts, xlim, ylim):
            if text:       # to the left of points on the right half, so it stays inside
                right = x > 0.5
                ax.annotate(text, (x, y), textcoords="offset points",
                            xytext=(-6 if right else 6, 5), ha="right" if right else "left",
                            fontsize=FONT, color=colour)
    ax.set_xlabel(f"failure probability in the replay ({table['samples']} {table['sampling']} "
                  "samples per plan) [–]")
    ax.set_ylabel("plan cost J (input and terminal terms) [–]")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_title(f"{table['problem']}: cost against failure probability", fontsize=LABEL_FONT + 1)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:      # no plan solved: nothing to label
        fig.legend(loc="outside lower center", fontsize=FONT + 0.5, frameon=False, ncol=1)
    style_axes([ax])
    return fig
