"""The layout of a plan's decision vector z, its bounds and the problem file's initial guess.

z = (inputs of every interval of every mode, then one time step δt per mode): the decision
variables of the SQP (METHOD.md).  States are not decision variables.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sqp_robust.problem.description import Problem


@dataclass(frozen=True)
class PlanLayout:
    """The structure of a plan and the layout of its decision vector z.

    z = (u of mode 0 interval 0, …, u of the last mode's last interval, δt_0, …, δt_{M−1}).
    """

    modes: tuple[str, ...]
    intervals: tuple[int, ...]
    n_u: int
    substeps: int = 4

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def n_inputs(self) -> int:
        return sum(self.intervals) * self.n_u

    @property
    def n_z(self) -> int:
        return self.n_inputs + self.n_modes

    def input_offset(self, mode: int) -> int:
        return sum(self.intervals[:mode]) * self.n_u

    def input_index(self, mode: int, interval: int) -> slice:
        start = self.input_offset(mode) + interval * self.n_u
        return slice(start, start + self.n_u)

    def dt_index(self, mode: int) -> int:
        return self.n_inputs + mode

    def pack(self, inputs: Sequence[np.ndarray], dts: Sequence[float]) -> np.ndarray:
        parts = [np.asarray(u, dtype=float).reshape(-1) for u in inputs]
        return np.concatenate(parts + [np.asarray(dts, dtype=float)])

    def unpack(self, z: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        inputs = []
        for i, n in enumerate(self.intervals):
            start = self.input_offset(i)
            inputs.append(z[start:start + n * self.n_u].reshape(n, self.n_u))
        return inputs, z[self.n_inputs:].copy()

    def mode_boundaries(self, dts: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Planned start time of every mode, plus the end of the horizon (length M + 1)."""
        durations = np.asarray(self.intervals) * np.asarray(dts)
        return t0 + np.concatenate([[0.0], np.cumsum(durations)])

    def switch_times(self, dts: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Deprecated name of :meth:`mode_boundaries` (the M + 1 boundaries are not the M − 1
        switch instants)."""
        warnings.warn("PlanLayout.switch_times is deprecated; use mode_boundaries",
                      DeprecationWarning, stacklevel=2)
        return self.mode_boundaries(dts, t0)


def plan_layout(problem: Problem) -> PlanLayout:
    """The decision-vector layout of ``problem``."""
    model = problem.compiled_model()
    return PlanLayout(problem.mode_names, tuple(m.intervals for m in problem.modes), model.n_u,
                      problem.substeps)


def initial_guess(problem: Problem) -> np.ndarray:
    """z of the problem file's initial guess."""
    return plan_layout(problem).pack([m.guess_u for m in problem.modes],
                                     [m.guess_dt for m in problem.modes])


def decision_bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of z: input bounds per interval, δt bounds per mode."""
    lower = np.concatenate([np.tile(m.u_lower, m.intervals) for m in problem.modes]
                           + [np.array([m.dt_bounds[0] for m in problem.modes])])
    upper = np.concatenate([np.tile(m.u_upper, m.intervals) for m in problem.modes]
                           + [np.array([m.dt_bounds[1] for m in problem.modes])])
    return lower, upper
