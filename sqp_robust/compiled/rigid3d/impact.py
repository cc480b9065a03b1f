"""3-D point contacts: plastic impacts of several feet and the inscribed friction pyramid.

**Plastic impact** (the paper's reset of a touchdown, eq. 13's Δ, in 3-D): the feet in
``contacts`` stop at once, q is continuous and

    M(q) (q̇⁺ − q̇⁻) = J_c(q)ᵀ Λ,      J_c(q) q̇⁺ = 0,

i.e. K [q̇⁺; Λ] = [M q̇⁻; 0] with the KKT matrix K of the contact dynamics.  Differentiating
both equations at the solution, with w = q̇⁺ − q̇⁻:

    K [∂q̇⁺; ∂Λ] = −[[∂(M w)/∂q − ∂(J_cᵀΛ)/∂q, −M, ∂(M w)/∂p], [∂(J_c q̇⁺)/∂q, 0, 0]]

in (q, q̇⁻, p), where ∂(M w)/∂(q, p) is the inverse dynamics' Jacobian at (q̇ = 0, q̈ = w)
minus its value at q̈ = 0 (gravity) and ∂(J_c q̇⁺)/∂q the points' acceleration Jacobian at
(q̇ = 0, q̈ = q̇⁺) — generated functions all.  Second derivatives (:func:`impact_second_derivatives`)
as for the contact dynamics: K ∂²s[δ₁, δ₂] = −D²G[(δ₁, ∂s δ₁), (δ₂, ∂s δ₂)], s = (q̇⁺, Λ), with
D²G from the generated ``kkt_second``: the first block is F₁ = M q̈ + h − Jᵀλ at (q, 0,
q̇⁺ − q̇⁻, Λ, p) minus gravity (F₁ at (q, 0, 0, 0, p)), the second F₂ = J q̈ + J̇ q̇ at
(q, 0, q̇⁺).

**Friction pyramid** (flat ground, normal +z): the Coulomb cone μ F_z ≥ ‖(F_x, F_y)‖ replaced
by the pyramid of ``facets`` faces inscribed in it — rows F_z ≥ 0 and, for facet i with
outward normal angle α_i = 2π i / facets,
μ cos(π / facets) F_z − cos α_i F_x − sin α_i F_y ≥ 0 (its edges lie on the cone).  Every row
is linear in the force, A F ≥ 0 (:func:`pyramid_matrix`), so its derivative is A ∂F: a force
the pyramid admits the cone admits, and the cone shrunk by cos(π / facets) is inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.model import ModelError


@dataclass(frozen=True)
class Impact:
    """q̇⁺ (n,) and the impulses Λ (3 k,) of ``contacts``; with derivatives in (q, q̇⁻, p):
    (n, 2n + n_p) and (3 k, 2n + n_p)."""

    velocity: np.ndarray
    impulses: np.ndarray
    contacts: tuple[int, ...]
    d_velocity: Optional[np.ndarray] = None
    d_impulses: Optional[np.ndarray] = None


def plastic_impact(dynamics, q, v, p, contacts: Sequence[int],
                   derivatives: bool = False) -> Impact:
    """The plastic impact of the points ``contacts`` of a
    :class:`~sqp_robust.compiled.rigid3d.contact.RigidBodyDynamics` at one state (1-d arrays)."""
    f = dynamics.f
    q, v, p = (np.asarray(x, dtype=float) for x in (q, v, p))
    dynamics.check_state(q)
    contacts = tuple(int(c) for c in contacts)
    if not contacts:
        raise ModelError("plastic_impact: no contacts (an impact needs at least one point)")
    rows = [3 * c + k for c in contacts for k in range(3)]
    n, m = f.N, len(rows)
    M = f.mass_matrix(q, p)
    J = f.point_jacobians(q).reshape(-1, n)[rows]
    K = np.zeros((n + m, n + m))
    K[:n, :n], K[:n, n:], K[n:, :n] = M, -J.T, J
    solution = np.linalg.solve(K, np.concatenate([M @ v, np.zeros(m)]))
    after, impulses = solution[:n], solution[n:]
    if not derivatives:
        return Impact(after, impulses, contacts)
    zero = np.zeros(n)
    d_mw = f.inverse_dynamics_jac(q, zero, after - v, p) - f.inverse_dynamics_jac(q, zero, zero, p)
    full = np.zeros(3 * f.N_POINTS)
    full[rows] = impulses
    n_p = len(p)
    top = np.hstack([d_mw[:, :n] - f.point_forces_jac(q, full), -M, d_mw[:, 2 * n:]])
    bottom = np.hstack([f.point_accelerations_jac(q, zero, after)[rows, :n],
                        np.zeros((m, n + n_p))])
    d = np.linalg.solve(K, -np.vstack([top, bottom]))
    return Impact(after, impulses, contacts, d[:n], d[n:])


def pyramid_matrix(mu: float, facets: int = 4) -> np.ndarray:
    """A ((facets + 1) × 3): the rows A F ≥ 0 of the inscribed friction pyramid (first row
    the normal force F_z, then one per facet; see the module docstring)."""
    if not (isinstance(facets, int) and facets >= 3):
        raise ModelError(f"facets: a friction pyramid has at least 3 facets, got {facets!r}")
    if not (math.isfinite(mu) and mu > 0):
        raise ModelError(f"mu: a friction coefficient is finite and > 0, got {mu!r}")
    alpha = 2 * np.pi * np.arange(facets) / facets
    rows = np.column_stack([-np.cos(alpha), -np.sin(alpha),
                            np.full(facets, mu * np.cos(np.pi / facets))])
    return np.vstack([[0.0, 0.0, 1.0], rows])


def pyramid_rows(forces, mu: float, facets: int = 4, d_forces=None):
    """The pyramid rows of every point's force (forces (…, 3 k) → (…, k (facets + 1))), and
    their derivatives A ∂F when ``d_forces`` (3 k × n_y) is given."""
    A = pyramid_matrix(mu, facets)
    forces = np.asarray(forces, dtype=float)
    k = forces.shape[-1] // 3
    rows = np.einsum("rj,...cj->...cr", A, forces.reshape(forces.shape[:-1] + (k, 3)))
    rows = rows.reshape(forces.shape[:-1] + (k * A.shape[0],))
    if d_forces is None:
        return rows
    blocks = np.asarray(d_forces, dtype=float).reshape(k, 3, -1)
    return rows, np.einsum("rj,cjy->cry", A, blocks).reshape(k * A.shape[0], -1)


def impact_second_derivatives(dynamics, q, v, p, contacts: Sequence[int]
                              ) -> tuple[np.ndarray, np.ndarray]:
    """∂²q̇⁺/∂y² (n, n_y, n_y) and ∂²Λ/∂y² (3 k, n_y, n_y), y = (q, q̇⁻, p)."""
    f = dynamics.f
    first = plastic_impact(dynamics, q, v, p, contacts, derivatives=True)
    q, v, p = (np.asarray(x, dtype=float) for x in (q, v, p))
    n, n_p, n_c = f.N, len(p), 3 * f.N_POINTS
    rows = [3 * c + k for c in first.contacts for k in range(3)]
    n_y = 2 * n + n_p
    j, k = np.triu_indices(n_y)
    eye = np.eye(n_y)

    def directions(a_part):             # unit directions of y in w = (q, v, a, lam, p)
        w = np.zeros((n_y, 3 * n + n_c + n_p))
        w[:, :n] = eye[:, :n]
        w[:, 2 * n:3 * n] = a_part
        w[:, 3 * n + np.array(rows, dtype=int)] = first.d_impulses.T
        w[:, 3 * n + n_c:] = eye[:, 2 * n:]
        return w

    zero, full = np.zeros(n), np.zeros(n_c)
    full[rows] = first.impulses
    jump = directions(first.d_velocity.T - eye[:, n:2 * n])   # d(q̇⁺ − q̇⁻)
    top = f.kkt_second(q, zero, first.velocity - v, full, p, jump[j], jump[k])[:, :n]
    gravity = directions(np.zeros((n_y, n)))
    gravity[:, 3 * n:3 * n + n_c] = 0.0
    top = top - f.kkt_second(q, zero, zero, np.zeros(n_c), p, gravity[j], gravity[k])[:, :n]
    after = directions(first.d_velocity.T)
    bottom = f.kkt_second(q, zero, first.velocity, full, p, after[j], after[k])[:, n:][:, rows]
    M = f.mass_matrix(q, p)
    J = f.point_jacobians(q).reshape(-1, n)[rows]
    K = np.zeros((n + len(rows), n + len(rows)))
    K[:n, :n], K[:n, n:], K[n:, :n] = M, -J.T, J
    d2s = np.linalg.solve(K, -np.hstack([top, bottom]).T)
    out = np.zeros((n + len(rows), n_y, n_y))
    out[:, j, k] = d2s
    out[:, k, j] = d2s
    return out[:n], out[n:]
