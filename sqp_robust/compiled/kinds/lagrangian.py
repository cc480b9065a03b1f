"""Lagrangian dynamics with holonomic contacts, and the plastic impact reset (PROBLEMS.md §3).

A Lagrangian mode is evaluated by solving the contact KKT system

    [ M   −J_cᵀ ] [ q̈ ]   [ Q       ]
    [ J_c   0   ] [ λ  ] = [ −J̇_c q̇ ]

numerically and differentiating it implicitly (K w_y = r_y − K_y w, and once more for w_yy),
so ẋ = (q̇, q̈) and the constraint functions c(y, λ(y)) have exact first and second
derivatives.  The plastic impact reset uses the same system with right-hand side (M q̇⁻, 0).
"""

from __future__ import annotations

from types import ModuleType
from typing import Optional

import numpy as np

from sqp_robust.compiled.evaluation import (
    Evaluation,
    SecondOrderStructure,
    apply_jacobian,
    group,
    implicit_solve,
    kkt_apply,
    kkt_block,
    on_pairs,
    pad_rows,
    reshape_matrix,
)


class LagrangianField:
    """M(q, p) q̈ = Q(x, u, p, t) + J_cᵀ λ, J_c q̈ + J̇_c q̇ = 0: the generated groups
    ``<mode>_M``, ``_Q`` and, with contacts, ``_J``, ``_Jdqd``."""

    kind = "lagrangian"

    def __init__(self, mode, module: ModuleType):
        self.n_q = mode.model.n_q
        self.contacts = mode.contacts
        self.n_lambda = len(mode.force_names)
        self.has_contact_forces = bool(self.contacts)
        self._M = group(module, f"{mode.name}_M")
        self._Q = group(module, f"{mode.name}_Q")
        if self.contacts:
            self._J = group(module, f"{mode.name}_J")
            self._Jdqd = group(module, f"{mode.name}_Jdqd")

    def mass_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        n_q = self.n_q
        return reshape_matrix(self._M(y, order), n_q, n_q)

    def contact_jacobian(self, y: np.ndarray, order: int) -> Evaluation:
        return reshape_matrix(self._J(y, order), self.n_lambda, self.n_q)

    def kkt_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        """K = [[M, −Jᵀ], [J, 0]] and its derivatives in y (just M without contacts)."""
        M = self.mass_matrix(y, order)
        if not self.contacts:
            return M
        J = self.contact_jacobian(y, order)
        axis = y.ndim - 1
        parts = [kkt_block(m, j, axis) if m is not None else None
                 for m, j in zip((M.value, M.jac, M.hess), (J.value, J.jac, J.hess))]
        return Evaluation(*parts)

    def accelerations(self, y: np.ndarray, order: int, kkt=None) -> Evaluation:
        """w = (q̈, λ) from the contact KKT system, with derivatives.

        ``kkt`` (order 2): a callable (M, J, r, order) → w with its derivatives that replaces
        the NumPy solve below (``sqp_robust.kernels.kkt_solver``, compiled; J is None without
        contacts); None: the NumPy reference.  Orders 0 and 1 (the nominal formulation, the
        replays, the value-only evaluations) keep the NumPy solve: their numbers stay those
        of the reference to the last bit (with the kernel at order 1 too, the nominal
        quadruped's solve ends two iterations later at the same cost to 1e-12, a round-off
        difference at its stopping test).

        Implicit differentiation as in :func:`implicit_solve`, but the derivative terms
        (∂K) w and (∂K) w_y are applied block-wise from ∂M and ∂J (:func:`_kkt_apply`) instead
        of assembling ∂K and ∂²K ((n, n, n_y, n_y) per point, the dominant cost otherwise).
        """
        if kkt is not None and order == 2 and self._structured():
            return self._structured_kkt(y, kkt)
        n_q, n_y = self.n_q, y.shape[-1]
        axis = y.ndim - 1
        M = self.mass_matrix(y, order)
        r = self._Q(y, order)
        J = None
        if self.contacts:
            J = self.contact_jacobian(y, order)
            b = self._Jdqd(y, order)
            K_value = kkt_block(M.value, J.value, axis)
            r = Evaluation(*[None if a is None else np.concatenate([a, -c], axis=axis)
                             for a, c in zip((r.value, r.jac, r.hess), (b.value, b.jac, b.hess))])
        else:
            K_value = M.value
        if order == 0:      # one right-hand side: a factorisation, not an inverse (the replay)
            return implicit_solve(Evaluation(K_value), r, 0)
        if kkt is not None and order == 2:
            return kkt(M, J, r, order)
        K_inv = np.linalg.inv(K_value)
        w = (K_inv @ r.value[..., None])[..., 0]
        qdd, lam = w[..., :n_q], w[..., n_q:]
        w_y = K_inv @ (r.jac - kkt_apply(M.jac, None if J is None else J.jac, qdd, lam))
        if order == 1:
            return Evaluation(w, w_y)

        def flat(a):
            return a.reshape(a.shape[:-2] + (n_y * n_y,))

        Kyy_w = kkt_apply(flat(M.hess), None if J is None else flat(J.hess), qdd, lam)
        Kyy_w = Kyy_w.reshape(Kyy_w.shape[:-1] + (n_y, n_y))
        qdd_y, lam_y = w_y[..., :n_q, :], w_y[..., n_q:, :]
        cross = apply_jacobian(M.jac, qdd_y)                     # (∂K) w_y, block-wise
        if J is not None:
            cross = np.concatenate([cross - apply_jacobian(J.jac, lam_y, first=True),
                                    apply_jacobian(J.jac, qdd_y)], axis=-3)
        rhs = r.hess - Kyy_w - cross - np.swapaxes(cross, -1, -2)
        w_yy = K_inv @ rhs.reshape(rhs.shape[:-2] + (n_y * n_y,))
        return Evaluation(w, w_y, w_yy.reshape(w_yy.shape[:-1] + (n_y, n_y)))

    def _structured(self) -> bool:
        groups = (self._M, self._Q) + ((self._J, self._Jdqd) if self.contacts else ())
        return all(g.structured for g in groups)

    def _structured_kkt(self, y: np.ndarray, kkt) -> Evaluation:
        """Order 2 through the compiled ``kkt`` with the generated structure: M, J, Q, J̇q̇
        at order 1 and their second derivatives on their structural pairs alone
        (:class:`~sqp_robust.compiled.evaluation.SecondOrderStructure`; the quadruped's M has
        none, J a few of its 23² pairs) — the numbers of the dense order-2 call, without
        its (…, n, n_y, n_y) arrays of zeros."""
        axis = y.ndim - 1
        M, r = self.mass_matrix(y, 1), self._Q(y, 1)
        second_M = [(self._M.hess_compact(y), self._M.hess_pairs)]
        second_r = [(self._Q.hess_compact(y), self._Q.hess_pairs)]
        J = None
        if self.contacts:
            J, b = self.contact_jacobian(y, 1), self._Jdqd(y, 1)
            r = Evaluation(np.concatenate([r.value, -b.value], axis=axis),
                           np.concatenate([r.jac, -b.jac], axis=axis))
            second_M.append((self._J.hess_compact(y), self._J.hess_pairs))
            second_r.append((-self._Jdqd.hess_compact(y), self._Jdqd.hess_pairs))
        pairs, r_pairs, first = self._structural_indices()
        MJ = on_pairs(second_M, pairs)
        n_mm = self.n_q * self.n_q
        lead = y.shape[:-1]
        structure = SecondOrderStructure(
            MJ[..., :n_mm, :].reshape(lead + (self.n_q, self.n_q, pairs.size)),
            MJ[..., n_mm:, :].reshape(lead + (self.n_lambda, self.n_q, pairs.size))
            if self.contacts else None,
            pairs, on_pairs(second_r, r_pairs), r_pairs, first)
        return kkt(M, J, r, 2, structure)

    def _structural_indices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The unions of the generated structure that :meth:`_structured_kkt` reads — the
        second-derivative pairs of (M, J), of (Q, J̇q̇), the first-derivative directions of
        (M, J) — properties of the generated code, so computed once per field (before: at
        every call, ~17 × 3 ``np.union1d`` per quadruped RTI); the same integer arrays."""
        found = getattr(self, "_indices", None)
        if found is None:        # without contacts M and Q alone (a union with themselves)
            J, Jdqd = (self._J, self._Jdqd) if self.contacts else (self._M, self._Q)
            found = tuple(np.union1d(a, b).astype(np.int64) for a, b in (
                (self._M.hess_pairs, J.hess_pairs), (self._Q.hess_pairs, Jdqd.hess_pairs),
                (self._M.jac_directions, J.jac_directions)))
            self._indices = found
        return found

    def dynamics(self, y: np.ndarray, order: int, kkt=None
                 ) -> tuple[Evaluation, Optional[Evaluation]]:
        """(ẋ, λ): ẋ = (q̇, q̈) and the contact forces λ (None without contacts); ``kkt`` as
        in :meth:`accelerations`."""
        n_q, n_y = self.n_q, y.shape[-1]
        w = self.accelerations(y, order, kkt)
        lead = y.shape[:-1]
        qd = y[..., n_q:2 * n_q]
        value = np.concatenate([qd, w.value[..., :n_q]], axis=-1)
        jac = hess = None
        if order >= 1:      # [selection of q̇; ∂q̈/∂y], filled in place (no concatenation)
            jac = np.zeros(lead + (2 * n_q, n_y))
            jac[..., np.arange(n_q), n_q + np.arange(n_q)] = 1.0
            jac[..., n_q:, :] = w.jac[..., :n_q, :]
        if order >= 2:      # [0; ∂²q̈/∂y²]
            hess = np.zeros(lead + (2 * n_q, n_y, n_y))
            hess[..., n_q:, :, :] = w.hess[..., :n_q, :, :]
        forces = None
        if self.contacts:
            forces = Evaluation(w.value[..., n_q:], None if w.jac is None else w.jac[..., n_q:, :],
                                None if w.hess is None else w.hess[..., n_q:, :, :])
        return Evaluation(value, jac, hess), forces


class PlasticReset:
    """q⁺ = q⁻; q̇⁺ from [[M, −Jᵀ], [J, 0]] (q̇⁺, Λ) = (M q̇⁻, 0), J of the target mode's
    contacts (every foot in contact after the impact).  Λ is the impact impulse of the ground
    on those feet, M(q̇⁺ − q̇⁻) = JᵀΛ (the force names with F → L: ``front_Lx``, …)."""

    kind = "plastic"

    def __init__(self, transition, module: ModuleType):
        self.transition = transition

    def _target(self):
        return self.transition.model.mode(self.transition.target).field

    def solve(self, y: np.ndarray, order: int) -> Evaluation:
        """w = (q̇⁺, Λ) of the impact KKT system at y⁻ and its derivatives in y⁻ (implicit,
        as :meth:`LagrangianField.accelerations`)."""
        target = self._target()
        n_q, n_y = target.n_q, y.shape[-1]
        lead = y.shape[:-1]
        K = target.kkt_matrix(y, order)
        M = target.mass_matrix(y, order)
        qd = y[..., n_q:2 * n_q]
        sel = np.zeros((n_q, n_y))
        sel[np.arange(n_q), n_q + np.arange(n_q)] = 1.0
        value = np.einsum("...ij,...j->...i", M.value, qd)
        jac = hess = None
        if order >= 1:
            jac = np.einsum("...ija,...j->...ia", M.jac, qd) + M.value @ sel
        if order >= 2:
            cross = np.einsum("...ija,jb->...iab", M.jac, sel)
            hess = np.einsum("...ijab,...j->...iab", M.hess, qd) + cross + np.swapaxes(cross, -1, -2)
        r = Evaluation(*[None if a is None else pad_rows(a, target.n_lambda, len(lead))
                         for a in (value, jac, hess)])
        return implicit_solve(K, r, order)

    def impulse(self, y: np.ndarray, order: int) -> Evaluation:
        """Λ (…, n_λ of the target mode) with its derivatives in y⁻."""
        n_q = self._target().n_q
        w = self.solve(y, order)
        return Evaluation(w.value[..., n_q:], None if w.jac is None else w.jac[..., n_q:, :],
                          None if w.hess is None else w.hess[..., n_q:, :, :])

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        n_q, n_y = self._target().n_q, y.shape[-1]
        lead = y.shape[:-1]
        w = self.solve(y, order)
        qsel = np.zeros(lead + (n_q, n_y))
        qsel[..., np.arange(n_q), np.arange(n_q)] = 1.0
        out_value = np.concatenate([y[..., :n_q], w.value[..., :n_q]], axis=-1)
        out_jac = None if order < 1 else np.concatenate([qsel, w.jac[..., :n_q, :]], axis=-2)
        out_hess = None if order < 2 else np.concatenate(
            [np.zeros(lead + (n_q, n_y, n_y)), w.hess[..., :n_q, :, :]], axis=-3)
        return Evaluation(out_value, out_jac, out_hess)
