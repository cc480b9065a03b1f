"""Figures (PNG via matplotlib): plans with their tubes and replays, Fig. 2, sweeps."""

from sqp_robust.common.lazy import lazy_exports

_FIGURES = ("render", "plan_figure", "draw_plan", "family_of", "plan_title",
            "constraint_families", "state_groups", "input_groups", "PLAN_NAMES")
_COMMON = ("leg_of", "plan_label", "short_plan_label", "tube_name", "PAGE_WIDTH",
           "PAGE_HEIGHT", "MAX_PIXELS", "DPI", "PLAN_COLOURS", "units_of_json")
__all__ = list(_FIGURES + _COMMON) + ["sensitivity_figure", "draw_sensitivity", "snapshots",
                                      "quadruped_snapshots", "sweep_figure", "draw_sweep",
                                      "touchdown_figure", "snapshots_3d"]
__getattr__, __dir__ = lazy_exports(__name__, {
    **{n: ".figures" for n in _FIGURES}, **{n: ".common" for n in _COMMON},
    "sensitivity_figure": ".prediction", "draw_sensitivity": ".prediction",
    "draw_sweep": ".sweep", "snapshots": ".snapshots",
    "quadruped_snapshots": ".snapshots", "sweep_figure": ".sweep",
    "touchdown_figure": ".touchdown", "snapshots_3d": ".snapshots3d"})
