"""PNG figures with matplotlib: Fig. 2 (sensitivity predictions) and Figs. 3–5 (plans, tubes
and Monte Carlo replays)."""

from __future__ import annotations

import io
from collections import OrderedDict
from typing import Optional, Sequence

import numpy as np

EXTENSION_WINDOW = 0.06   # s either side of a switch for the dashed extended branches
PLAN_COLOURS = {"nominal": "#7b3294", "robust": "#2c7bb6", "zero_order": "#1a9641"}
LEG_COLOURS = {"front": "tab:blue", "rear": "tab:red"}   # as the stick figure (paper Fig. 5)
PLAN_NAMES = {"nominal": "baseline (nominal)", "robust": "robust", "zero_order": "zero-order robust"}
FRAME_SPACING = 0.6       # m between stick-figure frames
PAGE_WIDTH = 7.2          # in: a two-column page width
ROW_HEIGHT = 1.75         # in per panel row


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(rows: int, cols: int = 1, height: float = ROW_HEIGHT, width: float = PAGE_WIDTH,
            sharey: bool = False):
    fig, axes = _pyplot().subplots(rows, cols, figsize=(width, height * rows + 0.5),
                                   squeeze=False, sharex="col", sharey="row" if sharey else False)
    return fig, axes


def _png(fig, rect=(0.0, 0.0, 1.0, 1.0)) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout(rect=rect)
    fig.savefig(buf, format="png", dpi=110)
    _pyplot().close(fig)
    return buf.getvalue()


def _with_unit(label: str, units: dict, key: str) -> str:
    unit = units.get(key)
    return f"{label} [{unit}]" if unit else label


def _units(data: dict) -> dict:
    from sqp_robust.models import units_of

    return units_of(data.get("model", ""))


