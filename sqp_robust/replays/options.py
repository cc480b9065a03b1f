"""How a replay integrates, named by method: error-controlled DOPRI5 (the accurate replay) or
RK4 on the plan's own grid.  The values ``"accurate"`` and ``"plan"`` are the CLI's and the
JSON's (``montecarlo --integrator``), unchanged."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import Enum

import numpy as np


class Integrator(str, Enum):
    """Which integrator a replay runs, by method (a ``str``: ``"accurate"`` / ``"plan"``, the
    CLI and JSON values, compare equal).  ``ACCURATE`` and ``PLAN`` are the 0.2 names of
    the same members (aliases)."""

    DOPRI5 = "accurate"     # error-controlled DOPRI5, constraints monitored between steps
    RK4_GRID = "plan"       # RK4 on the plan's own sub-step grid (diagnosis)
    ACCURATE = "accurate"   # 0.2 names (aliases of the members above)
    PLAN = "plan"


INTEGRATORS = tuple(i.value for i in Integrator)


@dataclass(frozen=True)
class IntegratorOptions:
    """How a replay integrates: DOPRI5 (error-controlled, the default; value ``accurate``) or
    RK4 on the plan's grid (:meth:`rk4_grid`; value ``plan``).

    ``rtol``/``atol`` and ``monitor_points`` (constraint samples per step, refined between)
    apply to DOPRI5; ``max_steps`` bounds the accepted + rejected steps per sample.
    """

    integrator: Integrator = Integrator.DOPRI5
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
    def rk4_grid(cls) -> "IntegratorOptions":
        """RK4 on the plan's own sub-step grid (the plan-grid replay)."""
        return cls(Integrator.RK4_GRID)

    @classmethod
    def plan_grid(cls) -> "IntegratorOptions":
        """Deprecated name of :meth:`rk4_grid` (until 0.4)."""
        warnings.warn("IntegratorOptions.plan_grid() is deprecated since sqp-robust 0.3; use "
                      "IntegratorOptions.rk4_grid()", DeprecationWarning, stacklevel=2)
        return cls.rk4_grid()

    @property
    def is_dopri5(self) -> bool:
        """The error-controlled DOPRI5 replay (the accurate one)."""
        return self.integrator is Integrator.DOPRI5

    @property
    def accurate(self) -> bool:
        """Deprecated name of :attr:`is_dopri5` (until 0.4)."""
        warnings.warn("IntegratorOptions.accurate is deprecated since sqp-robust 0.3; use "
                      "IntegratorOptions.is_dopri5", DeprecationWarning, stacklevel=2)
        return self.is_dopri5

    def to_json(self) -> dict:
        if not self.is_dopri5:
            return {"integrator": Integrator.RK4_GRID.value}
        return {"integrator": self.integrator.value, "rtol": self.rtol, "atol": self.atol,
                "monitor_points": self.monitor_points}
