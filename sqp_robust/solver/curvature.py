"""Steps that see the constraints: a secant correction of the Gauss–Newton Hessian.

The QP's Hessian is Gauss–Newton on the cost's least-squares residuals, H_GN = 2 JᵀJ / J_s.
The Hessian of the Lagrangian differs from it by the residuals' curvature and the rows'
curvature, Σ λ ∇²(c − ρ − β) (and the guards'): both invisible to H_GN, so that on a curved
constraint boundary the first-order SQP converges only linearly.

:class:`Curvature` corrects H_GN along the last step only.  From the structured secant
(Dennis, Martínez and Tapia) of the step s = Δz (scaled variables),

    y# = (2/J_s)(J_{k+1} − J_k)ᵀ r_{k+1} − (A_{k+1} − A_k)ᵀ λ,

(J the residual Jacobian, A the scaled constraint Jacobians, λ the QP's multipliers of the
step), the curvature error along s is μ = sᵀy#/sᵀs, and the next QP's Hessian is

    H = H_GN + μ ŝŝᵀ,   ŝ = s/‖s‖,

a negative μ bounded so that the QP still has a minimum on the rows the last step found
active (the guards, the inequality rows with a positive multiplier, the variables at a step
bound): with Z a basis of their null space, at least :data:`KEEP` of the curvature that
ZᵀHZ has along Zᵀŝ is left.  Where H + μŝŝᵀ is then not positive definite on the whole space
(the dense QP needs it), σAᵀA is added over those rows, σ the smallest power of 4 that makes
it so (the augmented Lagrangian's convexification, Nocedal & Wright §17.3: on {A d = −c} it
adds a constant, so a step with the same active rows is unchanged).

The bound is taken on the active rows' null space, not on the whole space, because H_GN is
nearly singular along a time step that the cost sees only through the terminal residual:
there a whole-space bound is about the regularisation and switches the correction off.  A
rank-one correction along the step rather than a full quasi-Newton matrix: damped BFGS and
SR1 updates of the whole (indefinite) Lagrangian Hessian took more iterations than
Gauss–Newton alone.  The first-order tube keeps Gauss–Newton (``solver.hessian: "auto"``),
so that its plans stay those of REFERENCE-COUNTS.  The measurements behind these choices:
``docs/notes/2026-12-24-contact-robust-measurements.md``.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.problem.description import HESSIANS, Problem
from sqp_robust.solver.nlp import NLPValues

KEEP = 0.5       # a negative correction leaves at least this share of the curvature along ŝ
ACTIVE_MULTIPLIER = 1e-8   # relative: a row with a larger QP multiplier counts as active
CONVEXIFICATION_STEPS = 30  # σ = σ₀·4ʲ, j < this (σ₀ = max(1, trace H / n))
AUTO_CONTACT_ROBUST = "secant"   # what ``solver.hessian: "auto"`` runs on the contact-robust tube


def row_basis(A: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the rows of A (r × n, r its numerical rank)."""
    if not A.shape[0]:
        return A
    _, singular, vt = np.linalg.svd(A, full_matrices=False)
    return vt[:int((singular > 1e-9 * singular[0]).sum())]


def reduced_inverse_curvature(H: np.ndarray, rows: np.ndarray, s: np.ndarray) -> float:
    """sᵀZ(ZᵀHZ)⁻¹Zᵀs with Z a basis of {d : rows d = 0} (``rows`` orthonormal, from
    :func:`row_basis`): sᵀd of the KKT system [H rowsᵀ; rows 0] [d; λ] = [s; 0]."""
    n, m = H.shape[0], rows.shape[0]
    kkt = np.block([[H, rows.T], [rows, np.zeros((m, m))]])
    return float(s @ np.linalg.solve(kkt, np.concatenate([s, np.zeros(m)]))[:n])


