"""Fig. 2: the nominal trajectory, each perturbed truth and its first-order (eq. 12) and
extended (eq. 20) predictions — one colour per perturbation, one line style per kind."""

from __future__ import annotations

import numpy as np

from sqp_robust.plotting.common import (
    FONT,
    LABEL_FONT,
    png,
    style_axes,
    subplots,
    units_of_json,
    with_unit,
)

EXTENSION_WINDOW = 0.06   # s either side of a switch for the dashed extended branches
PERTURBATION_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:brown")
KINDS = {   # what is drawn for each perturbation: (key, label, style)
    "x_true": ("perturbed truth (replay of the hybrid system)", {"lw": 3.0, "alpha": 0.35}),
    "x_first_order": ("first order x_n + ΠΔp (eq. 12)", {"lw": 1.2, "ls": ":"}),
    "x_extended": ("extended (eq. 20)", {"lw": 1.2, "ls": "-."}),
}


def _perturbation_label(data: dict, b: int, p) -> str:
    names = data.get("parameters", {}).get("names") or [f"p{i + 1}" for i in range(len(p))]
    return f"p̄{b + 1} = (" + ", ".join(f"{n} {v:g}" for n, v in zip(names, p)) + ")"


def _legend_handles(data: dict) -> list:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="k", lw=1.8, label="nominal x_n"),
               Line2D([], [], color="0.55", ls="--", lw=1,
                      label="nominal continued past the switch (eqs. 18–19)")]
    handles += [Line2D([], [], color="0.3", label=label, **style)
                for label, style in KINDS.values()]
    handles += [Line2D([], [], color="k", lw=0.7, ls=":", label="nominal switch τ"),
                Line2D([], [], color="0.3", lw=0.9, ls=(0, (1, 3)),
                       label="predicted switch τ + Δτ (eq. 15), in its colour")]
    handles += [Line2D([], [], color=PERTURBATION_COLOURS[b % len(PERTURBATION_COLOURS)], lw=3,
                       label=_perturbation_label(data, b, pert["p"]))
                for b, pert in enumerate(data["perturbations"])]
    return handles


def sensitivity_figure(data: dict) -> bytes:
    """Fig. 2 of a sensitivity report as PNG (:func:`draw_sensitivity`)."""
    return png(draw_sensitivity(data))


def draw_sensitivity(data: dict):
    """Fig. 2 of a sensitivity report (a matplotlib Figure): one panel per state (with its
    unit), the perturbations in their colours, the kinds of line explained below."""
    n_state = len(data["states"])
    n_pert = len(data["perturbations"])
    fig, axes = subplots(n_state, 1, row_height=1.8, extra=1.3 + 0.18 * n_pert, sharex="col")
    axes = axes[:, 0]
    units = units_of_json(data)
    t = np.asarray(data["t"])
    xn = np.asarray(data["x_nominal"])
    for k, ax in enumerate(axes):
        for tau, ext in zip(data["switch_times"], data.get("extensions", [])):
            for side in ("ante", "post"):       # the extended nominal branches near τ only
                te, xe = np.asarray(ext[f"{side}_t"]), np.asarray(ext[f"{side}_x"])[:, k]
                near = np.abs(te - tau) < EXTENSION_WINDOW
                ax.plot(te[near], xe[near], color="0.55", ls="--", lw=1)
        for b, pert in enumerate(data["perturbations"]):
            colour = PERTURBATION_COLOURS[b % len(PERTURBATION_COLOURS)]
            for key, (_, style) in KINDS.items():
                ax.plot(t, np.asarray(pert[key])[:, k], color=colour, **style)
            for tau in pert["switch_times_predicted"]:
                ax.axvline(tau, color=colour, lw=0.9, ls=(0, (1, 3)))
        ax.plot(t, xn[:, k], color="k", lw=1.8)
        for tau in data["switch_times"]:
            ax.axvline(tau, color="k", lw=0.7, ls=":")
        name = data["states"][k]
        ax.set_ylabel(with_unit(name, units.get(name)))
    fig.legend(handles=_legend_handles(data), fontsize=FONT + 0.5, loc="outside lower center",
               ncol=2, frameon=False)
    axes[0].set_title(f"{data['model']}: hybrid parametric sensitivity", fontsize=LABEL_FONT + 1)
    axes[-1].set_xlabel("t [s]")
    style_axes(axes)
    return fig
