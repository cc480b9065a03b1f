"""The plan figure (paper Figs. 3–5): inputs, states and constraints with their tubes and the
Monte Carlo replays, one column per plan; :func:`render` picks the figure for a result or a
sensitivity report."""

from __future__ import annotations

from collections import OrderedDict
from typing import Optional, Sequence

import numpy as np

from sqp_robust.plotting.common import (
    FONT,
    LABEL_FONT,
    PAGE_WIDTH,
    ROW_HEIGHT,
    leg_of,
    legend_beside,
    panel_styles,
    plan_label,
    png,
    short_plan_label,
    style_axes,
    subplots,
    as_json,
    units_of_json,
    with_unit,
)
from sqp_robust.plotting.common import PLAN_COLOURS  # noqa: F401 - this module's 0.2.0 names
from sqp_robust.plotting.common import as_json as _as_json  # noqa: F401
from sqp_robust.plotting.prediction import sensitivity_figure
from sqp_robust.plotting.snapshots import quadruped_snapshots, snapshots  # noqa: F401
from sqp_robust.plotting.sweep import sweep_figure  # noqa: F401

PLAN_NAMES = {"nominal": "baseline (nominal)", "robust": "robust", "zero_order": "zero-order robust"}
FAMILY_TITLES = {"Fz": "normal force F_z", "F_z": "normal force F_z",
                 "slip": "friction cone μF_z ± F_x", "height": "foot height", "z": "body height z"}
FAMILY_ORDER = ("Fz", "F_z", "slip")     # contact forces first (paper Fig. 5), then the rest
REPLAY_LINE = {"lw": 0.3, "alpha": 0.4}


def family_of(name: str) -> str:
    """The panel a constraint goes to: its name without the leg and the ± side, so that
    front_Fz and rear_Fz share the normal-force panel, front_slip_pos/neg and rear_slip_pos/neg
    the friction-cone panel."""
    leg = leg_of(name)
    if leg and name.startswith(f"{leg}_"):
        name = name[len(leg) + 1:]
    for side in ("_pos", "_neg"):
        if name.endswith(side):
            name = name[:-len(side)]
    return name


def constraint_families(results: Sequence[dict]) -> "OrderedDict[str, list[str]]":
    families: "OrderedDict[str, list[str]]" = OrderedDict()
    for res in results:
        for c in res["constraints"]:
            names = families.setdefault(family_of(c["name"]), [])
            if c["name"] not in names:
                names.append(c["name"])
    rank = {f: FAMILY_ORDER.index(f) if f in FAMILY_ORDER else len(FAMILY_ORDER)
            for f in families}
    return OrderedDict(sorted(families.items(), key=lambda item: rank[item[0]]))


def state_groups(res: dict, units: dict) -> "OrderedDict[str, list[int]]":
    """The state panels: states that share a unit share a panel (a model without units: one
    panel per state), in the order of the states."""
    groups: "OrderedDict[str, list[int]]" = OrderedDict()
    for k, name in enumerate(res.get("states", [])):
        groups.setdefault(units.get(name) or f"-{name}", []).append(k)
    return groups


QUANTITY_OF_UNIT = {"m": "positions", "m/s": "velocities", "rad": "angles",
                    "rad/s": "angular rates", "N": "forces", "N m": "torques"}


def _group_label(res: dict, key: str, indices: list[int]) -> str:
    """A state panel's y label: its states' names (or what they are, by unit) and the unit."""
    names = [res["states"][k] for k in indices]
    unit = None if key.startswith("-") else key
    text = ", ".join(names) if len(", ".join(names)) <= 16 else \
        QUANTITY_OF_UNIT.get(unit, f"{len(names)} states")
    return with_unit(text, unit)


def _wrapped(label: str, width: int = 14) -> str:
    """A long y label on two lines (rows are short): broken at the last space before the
    unit's bracket that leaves a first line of at most ``width`` characters."""
    if len(label) <= width or " " not in label:
        return label
    words = label.split(" ")
    first = words[0]
    for i in range(1, len(words)):
        if len(" ".join(words[:i + 1])) > width or words[i].startswith("["):
            return " ".join(words[:i]) + "\n" + " ".join(words[i:])
        first = " ".join(words[:i + 1])
    return first


def _column_title(res: dict, mc: Optional[dict]) -> str:
    """Two lines: what the plan is (formulation and tube), its cost and replay outcome."""
    label = f"{plan_label(res)}\ncost {res['cost']:.4g}"
    if mc is not None:
        label += f", {mc.get('failed')}/{mc.get('samples')} replays failed"
    return label