class Curvature:
    """The rank-one secant correction along the last step (module docstring)."""

    def __init__(self):
        self.direction: Optional[np.ndarray] = None    # ŝ
        self.mu = 0.0
        self.cost_scale = 1.0
        self.active_rows = np.zeros(0, dtype=np.int64)    # inequality rows active in the step
        self.active_bounds = np.zeros(0, dtype=np.int64)  # variables at a step bound

    def active_jacobian(self, A_eq: np.ndarray, A_in: np.ndarray) -> np.ndarray:
        """The (scaled) rows the last step found active, at the current linearisation."""
        n = A_in.shape[1]
        bounds = np.zeros((self.active_bounds.size, n))
        bounds[np.arange(self.active_bounds.size), self.active_bounds] = 1.0
        return np.vstack([A_eq, A_in[self.active_rows], bounds])

    def corrected(self, H: np.ndarray, scaling, A_eq: Optional[np.ndarray] = None,
                  A_in: Optional[np.ndarray] = None) -> np.ndarray:
        """H + μ ŝŝᵀ (μ rescaled with the cost scale), positive definite: a negative μ is
        kept above −(1 − :data:`KEEP`)/(ŝ_Zᵀ(ZᵀHZ)⁻¹ŝ_Z) on the null space Z of the last
        step's active rows (the whole space without ``A_eq``/``A_in``), and σAᵀA over
        those rows added where the sum is not positive definite (module docstring)."""
        if self.direction is None:
            return H
        s = self.direction
        mu = self.mu * self.cost_scale / scaling.cost
        if mu >= 0:
            return H + mu * np.outer(s, s)
        n = H.shape[0]
        A = np.zeros((0, n)) if A_eq is None or A_in is None else self.active_jacobian(A_eq,
                                                                                    A_in)
        rows = row_basis(A)
        mu = bounded_negative(H, mu, s, rows)
        if mu is None:
            return H                       # the step lies in the active rows' range
        return convexified(H + mu * np.outer(s, s), H, A)

    def update(self, old: NLPValues, step, new: NLPValues, scaling) -> None:
        """The secant pair of the step from ``old`` to ``new`` (``step`` its Direction)."""
        pair = secant_pair(old, step, new, scaling)
        if pair is None:
            return
        s, y = pair
        ss = float(s @ s)
        self.direction = s / np.sqrt(ss)
        self.mu = float(s @ y) / ss
        self.cost_scale = scaling.cost
        self.active_rows, self.active_bounds = active_sets(step)


class MultiSecant(Curvature):
    """``solver.hessian: "multi_secant"``: the correction on the span of the last
    :data:`MEMORY` steps instead of the last one alone (issue 33: the linear tails of the
    rank-one correction).  With S = [s₁ … s_k] the kept steps (scaled), Y# their y# (module
    docstring) and S = QR,

        H = H_GN + Q M Qᵀ,   M = R⁻ᵀ sym(SᵀY#) R⁻¹,

    the symmetric matrix on span S whose quadratic form along every kept step is that
    step's measured curvature error sᵢᵀy#ᵢ (and sᵢᵀ E sⱼ the mean of sᵢᵀy#ⱼ and sⱼᵀy#ᵢ); for
    k = 1 it is the rank-one μŝŝᵀ.  Steps are kept newest first while each adds a direction
    (its part orthogonal to the newer kept ones at least :data:`INDEPENDENT` of its length),
    so that a tail of nearly parallel steps keeps one of them, not an ill-conditioned R.
    M's negative eigen-directions are bounded one at a time as the rank-one correction's
    (:func:`bounded_negative`, on the last step's active rows) and the sum convexified as
    it is (:func:`convexified`)."""

    MEMORY = 6
    INDEPENDENT = 0.2
    TAIL_STEP = 1e-2     # only steps this short (scaled, ∞-norm) are kept: the tail's

    def __init__(self):
        super().__init__()
        self.pairs: list[tuple[np.ndarray, np.ndarray, float]] = []   # (s, y#, J_s), oldest first

    def update(self, old: NLPValues, step, new: NLPValues, scaling) -> None:
        pair = secant_pair(old, step, new, scaling)
        if pair is None:
            return
        super().update(old, step, new, scaling)
        self.keep(pair[0], pair[1], scaling.cost)

    def keep(self, s: np.ndarray, y: np.ndarray, cost: float) -> None:
        """Remember the pair (s, y#) measured at the cost scale ``cost``: the last
        :data:`MEMORY` of a tail; a step above :data:`TAIL_STEP` forgets them all (far from
        the limit, the rank-one correction alone)."""
        if np.abs(s).max() > self.TAIL_STEP:
            self.pairs = []
            return
        self.pairs = (self.pairs + [(s, y, cost)])[-self.MEMORY:]

    def subspace(self, cost: float) -> tuple[np.ndarray, np.ndarray]:
        """(U, λ): the correction Q M Qᵀ = U diag(λ) Uᵀ (orthonormal U) at the cost scale
        ``cost``, from the kept steps (class docstring)."""
        steps, errors, basis = [], [], []
        for s, y, scale in reversed(self.pairs):
            rest = s - sum((q @ s) * q for q in basis) if basis else s
            if np.linalg.norm(rest) < self.INDEPENDENT * np.linalg.norm(s):
                continue
            basis.append(rest / np.linalg.norm(rest))
            steps.append(s)
            errors.append(y * scale / cost)
        S, Y = np.array(steps).T, np.array(errors).T
        Q, R = np.linalg.qr(S)
        T = S.T @ Y
        R_inv = np.linalg.inv(R)
        M = R_inv.T @ (0.5 * (T + T.T)) @ R_inv
        lam, V = np.linalg.eigh(0.5 * (M + M.T))
        return Q @ V, lam

    def corrected(self, H: np.ndarray, scaling, A_eq: Optional[np.ndarray] = None,
                  A_in: Optional[np.ndarray] = None) -> np.ndarray:
        if not self.pairs:
            return super().corrected(H, scaling, A_eq, A_in)
        U, lam = self.subspace(scaling.cost)
        corrected = H + (U[:, lam > 0] * lam[lam > 0]) @ U[:, lam > 0].T
        if not (lam < 0).any():
            return corrected
        n = H.shape[0]
        A = np.zeros((0, n)) if A_eq is None or A_in is None else self.active_jacobian(A_eq,
                                                                                    A_in)
        rows = row_basis(A)
        for k in np.flatnonzero(lam < 0):
            mu = bounded_negative(corrected, float(lam[k]), U[:, k], rows)
            if mu is not None:
                corrected = corrected + mu * np.outer(U[:, k], U[:, k])
        return convexified(corrected, H, A)


