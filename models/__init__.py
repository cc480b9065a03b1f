"""Built-in hybrid models.

Each ``<name>.py`` here defines ``build_model() -> HybridModel`` in SymPy; its generated NumPy
module lives in ``generated/<name>.py`` (``sqp-robust codegen <name>`` writes it).
"""

BUILTIN_MODELS = {
    "bouncing_ball": "Ball under a constant force bouncing on an uncertain surface (paper §IV-A)",
    "slip_hopper": "Vertical spring-loaded inverted pendulum hopper, flight→stance (paper §V-A)",
    "planar_quadruped": "Planar quadruped with parallel-elastic joints landing, "
                        "flight→front→double stance (paper §V-B)",
}


def stick_figure_of(name: str):
    """The model's drawing for stick-figure plots: ``stick_figure(q)`` of its definition
    module (a list of {points, colour, width, label} polylines), or None if it has none."""
    if name not in BUILTIN_MODELS:
        return None
    import importlib

    return getattr(importlib.import_module(f"sqp_robust.models.{name}"), "stick_figure", None)


def units_of(model) -> dict:
    """Units of a model's named quantities (states, inputs, parameters, constraints), for axis
    labels: ``model`` is a compiled or symbolic model (its declared ``units``, from
    ``make_model(units=...)``, user models included) or a built-in model's name (the ``UNITS``
    dict of its definition module); {} for a name that is not a built-in."""
    declared = getattr(model, "units", None)
    if declared is not None:
        return dict(declared)
    if model not in BUILTIN_MODELS:
        return {}
    import importlib

    return dict(getattr(importlib.import_module(f"sqp_robust.models.{model}"), "UNITS", {}))


class UnknownModelError(KeyError):
    """No built-in model of that name."""

    def __str__(self) -> str:
        name = self.args[0] if self.args else ""
        return f"unknown model {name!r} (built-in models: {', '.join(sorted(BUILTIN_MODELS))})"