def sensitivity_figure(data: dict) -> bytes:
    """Fig. 2: nominal, perturbed truth, first-order (eq. 12) and extended (eq. 20)."""
    from matplotlib.lines import Line2D

    n_state = len(data["states"])
    fig, axes = _figure(n_state)
    axes = axes[:, 0]
    units = _units(data)
    t = np.asarray(data["t"])
    xn = np.asarray(data["x_nominal"])
    for k, ax in enumerate(axes):
        ax.plot(t, xn[:, k], color="k", lw=2)
        for tau, ext in zip(data["switch_times"], data.get("extensions", [])):
            for side in ("ante", "post"):       # the extended nominal branches near τ only
                te, xe = np.asarray(ext[f"{side}_t"]), np.asarray(ext[f"{side}_x"])[:, k]
                near = np.abs(te - tau) < EXTENSION_WINDOW
                ax.plot(te[near], xe[near], color="0.6", ls="--", lw=1)
        for pert in data["perturbations"]:
            ax.plot(t, np.asarray(pert["x_true"])[:, k], color="c", lw=2)
            ax.plot(t, np.asarray(pert["x_first_order"])[:, k], color="tab:orange", lw=1.3)
            ax.plot(t, np.asarray(pert["x_extended"])[:, k], color="tab:purple", lw=1.3, ls="-.")
            for tau in pert["switch_times_predicted"]:
                ax.axvline(tau, color="tab:purple", lw=0.6, ls=":")
        for tau in data["switch_times"]:
            ax.axvline(tau, color="k", lw=0.6, ls=":")
        name = data["states"][k]
        ax.set_ylabel(_with_unit(name, units, name))
    handles = [Line2D([], [], color="k", lw=2, label="nominal x_n"),
               Line2D([], [], color="0.6", ls="--", lw=1,
                      label="nominal continued past the switch (eqs. 18–19)"),
               Line2D([], [], color="c", lw=2, label="perturbed (true hybrid system)"),
               Line2D([], [], color="tab:orange", lw=1.3, label="first order x_n + ΠΔp (eq. 12)"),
               Line2D([], [], color="tab:purple", lw=1.3, ls="-.", label="extended (eq. 20)"),
               Line2D([], [], color="k", lw=0.6, ls=":", label="nominal switch τ"),
               Line2D([], [], color="tab:purple", lw=0.6, ls=":",
                      label="predicted switch τ + Δτ (eq. 15)")]
    fig.legend(handles=handles, fontsize=6.5, loc="lower center", ncol=3, frameon=False)
    axes[0].set_title(f"{data['model']}: hybrid parametric sensitivity", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    return _png(fig, rect=(0.0, 0.1 if n_state > 1 else 0.2, 1.0, 1.0))


def leg_of(name: str) -> str:
    """``front``/``rear`` for a quantity of one leg (prefix front_/rear_, suffix _f/_r)."""
    for leg in LEG_COLOURS:
        if name.startswith(f"{leg}_") or name.endswith(f"_{leg[0]}"):
            return leg
    return ""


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


FAMILY_TITLES = {"Fz": "normal force F_z", "F_z": "normal force F_z",
                 "slip": "friction cone μF_z ± F_x", "height": "foot height", "z": "body height z"}


FAMILY_ORDER = ("Fz", "F_z", "slip")     # contact forces first (paper Fig. 5), then the rest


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


def _line_style(name: str, index: int) -> dict:
    leg = leg_of(name)
    colour = LEG_COLOURS[leg] if leg else f"C{index}"
    return {"color": colour, "ls": "-." if name.endswith("_neg") else "-"}


def _column_title(res: dict, mc: Optional[dict]) -> str:
    label = PLAN_NAMES.get(res.get("formulation"), str(res.get("formulation")))
    if res.get("feedback"):
        label += ", closed loop"
    label += f" — cost {res['cost']:.4g}"
    if mc is not None:
        label += f", {mc.get('failed')}/{mc.get('samples')} failed"
    return label


def plan_title(results: Sequence[dict], montecarlo: Sequence[Optional[dict]]) -> str:
    title = results[0]["problem"]
    parts = [f"{PLAN_NAMES.get(r.get('formulation'), r.get('formulation')).split(' ')[0]} "
             f"{mc.get('failed')}/{mc.get('samples')} failed"
             for r, mc in zip(results, montecarlo) if mc is not None]
    return title + ("  —  " + ", ".join(parts) if parts else "")


def _draw_inputs(ax, res: dict, units: dict) -> None:
    names = res.get("inputs", [])
    n_u = len(res["modes"][0]["u"][0])
    for j in range(n_u):
        name = names[j] if j < len(names) else f"u{j}"
        style = _line_style(name, j)
        style["ls"] = "-" if j % 2 == 0 or not leg_of(name) else "--"
        for m, mode in enumerate(res["modes"]):
            t, u = np.asarray(mode["t"]), np.asarray(mode["u"])[:, j]
            ax.step(t, np.append(u, u[-1]), where="post", lw=1.2,
                    label=name if m == 0 else None, **style)
        for tube in res.get("input_tubes", []):       # the applied input's tube (feedback)
            if tube["name"] == name:
                t, v, r = (np.asarray(tube[k]) for k in ("t", "value", "radius"))
                ax.fill_between(t, v - r, v + r, color=style["color"], alpha=0.2, lw=0,
                                step="post")
    common = {units.get(n) for n in names}
    unit = common.pop() if len(common) == 1 else None
    ax.set_ylabel(f"input [{unit}]" if unit else "input")


def _draw_family(ax, res: dict, mc: Optional[dict], names: list[str]) -> None:
    for index, name in enumerate(names):
        style = _line_style(name, index)
        for c in (c for c in res["constraints"] if c["name"] == name):
            t, v, r = (np.asarray(c[k]) for k in ("t", "value", "radius"))
            ax.plot(t, v, lw=1.5, label=name, **style)
            ax.fill_between(t, v - r, v + r, color=style["color"], alpha=0.18, lw=0)
        if mc is not None:
            _draw_trials(ax, mc, name, style["color"])
    ax.axhline(0.0, color="k", lw=0.6)
    _dedupe_legend_labels(ax)


def _dedupe_legend_labels(ax) -> None:
    seen = set()
    for line in ax.get_lines():
        label = line.get_label()
        if label in seen:
            line.set_label("_" + label)
        seen.add(label)


def _proxies(montecarlo) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(color="0.5", alpha=0.3, label="tube c ± ρ_c"),
               Line2D([], [], color="0.5", lw=0.6, ls=":", label="planned mode switch"),
               Line2D([], [], color="k", lw=0.6, label="c = 0")]
    if any(mc is not None for mc in montecarlo):
        handles.insert(1, Line2D([], [], color="0.5", lw=0.4,
                                 label="Monte Carlo replays (in the planned mode)"))
    return handles


def plan_figure(results: Sequence[dict], montecarlo: Sequence[dict] = ()) -> bytes:
    """Figs. 3–5: one column per plan (baseline | robust), one row for the inputs and one per
    constraint family (normal forces, friction cones, heights…): constraint values with their
    tubes, replayed trials (thin), legs coloured front/rear, sized for a page."""
    families = constraint_families(results)
    mc_by_plan = list(montecarlo) + [None] * (len(results) - len(montecarlo))
    rows, cols = 1 + len(families), len(results)
    fig, axes = _figure(rows, cols, sharey=True)
    units = _units(results[0])
    for col, (res, mc) in enumerate(zip(results, mc_by_plan)):
        _draw_inputs(axes[0, col], res, units)
        for row, (family, names) in enumerate(families.items(), start=1):
            _draw_family(axes[row, col], res, mc, names)
            title = FAMILY_TITLES.get(family, family)
            axes[row, col].set_ylabel(_with_unit(title, units, names[0]) if col == 0 else "")
        for tau in res.get("mode_boundaries", [])[1:-1]:
            for ax in axes[:, col]:
                ax.axvline(tau, color="0.5", lw=0.6, ls=":")
        axes[0, col].set_title(_column_title(res, mc), fontsize=8)
        axes[-1, col].set_xlabel("t [s]")
        if col:
            axes[0, col].set_ylabel("")
    for row in range(rows):
        handles, _ = axes[row, -1].get_legend_handles_labels()
        axes[row, -1].legend(handles=handles, fontsize=6, loc="best",
                             ncol=2 if len(handles) > 2 else 1)
    fig.legend(handles=_proxies(mc_by_plan), loc="lower center", ncol=4, fontsize=7,
               frameon=False)
    fig.suptitle(plan_title(results, mc_by_plan), fontsize=10)
    for ax in axes.flat:
        ax.tick_params(labelsize=7)
        ax.yaxis.label.set_size(8)
    return _png(fig, rect=(0.0, 0.035, 1.0, 1.0))


