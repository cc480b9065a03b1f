"""What every figure shares: matplotlib set-up, the page and pixel limits, units on axes, the
names of plans (by formulation and tube) and legends kept off the data.

A figure is sized for a printed page — :data:`PAGE_WIDTH` wide, at most :data:`PAGE_HEIGHT`
tall — and rendered at :data:`DPI`, so that no side exceeds :data:`MAX_PIXELS`; matplotlib's
constrained layout places the legends outside the axes (beside the last column or below the
panels), never over a curve.
"""

from __future__ import annotations

import io

DPI = 150                 # px per inch of the PNG
PAGE_WIDTH = 7.2          # in: a two-column page width
PAGE_HEIGHT = 9.5         # in: the text height of a page
MAX_PIXELS = 2000         # px: the long side of any figure
ROW_HEIGHT = 1.6          # in per panel row, below the page height
PLAN_COLOURS = {"nominal": "#7b3294", "robust": "#2c7bb6", "zero_order": "#1a9641"}
LEG_COLOURS = {"front": "tab:blue", "rear": "tab:red"}   # as the stick figure (paper Fig. 5)
FORMULATION_NAMES = {"nominal": "nominal (baseline)", "robust": "robust",
                     "zero_order": "zero-order robust"}
FONT = 7                  # pt: tick labels and legends
LABEL_FONT = 8            # pt: axis labels and panel titles


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def page_size(rows: int, row_height: float = ROW_HEIGHT, width: float = PAGE_WIDTH,
              extra: float = 0.9) -> tuple[float, float]:
    """(width, height) in inches of ``rows`` panel rows plus ``extra`` (titles, legends),
    kept within the page height and :data:`MAX_PIXELS`."""
    height = min(row_height * rows + extra, PAGE_HEIGHT)
    limit = MAX_PIXELS / DPI
    return min(width, limit), min(height, limit)


def subplots(rows: int, cols: int = 1, row_height: float = ROW_HEIGHT,
             width: float = PAGE_WIDTH, extra: float = 0.9, **kwargs):
    """A figure of ``rows`` × ``cols`` panels (constrained layout), sized by :func:`page_size`."""
    fig, axes = pyplot().subplots(rows, cols, figsize=page_size(rows, row_height, width, extra),
                                  squeeze=False, layout="constrained", **kwargs)
    return fig, axes


def png(fig) -> bytes:
    """The figure as PNG bytes at :data:`DPI` (its size is figsize × DPI, never cropped)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    pyplot().close(fig)
    return buf.getvalue()


def with_unit(label: str, unit: str | None) -> str:
    return f"{label} [{unit}]" if unit else label


def units_of_json(data: dict) -> dict:
    """{name: unit} of a result or report: its own ``units`` (every result since the model
    API has them), else the built-in model's (``sqp_robust.models.units_of``)."""
    from sqp_robust.models import units_of

    return dict(data.get("units") or units_of(data.get("model", "")))


def tube_name(tube) -> str:
    """``first-order tube`` (the paper's: the string form ``"ellipsoid"``/``"box"``),
    ``contact-robust tube`` (``TubeOptions()``, the default) or ``custom tube`` — by what the
    result's ``tube`` entry holds (:attr:`~sqp_robust.problem.TubeOptions.name`)."""
    from sqp_robust.problem.schema import parse_tube

    if tube is None:
        return "first-order tube"
    try:
        return f"{parse_tube(tube)[1].name} tube"
    except ValueError:
        return "tube"


def plan_label(res: dict) -> str:
    """What a plan is, by formulation and — for a robust plan — by tube: ``nominal
    (baseline)``, ``robust, first-order tube``, ``robust, contact-robust tube`` (one name per
    concept: the demo's table, the README and the figures use these)."""
    formulation = res.get("formulation") or ("robust" if res.get("robust") else "nominal")
    label = FORMULATION_NAMES.get(formulation, str(formulation))
    if formulation != "nominal":
        label += f", {tube_name(res.get('tube'))}"
    if res.get("feedback"):
        label += ", closed loop"
    return label


def short_plan_label(res: dict) -> str:
    """A table column's name: ``nominal``, ``first-order``, ``contact-robust`` (robust plans
    by their tube), ``zero-order …``."""
    formulation = res.get("formulation") or ("robust" if res.get("robust") else "nominal")
    if formulation == "nominal":
        return "nominal"
    tube = tube_name(res.get("tube")).replace(" tube", "")
    return tube if formulation == "robust" else f"{formulation} {tube}"


def legend_beside(ax, handles=None, ncol: int = 1) -> None:
    """The axes' legend outside it, to the right (off the data); nothing if it has none."""
    if handles is None:
        handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  borderaxespad=0.0, fontsize=FONT, frameon=False, ncol=ncol,
                  handlelength=1.8)


def style_axes(axes) -> None:
    for ax in axes:
        ax.tick_params(labelsize=FONT)
        ax.yaxis.label.set_size(LABEL_FONT)
        ax.xaxis.label.set_size(LABEL_FONT)


def leg_of(name: str) -> str:
    """``front``/``rear`` for a quantity of one leg (prefix front_/rear_, suffix _f/_r)."""
    for leg in LEG_COLOURS:
        if name.startswith(f"{leg}_") or name.endswith(f"_{leg[0]}"):
            return leg
    return ""


def line_style(name: str, index: int) -> dict:
    """Legs coloured front/rear (paper Fig. 5), a ``_neg`` side dash-dotted; else C0, C1…"""
    leg = leg_of(name)
    colour = LEG_COLOURS[leg] if leg else f"C{index}"
    return {"color": colour, "ls": "-." if name.endswith("_neg") else "-"}


def panel_styles(names, alternate: bool = False) -> list[dict]:
    """:func:`line_style` of each name of one panel (``alternate``: every second name of a leg
    dashed, as the joints of one leg's inputs), unless two of them would look alike (a user
    model's ``z_f`` is not a front leg): then C0, C1, … in order."""
    from matplotlib.colors import to_hex

    styles = [line_style(name, i) for i, name in enumerate(names)]
    if alternate:
        for i, (name, style) in enumerate(zip(names, styles)):
            style["ls"] = "--" if i % 2 and leg_of(name) else "-"

    looks = {(to_hex(s["color"]), s["ls"]) for s in styles}
    if len(looks) < len(set(names)):
        styles = [{"color": f"C{i}", "ls": "-"} for i in range(len(names))]
    return styles


def as_json(item):
    """A result object as its JSON (dicts and lists of them pass through, keys upgraded)."""
    if isinstance(item, (list, tuple)):
        return [as_json(i) for i in item]
    if hasattr(item, "to_json"):
        item = item.to_json()
    if isinstance(item, dict) and item.get("kind") != "sensitivity" and "modes" in item:
        from sqp_robust.results.compat import upgrade_result_keys

        item = upgrade_result_keys(item)
    return item