def plan_title(results: Sequence[dict], montecarlo: Sequence[Optional[dict]]) -> str:
    title = results[0]["problem"]
    parts = [f"{short_plan_label(r)} {mc.get('failed')}/{mc.get('samples')} failed"
             for r, mc in zip(results, montecarlo) if mc is not None]
    return title + ("  —  " + ", ".join(parts) if parts else "")


def input_groups(res: dict, units: dict) -> "OrderedDict[str, list[int]]":
    """The input panels: inputs that share a unit share a panel, inputs of different units
    (a force and a leg angle) never share an axis; in the order of the inputs."""
    n_u = len(res["modes"][0]["u"][0])
    names = list(res.get("inputs", []))
    names += [f"u{j}" for j in range(len(names), n_u)]
    groups: "OrderedDict[str, list[int]]" = OrderedDict()
    for j in range(n_u):
        groups.setdefault(units.get(names[j]) or "", []).append(j)
    return groups


def _draw_inputs(ax, res: dict, units: dict, legend: bool,
                 indices: Optional[list[int]] = None) -> None:
    n_u = len(res["modes"][0]["u"][0])
    names = list(res.get("inputs", []))
    names = [names[j] if j < len(names) else f"u{j}" for j in range(n_u)]
    indices = list(range(n_u)) if indices is None else indices
    common = {units.get(names[j]) for j in indices}
    unit = common.pop() if len(common) == 1 else None
    shown = [names[j] for j in indices]
    for j, name, style in zip(indices, shown, panel_styles(shown, alternate=True)):
        label = name if unit or not units.get(name) else with_unit(name, units[name])
        for m, mode in enumerate(res["modes"]):
            t, u = np.asarray(mode["t"]), np.asarray(mode["u"])[:, j]
            ax.step(t, np.append(u, u[-1]), where="post", lw=1.2,
                    label=label if m == 0 else None, **style)
        for tube in res.get("input_tubes", []):       # the applied input's tube (feedback)
            if tube["name"] == name:
                t, v, r = (np.asarray(tube[k]) for k in ("t", "value", "radius"))
                ax.fill_between(t, v - r, v + r, color=style["color"], alpha=0.2, lw=0,
                                step="post")
    ax.set_ylabel(with_unit("input", unit))
    if legend:
        legend_beside(ax, ncol=2 if len(indices) > 4 else 1)


def _draw_states(ax, res: dict, mc: Optional[dict], indices: list[int], legend: bool) -> None:
    """The planned states at every sub-step point, and the replays' (thin, in their mode)."""
    for k, style in zip(indices, panel_styles([res["states"][k] for k in indices])):
        name = res["states"][k]
        for m, mode in enumerate(res["modes"]):
            t, x = np.asarray(mode["t_points"]), np.asarray(mode["x_points"])[:, k]
            ax.plot(t, x, lw=1.3, label=name if m == 0 else None, **style)
        if mc is not None:
            for trial in mc.get("trials", []):
                for meta, rec in zip(mc.get("trial_modes", []), trial["modes"]):
                    x = np.asarray(rec["x"], dtype=float)[:, k]
                    x = np.where(np.asarray(rec["in_mode"], dtype=bool), x, np.nan)
                    ax.plot(meta["t"], x, color=style["color"], label="_replay", **REPLAY_LINE)
    if legend:
        legend_beside(ax, ncol=2 if len(indices) > 4 else 1)


def _draw_family(ax, res: dict, mc: Optional[dict], names: list[str], legend: bool) -> None:
    for name, style in zip(names, panel_styles(names)):
        drawn = False
        for c in (c for c in res["constraints"] if c["name"] == name):
            t, v, r = (np.asarray(c[k]) for k in ("t", "value", "radius"))
            ax.plot(t, v, lw=1.5, label=None if drawn else name, **style)
            ax.fill_between(t, v - r, v + r, color=style["color"], alpha=0.18, lw=0)
            drawn = True
        if mc is not None:
            _draw_trials(ax, mc, name, style["color"])
    ax.axhline(0.0, color="k", lw=0.6)
    if legend:
        legend_beside(ax, ncol=2 if len(names) > 4 else 1)