def _draw_trials(ax, mc: dict, name: str, colour: str) -> None:
    modes = mc.get("trial_modes", [])
    for trial in mc.get("trials", []):
        for meta, rec in zip(modes, trial["modes"]):
            if name not in rec["constraints"]:
                continue
            t = np.asarray(meta["t"])
            v = np.asarray(rec["constraints"][name], dtype=float)
            mask = np.asarray(rec["in_mode"], dtype=bool)
            v = np.where(mask, v, np.nan)
            ax.plot(t, v, color=colour, lw=0.3, alpha=0.4, label="_replay")


def snapshots(results: Sequence[dict], frames: int = 8) -> bytes:
    """A stick-figure strip of each plan's motion, one row per plan.

    The drawing comes from the model: its definition module's ``stick_figure(q)`` (see
    :func:`sqp_robust.models.stick_figure_of`) returns the body and leg polylines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sqp_robust.models import stick_figure_of

    results = _as_json(list(results))
    fig, axes = plt.subplots(len(results), 1, figsize=(PAGE_WIDTH, 1.25 * len(results) + 0.2),
                             squeeze=False)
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
            ax.text(FRAME_SPACING * n, 0.345, f"{t[idx]:.3f} s", ha="center", fontsize=7)
        ax.axhline(0.0, color="0.4", lw=1, label="ground")
        ax.set_aspect("equal")
        ax.set_ylim(-0.03, 0.39)
        ax.set_yticks([])
        ax.set_xticks([])
        plan = PLAN_NAMES.get(res.get("formulation"), res.get("formulation"))
        ax.set_title(f"{res['problem']}, {plan}: cost {res['cost']:.4g} (frames "
                     f"{FRAME_SPACING} m apart)", fontsize=8)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=4,
                  frameon=False)
    return _png(fig)


quadruped_snapshots = snapshots      # the name used before drawing came from the model


def _as_json(item):
    """A result object as its JSON (dicts and lists of them pass through, keys upgraded)."""
    if isinstance(item, (list, tuple)):
        return [_as_json(i) for i in item]
    if hasattr(item, "to_json"):
        item = item.to_json()
    if isinstance(item, dict) and item.get("kind") != "sensitivity" and "modes" in item:
        from sqp_robust.results.solve_result import upgrade_result_keys

        item = upgrade_result_keys(item)
    return item


def render(data: dict | Sequence[dict], montecarlo: Sequence[dict] = ()) -> bytes:
    """The PNG for a sensitivity report, or for one or more solve results with their replays
    (result objects or their JSON)."""
    data = _as_json(data)
    montecarlo = [_as_json(m) for m in montecarlo]
    if isinstance(data, dict) and data.get("kind") == "sensitivity":
        return sensitivity_figure(data)
    results = [data] if isinstance(data, dict) else list(data)
    return plan_figure(results, montecarlo)


def sweep_figure(table: dict) -> bytes:
    """Cost against failure probability of every plan of a sweep (``sqp-robust sweep``).

    One marker per point and formulation, with a horizontal bar over its Clopper–Pearson
    interval (``table['confidence']``), labelled with the point's scale and set fields.
    """
    fig, axes = _figure(1, 1, height=4.8, width=8.0)
    ax = axes[0, 0]
    markers = {"nominal": "o", "robust": "s", "zero_order": "^"}
    for formulation in table["formulations"]:
        colour = PLAN_COLOURS.get(formulation, "gray")
        marker = markers.get(formulation, "D")
        rows = [(p, p[formulation]) for p in table["points"]
                if p.get(formulation, {}).get("status") not in (None, "error")]
        if not rows:
            continue
        prob = np.array([r["failure_probability"] for _, r in rows])
        cost = np.array([r["cost"] for _, r in rows])
        lo = np.array([r["interval"][0] for _, r in rows])
        hi = np.array([r["interval"][1] for _, r in rows])
        ax.errorbar(prob, cost, xerr=[prob - lo, hi - prob], fmt=marker, color=colour,
                    capsize=3, label=formulation)
        scaled = len(table["axes"]["scale"]) > 1
        for (point, _), x, y in zip(rows, prob, cost):
            text = ", ".join([f"×{point['scale']:g}"] * scaled +
                             [f"{k}={v:g}" for k, v in point["set"].items()])
            ax.annotate(text, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=7,
                        color=colour)
    ax.set_xlabel(f"failure probability ({100 * table['confidence']:g} % Clopper–Pearson, "
                  f"{table['samples']} {table['sampling']} samples)")
    ax.set_ylabel("cost")
    ax.set_xlim(-0.03, 1.03)
    ax.set_title(f"{table['problem']}: cost against failure probability")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:      # no plan solved: nothing to label
        ax.legend(loc="best")
    return _png(fig)
