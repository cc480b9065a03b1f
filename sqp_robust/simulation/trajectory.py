"""What a planned simulation records: per mode x, Θ and their z-tangents at every RK4 sub-step
point, per switch the guard, reset and saltation; and the errors a simulation reports."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledTransition
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec


class SimulationError(ArithmeticError):
    """The planned simulation failed numerically; the message names where."""


class TransversalityError(SimulationError):
    """g_t + g_x fᵃ ≈ 0 at a planned switch (eq. 10): the sensitivity reset (13) is undefined."""


class NonFiniteStateError(SimulationError):
    """The state or its sensitivity became NaN/Inf (message: mode, interval, time)."""


class SingularStateError(SimulationError):
    """The plan reaches a state its coordinates cannot represent: a 3-D floating base at the
    ZYX-Euler singularity, pitch ±π/2 (message: mode, time, pitch)."""


# what a plan's evaluation may raise when it breaks down numerically (reported, not a bug)
NUMERICAL_FAILURES = (SimulationError, FloatingPointError, np.linalg.LinAlgError)


@dataclass
class ModeTrajectory:
    """Everything recorded in one mode; arrays over (interval k, sub-step point s = 0…S)."""

    name: str
    index: int
    dt: float
    t: np.ndarray                     # (N, S+1) absolute times of the sub-step points
    x: np.ndarray                     # (N, S+1, n_x)
    theta: Optional[np.ndarray]       # (N, S+1, n_x, n_θ)
    x_z: Optional[np.ndarray]         # (N, S+1, n_x, n_z)
    theta_z: Optional[np.ndarray]     # (N, S+1, n_x, n_θ, n_z)
    t_z: Optional[np.ndarray]         # (N, S+1, n_z); None when read back from a file
    inputs: np.ndarray                # (N, n_u) feed-forward inputs
    theta_u: Optional[np.ndarray] = None    # (N, S+1, n_u, n_θ) input sensitivity (feedback)
    theta_u_z: Optional[np.ndarray] = None  # (N, S+1, n_u, n_θ, n_z)

    @property
    def nodes(self) -> np.ndarray:
        """x at the N + 1 nodes."""
        return np.concatenate([self.x[:, 0], self.x[-1:, -1]], axis=0)

    @property
    def node_times(self) -> np.ndarray:
        return np.concatenate([self.t[:, 0], self.t[-1:, -1]])


@dataclass
class SwitchRecord:
    """One planned switch: the guard at the end of the source mode and the reset state."""

    transition: CompiledTransition
    guard: float
    guard_z: Optional[np.ndarray]
    x_minus: np.ndarray
    x_plus: np.ndarray
    theta_minus: Optional[np.ndarray]
    theta_plus: Optional[np.ndarray]
    saltation: Optional[np.ndarray]
    dtau_dtheta: Optional[np.ndarray]   # eq. 15: Δτ = dtau_dtheta · Δθ


@dataclass
class PlannedTrajectory:
    modes: list[ModeTrajectory]
    switches: list[SwitchRecord]
    p: np.ndarray
    sensitivity: Optional[SensitivitySpec]
    layout: PlanLayout
    final_x: np.ndarray = field(default=None)
    final_x_z: Optional[np.ndarray] = None
    final_theta: Optional[np.ndarray] = None

    def point_inputs(self, i: int) -> np.ndarray:
        mode = self.modes[i]
        return np.repeat(mode.inputs[:, None, :], mode.t.shape[1], axis=1)


class DecisionTangents:
    """Dense forward-mode tangent helpers for the decision vector z."""

    def __init__(self, layout: PlanLayout):
        self.layout = layout
        self.n_z = layout.n_z

    def input(self, mode: int, interval: int, n_u: int) -> np.ndarray:
        uz = np.zeros((n_u, self.n_z))
        sl = self.layout.input_index(mode, interval)
        uz[np.arange(n_u), np.arange(sl.start, sl.stop)] = 1.0
        return uz

    def unit(self, index: int, scale: float = 1.0) -> np.ndarray:
        e = np.zeros(self.n_z)
        e[index] = scale
        return e
