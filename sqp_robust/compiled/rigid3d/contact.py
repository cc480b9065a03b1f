"""Contact-constrained dynamics of a 3-D rigid-body tree, with first derivatives (docs/urdf.md).

With the points in ``contacts`` held (3 rows each, world axes), the accelerations q̈ and the
contact forces λ solve the KKT system of the Lagrangian dynamics with constraints (the 3-D
form of the paper's stance dynamics):

    M(q, p) q̈ + h(q, q̇, p) = B u + J_c(q)ᵀ λ,      J_c(q) q̈ + J̇_c q̇ = 0,

that is K [q̈; λ] = [B u − h; −J̇_c q̇] with K = [[M, −J_cᵀ], [J_c, 0]].  Its derivatives in
y = (q, q̇, u, p) follow by differentiating both equations (the implicit-function theorem):
with ID(q, q̇, q̈, p) = M q̈ + h and γ(q, q̇, q̈) = J_c q̈ + J̇_c q̇ (the points' accelerations),

    K [∂q̈; ∂λ] = −[[ID_q − ∂(J_cᵀλ)/∂q, ID_q̇, −B, ID_p], [γ_q, γ_q̇, 0, 0]],

every partial one generated function (:mod:`~sqp_robust.compiled.rigid3d.generate`), evaluated at
the solution (q̈, λ).  Without contacts it is M q̈ = B u − h.  Second derivatives: with
F(w) = 0 the two equations in w = (q, q̇, q̈, λ, p) (u enters linearly) and s = (q̈, λ),
differentiating F(y, s(y)) = 0 twice gives

    K ∂²s[δ₁, δ₂] = −D²F[(δ₁, ∂s δ₁), (δ₂, ∂s δ₂)]

for directions δ in y, D²F the generated ``kkt_second`` (two forward tangents of the traced
equations); :meth:`RigidBodyDynamics.second_derivatives` evaluates it for every pair of unit
directions at once (batched).

The ZYX-Euler base is singular where the pitch θ is ±π/2 (the Euler-rate map to the angular
velocity has determinant cos θ, and M is singular there): :func:`euler_margin` is cos θ, and
:meth:`RigidBodyDynamics.constrained` refuses a state whose margin is below ``min_margin``
(:class:`EulerSingularityError`) rather than return an ill-conditioned solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.model import ModelError

PITCH = 4                       # the base's pitch in q (x, y, z, yaw, pitch, roll, joints…)


class EulerSingularityError(ModelError):
    """A state at (or too near) the ZYX-Euler singularity, pitch = ±π/2."""


def euler_margin(q) -> np.ndarray:
    """cos(pitch) of a floating-base state (..., n): 0 at the Euler singularity."""
    return np.cos(np.asarray(q, dtype=float)[..., PITCH])


@dataclass(frozen=True)
class ConstrainedDynamics:
    """q̈ (n,) and λ (3 k,) of the ``contacts`` (point indices), and, when asked for, their
    derivatives in y = (q, q̇, u, p): (n, 2n + n_u + n_p) and (3 k, 2n + n_u + n_p)."""

    acceleration: np.ndarray
    forces: np.ndarray
    contacts: tuple[int, ...]
    d_acceleration: Optional[np.ndarray] = None
    d_forces: Optional[np.ndarray] = None


class RigidBodyDynamics:
    """The generated functions of a tree (``generate.load``) with an actuation matrix B
    (n × n_u; default: every joint after a floating base's six coordinates actuated)."""

    def __init__(self, functions, actuation: Optional[np.ndarray] = None,
                 floating: bool = True, min_margin: float = 1e-6):
        self.f = functions
        n = functions.N
        if actuation is None:
            actuation = np.eye(n)[:, 6:] if floating else np.eye(n)
        self.actuation = np.asarray(actuation, dtype=float)
        if self.actuation.shape[0] != n:
            raise ModelError(f"actuation: expected {n} rows, got {self.actuation.shape[0]}")
        self.floating, self.min_margin = floating, float(min_margin)

    @property
    def n(self) -> int:
        return self.f.N

    def bias_forces(self, q, v, p) -> np.ndarray:
        """h(q, q̇, p) = C(q, q̇) q̇ + g(q, p)."""
        return self.f.inverse_dynamics(q, v, np.zeros(np.shape(q)), p)

    def check_state(self, q) -> None:
        if self.floating:
            margin = float(np.min(np.abs(euler_margin(q))))
            if margin < self.min_margin:
                raise EulerSingularityError(
                    f"q: base pitch {float(np.asarray(q)[PITCH]):.6g} rad is at the ZYX-Euler "
                    f"singularity (|cos pitch| = {margin:.3g} < {self.min_margin:g})")

    def constrained(self, q, v, u, p, contacts: Sequence[int] = (),
                    derivatives: bool = False) -> ConstrainedDynamics:
        """q̈ and λ at one state (1-d arrays), with their derivatives if asked for."""
        q, v, u, p = (np.asarray(x, dtype=float) for x in (q, v, u, p))
        self.check_state(q)
        contacts = tuple(int(c) for c in contacts)
        rows = [3 * c + k for c in contacts for k in range(3)]
        n, m = self.n, len(rows)
        J = self.f.point_jacobians(q).reshape(-1, n)[rows]
        K = np.zeros((n + m, n + m))
        K[:n, :n] = self.f.mass_matrix(q, p)
        K[:n, n:], K[n:, :n] = -J.T, J
        bias = self.f.point_accelerations(q, v, np.zeros(n)).reshape(-1)[rows]
        rhs = np.concatenate([self.actuation @ u - self.bias_forces(q, v, p), -bias])
        solution = np.linalg.solve(K, rhs)
        acc, lam = solution[:n], solution[n:]
        if not derivatives:
            return ConstrainedDynamics(acc, lam, contacts)
        full = np.zeros(3 * self.f.N_POINTS)
        full[rows] = lam
        d_id = self.f.inverse_dynamics_jac(q, v, acc, p)
        d_gamma = self.f.point_accelerations_jac(q, v, acc)[rows]
        n_u = self.actuation.shape[1]
        top = np.hstack([d_id[:, :n] - self.f.point_forces_jac(q, full), d_id[:, n:2 * n],
                         -self.actuation, d_id[:, 2 * n:]])
        bottom = np.hstack([d_gamma, np.zeros((m, n_u + len(p)))])
        d = np.linalg.solve(K, -np.vstack([top, bottom]))
        return ConstrainedDynamics(acc, lam, contacts, d[:n], d[n:])

    def second_derivatives(self, q, v, u, p, contacts: Sequence[int] = ()
                           ) -> tuple[np.ndarray, np.ndarray]:
        """∂²q̈/∂y² (n, n_y, n_y) and ∂²λ/∂y² (3 k, n_y, n_y), y = (q, q̇, u, p)."""
        first = self.constrained(q, v, u, p, contacts, derivatives=True)
        q, v, u, p = (np.asarray(x, dtype=float) for x in (q, v, u, p))
        n, n_u, n_p = self.n, self.actuation.shape[1], len(p)
        rows = [3 * c + k for c in first.contacts for k in range(3)]
        n_c, n_y = 3 * self.f.N_POINTS, 2 * n + n_u + n_p
        # each unit direction of y, in w = (q, v, a, lam, p): (n_y, 3n + n_c + n_p)
        w = np.zeros((n_y, 3 * n + n_c + n_p))
        w[np.arange(2 * n), np.arange(2 * n)] = 1.0
        w[2 * n + n_u + np.arange(n_p), 3 * n + n_c + np.arange(n_p)] = 1.0
        w[:, 2 * n:3 * n] = first.d_acceleration.T
        w[:, 3 * n + np.array(rows, dtype=int)] = first.d_forces.T
        full = np.zeros(n_c)
        full[rows] = first.forces
        j, k = np.triu_indices(n_y)
        d2F = self.f.kkt_second(q, v, first.acceleration, full, p, w[j], w[k])
        d2F = np.concatenate([d2F[:, :n], d2F[:, n:][:, rows]], axis=1)
        K = np.zeros((n + len(rows), n + len(rows)))
        K[:n, :n] = self.f.mass_matrix(q, p)
        J = self.f.point_jacobians(q).reshape(-1, n)[rows]
        K[:n, n:], K[n:, :n] = -J.T, J
        d2s = np.linalg.solve(K, -d2F.T)                    # (n + m, pairs)
        out = np.zeros((n + len(rows), n_y, n_y))
        out[:, j, k] = d2s
        out[:, k, j] = d2s
        return out[:n], out[n:]
