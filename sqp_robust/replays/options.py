"""How a replay integrates: the accurate (error-controlled DOPRI5) or the plan-grid RK4 replay."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


class Integrator(str, Enum):
    """Which integrator a replay runs (a ``str``: ``"accurate"`` / ``"plan"`` compare equal)."""

    ACCURATE = "accurate"   # error-controlled DOPRI5, constraints monitored between steps
    PLAN = "plan"           # RK4 on the plan's own sub-step grid (diagnosis)


INTEGRATORS = tuple(i.value for i in Integrator)


@dataclass(frozen=True)
class IntegratorOptions:
    """How a replay integrates: ``accurate`` (error-controlled DOPRI5) or ``plan`` (RK4 grid).

    ``rtol``/``atol`` and ``monitor_points`` (constraint samples per step, refined between)
    apply to ``accurate``; ``max_steps`` bounds the accepted + rejected steps per sample.
    """

    integrator: Integrator = Integrator.ACCURATE
    rtol: float = 1e-8
    atol: float = 1e-9
    monitor_points: int = 8
    max_steps: int = 100_000

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got "
                             f"{self.integrator!r}")
        object.__setattr__(self, "integrator", Integrator(self.integrator))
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

    @classmethod
    def plan_grid(cls) -> "IntegratorOptions":
        """The plan-grid replay (RK4 on the plan's own sub-step grid)."""
        return cls(Integrator.PLAN)

    @property
    def accurate(self) -> bool:
        return self.integrator is Integrator.ACCURATE

    def to_json(self) -> dict:
        if not self.accurate:
            return {"integrator": Integrator.PLAN.value}
        return {"integrator": self.integrator.value, "rtol": self.rtol, "atol": self.atol,
                "monitor_points": self.monitor_points}
