"""Figures (PNG via matplotlib): plans with their tubes and replays, Fig. 2, sweeps."""

from sqp_robust.common.lazy import lazy_exports

_FIGURES = ("render", "plan_figure", "sensitivity_figure", "snapshots", "quadruped_snapshots",
            "sweep_figure", "family_of", "leg_of", "plan_title", "constraint_families", "PAGE_WIDTH", "PLAN_COLOURS", "PLAN_NAMES")
__all__ = list(_FIGURES) + ["touchdown_figure"]
__getattr__, __dir__ = lazy_exports(__name__, {**{n: ".figures" for n in _FIGURES},
                                               "touchdown_figure": ".touchdown"})
