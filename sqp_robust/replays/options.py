"""How a replay integrates: the accurate (error-controlled DOPRI5) or the plan-grid RK4 replay."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INTEGRATORS = ("accurate", "plan")


@dataclass(frozen=True)
class IntegratorOptions:
    """How a replay integrates: ``accurate`` (error-controlled DOPRI5) or ``plan`` (RK4 grid).

    ``rtol``/``atol`` and ``monitor_points`` (constraint samples per step, refined between)
    apply to ``accurate``; ``max_steps`` bounds the accepted + rejected steps per sample.
    """

    integrator: str = "accurate"
    rtol: float = 1e-8
    atol: float = 1e-9
    monitor_points: int = 8
    max_steps: int = 100_000

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got "
                             f"{self.integrator!r}")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.monitor_points < 2 or self.max_steps < 1:
            raise ValueError("monitor_points must be ≥ 2 and max_steps ≥ 1")

    def tighter(self, factor: float = 10.0) -> "IntegratorOptions":
        """The same options with rtol and atol divided by ``factor``."""
        return IntegratorOptions(self.integrator, self.rtol / factor, self.atol / factor,
                                 self.monitor_points, self.max_steps * int(np.ceil(factor)))

    def to_json(self) -> dict:
        if self.integrator == "plan":
            return {"integrator": "plan"}
        return {"integrator": self.integrator, "rtol": self.rtol, "atol": self.atol,
                "monitor_points": self.monitor_points}