def _draw_trials(ax, mc: dict, name: str, colour: str) -> None:
    modes = mc.get("trial_modes", [])
    for trial in mc.get("trials", []):
        for meta, rec in zip(modes, trial["modes"]):
            if name not in rec["constraints"]:
                continue
            v = np.asarray(rec["constraints"][name], dtype=float)
            v = np.where(np.asarray(rec["in_mode"], dtype=bool), v, np.nan)
            ax.plot(meta["t"], v, color=colour, label="_replay", **REPLAY_LINE)


def _proxies(montecarlo, constraints: bool) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color="0.5", lw=0.6, ls=":", label="planned mode switch")]
    if constraints:
        handles += [Patch(color="0.5", alpha=0.3, label="tube c ± ρ_c (eqs. 6–7)"),
                    Line2D([], [], color="k", lw=0.6, label="c = 0 (the constraint's bound)")]
    if any(mc is not None for mc in montecarlo):
        handles.insert(1, Line2D([], [], color="0.5", **REPLAY_LINE,
                                 label="Monte Carlo replays (thin; in the planned mode)"))
    return handles


def plan_figure(results: Sequence[dict], montecarlo: Sequence[dict] = ()) -> bytes:
    """Figs. 3–5 as PNG (:func:`draw_plan`)."""
    return png(draw_plan(results, montecarlo))


def draw_plan(results: Sequence[dict], montecarlo: Sequence[dict] = ()):
    """Figs. 3–5 (a matplotlib Figure): one column per plan (baseline | robust); rows: the
    inputs (one panel per unit), the states (one panel per unit), and one per constraint family (normal forces,
    friction cones, heights…) with their tubes; replayed trials thin, legs coloured
    front/rear; each row's legend beside its last panel, the markers explained below; every
    axis with its unit."""
    families = constraint_families(results)
    units = units_of_json(results[0])
    groups = state_groups(results[0], units) if results[0].get("modes", [{}])[0].get(
        "x_points") is not None else OrderedDict()
    mc_by_plan = list(montecarlo) + [None] * (len(results) - len(montecarlo))
    inputs = input_groups(results[0], units)
    first = len(inputs)                      # the rows of the inputs, one per unit
    rows, cols = first + len(groups) + len(families), len(results)
    width = PAGE_WIDTH + (1.2 if cols > 1 else 0.6)          # room for the legends beside
    fig, axes = subplots(rows, cols, row_height=ROW_HEIGHT, width=width, extra=1.1,
                         sharex="col", sharey="row")
    for col, (res, mc) in enumerate(zip(results, mc_by_plan)):
        last = col == cols - 1
        for row, indices in enumerate(inputs.values()):
            _draw_inputs(axes[row, col], res, units, last, indices)
        for row, (key, indices) in enumerate(groups.items(), start=first):
            _draw_states(axes[row, col], res, mc, indices, last)
            axes[row, col].set_ylabel(_wrapped(_group_label(res, key, indices)))
        for row, (family, names) in enumerate(families.items(), start=first + len(groups)):
            _draw_family(axes[row, col], res, mc, names, last)
            axes[row, col].set_ylabel(_wrapped(with_unit(FAMILY_TITLES.get(family, family),
                                                         units.get(names[0]))))
        for tau in res.get("mode_boundaries", [])[1:-1]:
            for ax in axes[:, col]:
                ax.axvline(tau, color="0.5", lw=0.6, ls=":")
        axes[0, col].set_title(_column_title(res, mc), fontsize=LABEL_FONT)
        axes[-1, col].set_xlabel("t [s]")
        if col:
            for ax in axes[:, col]:
                ax.set_ylabel("")
    fig.legend(handles=_proxies(mc_by_plan, bool(families)), loc="outside lower center",
               ncol=4, fontsize=FONT, frameon=False)
    fig.suptitle(plan_title(results, mc_by_plan), fontsize=10)
    style_axes(axes.flat)
    return fig


def render(data: dict | Sequence[dict], montecarlo: Sequence[dict] = ()) -> bytes:
    """The PNG for a sensitivity report, or for one or more solve results with their replays
    (result objects or their JSON)."""
    data = as_json(data)
    montecarlo = [as_json(m) for m in montecarlo]
    if isinstance(data, dict) and data.get("kind") == "sensitivity":
        return sensitivity_figure(data)
    results = [data] if isinstance(data, dict) else list(data)
    return plan_figure(results, montecarlo)


__all__ = ["render", "plan_figure", "draw_plan", "family_of", "plan_title", "constraint_families",
           "state_groups", "input_groups", "PLAN_NAMES"]