def secant_pair(old: NLPValues, step, new: NLPValues, scaling):
    """(s, y#) of the step from ``old`` to ``new`` in scaled variables (module docstring),
    or None where it carries no curvature (a restoration step, a point not linearised, no
    motion, a non-finite y#)."""
    if step.restoration or not (new.linearised and old.linearised):
        return None
    v = scaling.variables
    s = (new.z - old.z) / v
    if not float(s @ s) > 0:
        return None
    A_eq = scaling.eq_rows[:, None] * new.guards_z * v
    A_in = scaling.in_rows[:, None] * new.tightened_z * v
    y = ((2.0 / scaling.cost) * ((new.residual_z - old.residual_z) * v).T @ new.residual
         - (A_eq - step.A_eq).T @ step.qp.dual_eq - (A_in - step.A_in).T @ step.qp.dual_in)
    if not np.all(np.isfinite(y)):
        return None
    return s, y


def active_sets(step) -> tuple[np.ndarray, np.ndarray]:
    """The inequality rows with a positive QP multiplier and the variables at a step bound
    in ``step`` (the rows a correction's bound and convexification see)."""
    dual = step.qp.dual_in
    rows = np.flatnonzero(dual > ACTIVE_MULTIPLIER * (1.0 + dual.max(initial=0)))
    d, tol = step.d, 1e-9 * (1.0 + np.abs(step.d).max(initial=0))
    return rows, np.flatnonzero((d <= step.d_lower + tol) | (d >= step.d_upper - tol))


def bounded_negative(H: np.ndarray, mu: float, s: np.ndarray, rows: np.ndarray):
    """A negative curvature correction μ along the unit vector s, kept above
    −(1 − :data:`KEEP`)/(sᵀZ(ZᵀHZ)⁻¹Zᵀs) on the null space Z of ``rows`` (orthonormal);
    None where s lies in the rows' range (nothing to bound it on)."""
    s_free = s - rows.T @ (rows @ s)          # s's part in the active rows' null space
    if not float(s_free @ s_free) > 1e-24:
        return None
    return max(mu, -(1.0 - KEEP) / reduced_inverse_curvature(H, rows, s))


def convexified(corrected: np.ndarray, H: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``corrected`` if positive definite, else with σAᵀA added (σ = σ₀·4ʲ, the smallest
    that makes it so: the augmented Lagrangian's convexification over the active rows A);
    ``H`` (no correction) where none does."""
    if _positive_definite(corrected):
        return corrected
    gram = A.T @ A
    sigma = max(1.0, float(np.trace(H)) / H.shape[0])
    for _ in range(CONVEXIFICATION_STEPS):
        if _positive_definite(corrected + sigma * gram):
            return corrected + sigma * gram
        sigma *= 4.0
    return H                           # numerically not positive definite: no correction


def _positive_definite(H: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return False
    return True


def curvature_for(problem: Problem, formulation: str) -> Optional[Curvature]:
    """The correction the problem's ``solver.hessian`` asks for (``auto``: on the
    contact-robust tube of a robust solve with robust constraints; Gauss–Newton alone on the
    first-order tube and in nominal solves), or None."""
    choice = problem.solver.hessian
    if choice not in HESSIANS:
        raise ValueError(f"solver.hessian must be one of {', '.join(HESSIANS)}, got {choice!r}")
    if choice == "auto":
        contact_robust = (not problem.tube_options.is_first_order and formulation != "nominal"
                          and any(c.tightened for c in problem.constraints))
        choice = AUTO_CONTACT_ROBUST if contact_robust else "gauss_newton"
    if choice == "multi_secant":
        return MultiSecant()
    return Curvature() if choice == "secant" else None
