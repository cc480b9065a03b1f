"""The uncertainty set and the sensitivity directions θ it spans (paper eqs. 5–7, Remark 2).

θ = (p[, x₀]): the parameters alone (Π), or the parameters and the initial state (Θ = [Π | Ψ]).
The set is E_p (an ellipsoid, or a box), times the initial-state set when the problem has one;
the worst first-order deviation of a scalar c over it is the tube radius ρ_c (eq. 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem


def tube_radius(pi_c: np.ndarray, delta: np.ndarray, norm: str = "ellipsoid") -> np.ndarray:
    """ρ_c (eq. 7) from Π_c (…, n_θ) and the half-widths Δθ_max (n_θ)."""
    scaled = pi_c * delta
    if norm == "ellipsoid":
        return np.sqrt(np.sum(scaled ** 2, axis=-1))
    if norm == "box":
        return np.sum(np.abs(scaled), axis=-1)
    raise ValueError(f"unknown tube norm {norm!r} (ellipsoid or box)")


def tube_radius_jacobian(pi_c: np.ndarray, pi_c_z: np.ndarray, delta: np.ndarray,
                         norm: str = "ellipsoid") -> np.ndarray:
    """∂ρ_c/∂z from Π_c (…, n_θ) and ∂Π_c/∂z (…, n_θ, n_z).

    Where ρ_c = 0 (e.g. at t = 0 with Π = 0) the radius is not differentiable; the zero
    subgradient is returned there.
    """
    if norm == "ellipsoid":
        rho = tube_radius(pi_c, delta, norm)
        weight = pi_c * delta ** 2
        safe = np.where(rho > 0, rho, 1.0)
        return np.where((rho > 0)[..., None],
                        (weight[..., None, :] @ pi_c_z)[..., 0, :] / safe[..., None], 0.0)
    if norm == "box":
        return ((np.sign(pi_c) * delta)[..., None, :] @ pi_c_z)[..., 0, :]
    raise ValueError(f"unknown tube norm {norm!r} (ellipsoid or box)")


@dataclass(frozen=True)
class UncertaintySet:
    """Δθ_max and the set's shape: θ = (p[, x₀]) split into independent groups.

    Each group is an ellipsoid (or box) of its own, and the set is their product, so the
    worst-case first-order deviation is the sum of the groups' radii (exact for the product
    set): ρ_c = Σ_g ‖(Π_c D)_g‖₂.  One group is the paper's E_p.
    """

    delta: np.ndarray
    norm: str = "ellipsoid"
    groups: tuple[slice, ...] = ()

    def _groups(self):
        return self.groups or (slice(0, self.delta.size),)

    def radius(self, pi_c: np.ndarray) -> np.ndarray:
        return sum(tube_radius(pi_c[..., g], self.delta[g], self.norm) for g in self._groups())

    def radius_jacobian(self, pi_c: np.ndarray, pi_c_z: np.ndarray) -> np.ndarray:
        return sum(tube_radius_jacobian(pi_c[..., g], pi_c_z[..., g, :], self.delta[g],
                                        self.norm) for g in self._groups())


@dataclass(frozen=True)
class SensitivitySpec:
    """What Θ is a sensitivity to: Θ₀ (n_x × n_θ) and p-selector S (n_p × n_θ), ∂p/∂θ = S.

    ``parameters(n_x, n_p)`` is Π alone; ``with_initial_state`` appends Ψ (Θ₀ = [0 | I]).
    """

    theta0: np.ndarray
    p_select: np.ndarray

    @staticmethod
    def parameters(n_x: int, n_p: int) -> "SensitivitySpec":
        return SensitivitySpec(np.zeros((n_x, n_p)), np.eye(n_p))

    @staticmethod
    def with_initial_state(n_x: int, n_p: int) -> "SensitivitySpec":
        return SensitivitySpec(np.hstack([np.zeros((n_x, n_p)), np.eye(n_x)]),
                               np.hstack([np.eye(n_p), np.zeros((n_p, n_x))]))

    @property
    def n_theta(self) -> int:
        return self.theta0.shape[1]


def uncertainty_of(problem: Problem, model: CompiledModel
                   ) -> tuple[SensitivitySpec, UncertaintySet]:
    """The sensitivity directions θ and the uncertainty set: p alone, or p and x₀ as two
    independent ellipsoids (boxes) whose radii add (Remark 2)."""
    if problem.x0_delta is None:
        return (SensitivitySpec.parameters(model.n_x, model.n_p),
                UncertaintySet(problem.delta_max, problem.tube))
    n_p = model.n_p
    return (SensitivitySpec.with_initial_state(model.n_x, n_p),
            UncertaintySet(np.concatenate([problem.delta_max, problem.x0_delta]), problem.tube,
                           (slice(0, n_p), slice(n_p, n_p + model.n_x))))
