"""PNG figures with matplotlib: Fig. 2 (sensitivity predictions) and Figs. 3–5 (plans, tubes
and Monte Carlo replays)."""

from __future__ import annotations

import io
from collections import OrderedDict
from typing import Sequence

import numpy as np

EXTENSION_WINDOW = 0.06   # s either side of a switch for the dashed extended branches
PLAN_COLOURS = {"nominal": "#7b3294", "robust": "#2c7bb6", "zero_order": "#1a9641"}


def _figure(rows: int, cols: int = 1, height: float = 2.4, width: float = 8.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False,
                             sharex=True)
    return fig, axes[:, 0]


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def sensitivity_figure(data: dict) -> bytes:
    """Fig. 2: nominal, perturbed truth, first-order (eq. 12) and extended (eq. 20)."""
    n_state = len(data["states"])
    fig, axes = _figure(n_state)
    t = np.asarray(data["t"])
    xn = np.asarray(data["x_nominal"])
    for k, ax in enumerate(axes):
        ax.plot(t, xn[:, k], color="k", lw=2, label="nominal")
        for tau, ext in zip(data["switch_times"], data.get("extensions", [])):
            for side in ("ante", "post"):       # the extended nominal branches near τ only
                te, xe = np.asarray(ext[f"{side}_t"]), np.asarray(ext[f"{side}_x"])[:, k]
                near = np.abs(te - tau) < EXTENSION_WINDOW
                ax.plot(te[near], xe[near], color="0.6", ls="--", lw=1)
        for i, pert in enumerate(data["perturbations"]):
            lab = (lambda s: s if i == 0 else None)
            ax.plot(t, np.asarray(pert["x_true"])[:, k], color="c", lw=2, label=lab("perturbed"))
            ax.plot(t, np.asarray(pert["x_first_order"])[:, k], color="tab:orange", lw=1.3,
                    label=lab("first order x_n + ΠΔp"))
            ax.plot(t, np.asarray(pert["x_extended"])[:, k], color="tab:purple", lw=1.3, ls="-.",
                    label=lab("extended (eq. 20)"))
            for tau in pert["switch_times_predicted"]:
                ax.axvline(tau, color="tab:purple", lw=0.6, ls=":")
        for tau in data["switch_times"]:
            ax.axvline(tau, color="k", lw=0.6, ls=":")
        ax.set_ylabel(data["states"][k])
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title(f"{data['model']}: hybrid parametric sensitivity")
    axes[-1].set_xlabel("t [s]")
    return _png(fig)


def _constraint_panels(results: Sequence[dict]) -> "OrderedDict[str, list]":
    panels: "OrderedDict[str, list]" = OrderedDict()
    for res in results:
        for c in res["constraints"]:
            panels.setdefault(c["name"], [])
    return panels


def plan_figure(results: Sequence[dict], montecarlo: Sequence[dict] = ()) -> bytes:
    """Figs. 3–5: inputs, constraint values with their tubes, and replayed trials (thin)."""
    panels = _constraint_panels(results)
    n_u = len(results[0]["modes"][0]["u"][0])
    fig, axes = _figure(n_u + len(panels))
    mc_by_plan = list(montecarlo) + [None] * (len(results) - len(montecarlo))
    modes_seen = [res.get("formulation") for res in results]
    for index, (res, mc) in enumerate(zip(results, mc_by_plan)):
        colour = PLAN_COLOURS.get(res.get("formulation", "robust"), "k") \
            if len(set(modes_seen)) == len(modes_seen) else f"C{index}"
        loop = " closed loop" if res.get("feedback") else ""
        label = f"{res['problem']} {res.get('formulation')}{loop} (cost {res['cost']:.4g})"
        names = res.get("inputs", [])
        for j in range(n_u):
            ax = axes[j]
            for m, mode in enumerate(res["modes"]):
                t, u = np.asarray(mode["t"]), np.asarray(mode["u"])[:, j]
                ax.step(t, np.append(u, u[-1]), where="post", color=colour,
                        label=label if (m == 0 and j == 0) else None)
            for tube in res.get("input_tubes", []):    # the applied input's tube (feedback)
                if j < len(names) and tube["name"] == names[j]:
                    t, v, r = (np.asarray(tube[k]) for k in ("t", "value", "radius"))
                    ax.fill_between(t, v - r, v + r, color=colour, alpha=0.2, lw=0, step="post")
            ax.set_ylabel(names[j] if j < len(names) else f"input {j}")
        for ax, name in zip(axes[n_u:], panels):
            for c in (c for c in res["constraints"] if c["name"] == name):
                t, v, r = (np.asarray(c[k]) for k in ("t", "value", "radius"))
                ax.plot(t, v, color=colour, lw=2)
                ax.fill_between(t, v - r, v + r, color=colour, alpha=0.2, lw=0)
            if mc is not None:
                _draw_trials(ax, mc, name, colour)
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_ylabel(name)
    for res in results:
        for tau in res.get("mode_boundaries", [])[1:-1]:
            for ax in axes:
                ax.axvline(tau, color="0.5", lw=0.5, ls=":")
    title = results[0]["problem"]
    if montecarlo:
        title += "  —  " + ", ".join(f"{mc.get('failed')}/{mc.get('samples')} failed"
                                     for mc in montecarlo)
    axes[0].set_title(title)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("t [s]")
    return _png(fig)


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
            ax.plot(t, v, color=colour, lw=0.3, alpha=0.5)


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
    fig, axes = plt.subplots(len(results), 1, figsize=(10, 2.2 * len(results)), squeeze=False)
    for ax, res in zip(axes[:, 0], results):
        figure = stick_figure_of(res["model"])
        if figure is None:
            raise ValueError(f"model {res['model']} has no stick_figure(q) drawing")
        t = np.concatenate([m["t"] for m in res["modes"]])
        x = np.concatenate([m["x"] for m in res["modes"]])
        picks = np.unique(np.linspace(0, len(t) - 1, frames).round().astype(int))
        for n, idx in enumerate(picks):
            shift = 0.45 * n - x[idx][0]          # spread the frames along the strip
            for line in figure(np.asarray(x[idx])):
                pts = np.asarray(line["points"])
                ax.plot(pts[:, 0] + shift, pts[:, 1], color=line.get("colour", "k"),
                        lw=line.get("width", 1.5), marker=line.get("marker"), ms=2,
                        label=line.get("label") if n == 0 else None)
            ax.text(0.45 * n, 0.32, f"{t[idx]:.3f} s", ha="center", fontsize=7)
        ax.axhline(0.0, color="0.4", lw=1)
        ax.set_aspect("equal")
        ax.set_ylim(-0.03, 0.36)
        ax.set_yticks([])
        ax.set_xticks([])
        ax.set_title(f"{res['problem']} {res.get('formulation')}: cost {res['cost']:.4g}",
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    return _png(fig)


quadruped_snapshots = snapshots      # the name used before drawing came from the model


def _as_json(item):
    """A result object as its JSON (dicts and lists of them pass through, keys upgraded)."""
    if isinstance(item, (list, tuple)):
        return [_as_json(i) for i in item]
    if hasattr(item, "to_json"):
        item = item.to_json()
    if isinstance(item, dict) and item.get("kind") != "sensitivity" and "modes" in item:
        from sqp_robust.results import upgrade_result_keys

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
    ax = axes[0]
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
    ax.legend(loc="best")
    return _png(fig)
