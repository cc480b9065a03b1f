"""Numerical face of a model: the generated NumPy module wrapped per mode and transition.

Following Crocoddyl's split, a :class:`CompiledModel` holds what is fixed (dimensions, names,
the generated functions); each evaluation returns a fresh :class:`Evaluation` (value, first and
second derivatives in y = (x, u, p, t)).  No SymPy is imported at run time.

Lagrangian modes are evaluated by solving the contact KKT system

    [ M   −J_cᵀ ] [ q̈ ]   [ Q       ]
    [ J_c   0   ] [ λ  ] = [ −J̇_c q̇ ]

numerically and differentiating it implicitly (K w_y = r_y − K_y w, and once more for w_yy),
so ẋ = (q̇, q̈) and the constraint functions c(y, λ(y)) have exact first and second derivatives.
The plastic impact reset uses the same system with right-hand side (M q̇⁻, 0).
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Callable, Optional

import numpy as np

from sqp_robust.models import BUILTIN_MODELS, UnknownModelError


@dataclass(frozen=True)
class Evaluation:
    """A vector function and its derivatives at a batch of points y (…, n_y).

    ``value`` (…, n), ``jac`` (…, n, n_y) or None, ``hess`` (…, n, n_y, n_y) or None.
    (The contact forces λ of a Lagrangian mode are a second Evaluation: see
    :meth:`CompiledMode.dynamics`.)
    """

    value: np.ndarray
    jac: Optional[np.ndarray] = None
    hess: Optional[np.ndarray] = None


@dataclass(frozen=True)
class _Group:
    """value / Jacobian / Hessian functions of one generated expression group."""

    value: Callable
    jac: Callable
    hess: Callable

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        return Evaluation(self.value(y), self.jac(y) if order >= 1 else None,
                          self.hess(y) if order >= 2 else None)


def _group(module: ModuleType, name: str) -> _Group:
    return _Group(getattr(module, name), getattr(module, f"{name}_jac"),
                  getattr(module, f"{name}_hess"))


def _contract_middle(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_j A[…, i, j, a] v[…, j] → (…, i, a), as one batched matmul (einsum does not use BLAS)."""
    return (v[..., None, None, :] @ A)[..., 0, :]


def _contract_first(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_j A[…, j, i, a] v[…, j] → (…, i, a)."""
    lead, (n_j, n_i, n_a) = A.shape[:-3], A.shape[-3:]
    return (v[..., None, :] @ A.reshape(lead + (n_j, n_i * n_a))).reshape(lead + (n_i, n_a))


def _apply_jacobian(A: np.ndarray, B: np.ndarray, first: bool = False) -> np.ndarray:
    """Σ_j A[…, i, j, a] B[…, j, b] (or A[…, j, i, a] with ``first``) → (…, i, a, b)."""
    At = np.moveaxis(A, -3, -1) if first else np.swapaxes(A, -1, -2)
    return At @ B[..., None, :, :]


def implicit_solve(K: Evaluation, r: Evaluation, order: int) -> Evaluation:
    """w = K⁻¹ r and its derivatives, with K (…, n, n[, n_y[, n_y]]) and r (…, n[, …]).

    K.jac is (…, n, n, n_y) and K.hess (…, n, n, n_y, n_y) here (matrix-valued functions).
    K is inverted once per point and the three right-hand sides are applied by matmul (the
    systems are small, n ≤ 16, so this is cheaper than three factorisations and einsum).
    """
    if order == 0:
        return Evaluation(np.linalg.solve(K.value, r.value[..., None])[..., 0])
    K_inv = np.linalg.inv(K.value)
    w = (K_inv @ r.value[..., None])[..., 0]
    K_ya = np.swapaxes(K.jac, -1, -2)                       # (…, n, n_y, n): [i, a, j]
    Ky_w = (K_ya @ w[..., None, :, None])[..., 0]           # Σ_j K_ija w_j
    w_y = K_inv @ (r.jac - Ky_w)
    if order == 1:
        return Evaluation(w, w_y)
    n, n_y = w_y.shape[-2:]
    cross = K_ya @ w_y[..., None, :, :]                     # Σ_j K_ija w_y,jb
    K_hh = K.hess.reshape(K.hess.shape[:-2] + (n_y * n_y,))
    Kyy_w = _contract_middle(K_hh, w).reshape(r.hess.shape)
    rhs = r.hess - Kyy_w - cross - np.swapaxes(cross, -1, -2)
    w_yy = K_inv @ rhs.reshape(rhs.shape[:-2] + (n_y * n_y,))
    return Evaluation(w, w_y, w_yy.reshape(w_yy.shape[:-1] + (n_y, n_y)))


def _kkt_apply(M_d: np.ndarray, J_d: Optional[np.ndarray], qdd: np.ndarray,
               lam: Optional[np.ndarray]) -> np.ndarray:
    """(∂K) w for K = [[M, −Jᵀ], [J, 0]], w = (q̈, λ), without forming ∂K.

    ``M_d`` (…, n_q, n_q, d) and ``J_d`` (…, n_λ, n_q, d) are derivatives of M and J in d
    directions (d = n_y for the Jacobian, n_y² for the flattened Hessian); the result is
    (…, n_q + n_λ, d) = (M_d q̈ − J_dᵀ λ, J_d q̈).
    """
    top = _contract_middle(M_d, qdd)
    if J_d is None:
        return top
    top = top - _contract_first(J_d, lam)
    return np.concatenate([top, _contract_middle(J_d, qdd)], axis=-2)


def _reshape_matrix(ev: Evaluation, rows: int, cols: int) -> Evaluation:
    """A flattened (row-major) matrix group → matrix-shaped value and derivatives."""
    lead = ev.value.shape[:-1]
    value = ev.value.reshape(lead + (rows, cols))
    jac = None if ev.jac is None else ev.jac.reshape(lead + (rows, cols) + ev.jac.shape[-1:])
    hess = None if ev.hess is None else ev.hess.reshape(lead + (rows, cols) + ev.hess.shape[-2:])
    return Evaluation(value, jac, hess)


def _kkt_block(m: np.ndarray, j: np.ndarray, axis: int) -> np.ndarray:
    """[[m, −jᵀ], [j, 0]] with the matrix axes at ``axis``, ``axis + 1`` (derivative axes after)."""
    n_l = j.shape[axis]
    top = np.concatenate([m, -np.swapaxes(j, axis, axis + 1)], axis=axis + 1)
    bottom = np.concatenate([j, np.zeros(j.shape[:axis] + (n_l, n_l) + j.shape[axis + 2:])],
                            axis=axis + 1)
    return np.concatenate([top, bottom], axis=axis)


def _pad_rows(a: np.ndarray, rows: int, axis: int) -> np.ndarray:
    """Append ``rows`` zero rows along ``axis``."""
    return np.concatenate([a, np.zeros(a.shape[:axis] + (rows,) + a.shape[axis + 1:])], axis=axis)


def compose(outer: Evaluation, inner: Evaluation, n_y: int, order: int) -> Evaluation:
    """c(y, λ(y)): ``outer`` is c over (y, λ), ``inner`` is λ over y."""
    if order == 0:
        return Evaluation(outer.value)
    c_y, c_l = outer.jac[..., :n_y], outer.jac[..., n_y:]
    jac = c_y + c_l @ inner.jac
    if order == 1:
        return Evaluation(outer.value, jac)
    H = outer.hess
    lam_y = inner.jac[..., None, :, :]
    H_yl = H[..., :n_y, n_y:] @ lam_y
    lead, n_l = c_l.shape[:-1], c_l.shape[-1]
    hess = (H[..., :n_y, :n_y] + H_yl + np.swapaxes(H_yl, -1, -2)
            + np.swapaxes(lam_y, -1, -2) @ (H[..., n_y:, n_y:] @ lam_y)
            + (c_l @ inner.hess.reshape(inner.hess.shape[:-2] + (n_y * n_y,))
               ).reshape(lead + (n_y, n_y)))
    return Evaluation(outer.value, jac, hess)


class CompiledMode:
    """Dynamics and constraints of one mode, evaluated from the generated code."""

    def __init__(self, model: "CompiledModel", index: int, meta: dict, module: ModuleType):
        self.model = model
        self.index = index
        self.name: str = meta["name"]
        self.kind: str = meta["kind"]
        self.constraint_names: tuple[str, ...] = tuple(meta["constraints"])
        self.contacts: tuple[str, ...] = tuple(meta["contacts"])
        self.force_names: tuple[str, ...] = tuple(meta["forces"])
        self._c = _group(module, f"{self.name}_c")
        if self.kind == "explicit":
            self._f = _group(module, f"{self.name}_f")
        else:
            self._M = _group(module, f"{self.name}_M")
            self._Q = _group(module, f"{self.name}_Q")
            if self.contacts:
                self._J = _group(module, f"{self.name}_J")
                self._Jdqd = _group(module, f"{self.name}_Jdqd")

    @property
    def n_lambda(self) -> int:
        return len(self.force_names)

    # -- Lagrangian pieces ---------------------------------------------------------------
    def mass_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        n_q = self.model.n_q
        return _reshape_matrix(self._M(y, order), n_q, n_q)

    def contact_jacobian(self, y: np.ndarray, order: int) -> Evaluation:
        return _reshape_matrix(self._J(y, order), self.n_lambda, self.model.n_q)

    def kkt_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        """K = [[M, −Jᵀ], [J, 0]] and its derivatives in y (just M without contacts)."""
        M = self.mass_matrix(y, order)
        if not self.contacts:
            return M
        J = self.contact_jacobian(y, order)
        axis = y.ndim - 1
        parts = [_kkt_block(m, j, axis) if m is not None else None
                 for m, j in zip((M.value, M.jac, M.hess), (J.value, J.jac, J.hess))]
        return Evaluation(*parts)

    def _accelerations(self, y: np.ndarray, order: int) -> Evaluation:
        """w = (q̈, λ) from the contact KKT system, with derivatives.

        Implicit differentiation as in :func:`implicit_solve`, but the derivative terms
        (∂K) w and (∂K) w_y are applied block-wise from ∂M and ∂J (:func:`_kkt_apply`) instead
        of assembling ∂K and ∂²K ((n, n, n_y, n_y) per point, the dominant cost otherwise).
        """
        n_q, n_y = self.model.n_q, y.shape[-1]
        axis = y.ndim - 1
        M = self.mass_matrix(y, order)
        r = self._Q(y, order)
        J = None
        if self.contacts:
            J = self.contact_jacobian(y, order)
            b = self._Jdqd(y, order)
            K_value = _kkt_block(M.value, J.value, axis)
            r = Evaluation(*[None if a is None else np.concatenate([a, -c], axis=axis)
                             for a, c in zip((r.value, r.jac, r.hess), (b.value, b.jac, b.hess))])
        else:
            K_value = M.value
        if order == 0:      # one right-hand side: a factorisation, not an inverse (the replay)
            return implicit_solve(Evaluation(K_value), r, 0)
        K_inv = np.linalg.inv(K_value)
        w = (K_inv @ r.value[..., None])[..., 0]
        qdd, lam = w[..., :n_q], w[..., n_q:]
        w_y = K_inv @ (r.jac - _kkt_apply(M.jac, None if J is None else J.jac, qdd, lam))
        if order == 1:
            return Evaluation(w, w_y)

        def flat(a):
            return a.reshape(a.shape[:-2] + (n_y * n_y,))

        Kyy_w = _kkt_apply(flat(M.hess), None if J is None else flat(J.hess), qdd, lam)
        Kyy_w = Kyy_w.reshape(Kyy_w.shape[:-1] + (n_y, n_y))
        qdd_y, lam_y = w_y[..., :n_q, :], w_y[..., n_q:, :]
        cross = _apply_jacobian(M.jac, qdd_y)                     # (∂K) w_y, block-wise
        if J is not None:
            cross = np.concatenate([cross - _apply_jacobian(J.jac, lam_y, first=True),
                                    _apply_jacobian(J.jac, qdd_y)], axis=-3)
        rhs = r.hess - Kyy_w - cross - np.swapaxes(cross, -1, -2)
        w_yy = K_inv @ rhs.reshape(rhs.shape[:-2] + (n_y * n_y,))
        return Evaluation(w, w_y, w_yy.reshape(w_yy.shape[:-1] + (n_y, n_y)))

    # -- the interface the simulator uses -------------------------------------------------
    def dynamics(self, y: np.ndarray, order: int = 0) -> tuple[Evaluation, Optional[Evaluation]]:
        """(ẋ, λ): the vector field and, for Lagrangian modes with contacts, the contact forces."""
        if self.kind == "explicit":
            return self._f(y, order), None
        n_q, n_y = self.model.n_q, self.model.n_y
        w = self._accelerations(y, order)
        lead = y.shape[:-1]
        qd = y[..., n_q:2 * n_q]
        value = np.concatenate([qd, w.value[..., :n_q]], axis=-1)
        jac = hess = None
        if order >= 1:
            sel = np.zeros(lead + (n_q, n_y))
            sel[..., np.arange(n_q), n_q + np.arange(n_q)] = 1.0
            jac = np.concatenate([sel, w.jac[..., :n_q, :]], axis=-2)
        if order >= 2:
            hess = np.concatenate([np.zeros(lead + (n_q, n_y, n_y)), w.hess[..., :n_q, :, :]],
                                  axis=-3)
        forces = None
        if self.contacts:
            forces = Evaluation(w.value[..., n_q:], None if w.jac is None else w.jac[..., n_q:, :],
                                None if w.hess is None else w.hess[..., n_q:, :, :])
        return Evaluation(value, jac, hess), forces

    def constraints(self, y: np.ndarray, order: int = 0,
                    forces: Optional[Evaluation] = None) -> Evaluation:
        """The mode's constraint functions at y (…, n_y) with derivatives in y."""
        if not self.contacts:
            return self._c(y, order)
        if forces is None or (order >= 1 and forces.jac is None) or \
                (order >= 2 and forces.hess is None):
            forces = self.dynamics(y, order)[1]
        outer = self._c(np.concatenate([y, forces.value], axis=-1), order)
        return compose(outer, forces, self.model.n_y, order)


class CompiledTransition:
    """Guard and reset map of one transition, evaluated from the generated code."""

    def __init__(self, model: "CompiledModel", meta: dict, module: ModuleType):
        self.model = model
        self.source: str = meta["source"]
        self.target: str = meta["target"]
        self.reset_kind: str = meta["reset"]
        stem = f"{self.source}_to_{self.target}"
        self._guard = _group(module, f"{stem}_guard")
        if self.reset_kind == "explicit":
            self._reset = _group(module, f"{stem}_reset")

    def guard(self, y: np.ndarray, order: int = 0) -> Evaluation:
        """g(y) as a scalar per batch point: value (…,), jac (…, n_y), hess (…, n_y, n_y)."""
        ev = self._guard(y, order)
        return Evaluation(ev.value[..., 0], None if ev.jac is None else ev.jac[..., 0, :],
                          None if ev.hess is None else ev.hess[..., 0, :, :])

    def reset(self, y: np.ndarray, order: int = 0) -> Evaluation:
        """x⁺ = T(y⁻) with derivatives in y⁻ = (x⁻, u⁻, p, t)."""
        n_x, n_y = self.model.n_x, self.model.n_y
        lead = y.shape[:-1]
        if self.reset_kind == "explicit":
            return self._reset(y, order)
        if self.reset_kind == "identity":
            jac = hess = None
            if order >= 1:
                jac = np.zeros(lead + (n_x, n_y))
                jac[..., np.arange(n_x), np.arange(n_x)] = 1.0
            if order >= 2:
                hess = np.zeros(lead + (n_x, n_y, n_y))
            return Evaluation(y[..., :n_x].copy(), jac, hess)
        return self._plastic_reset(y, order)

    def _plastic_reset(self, y: np.ndarray, order: int) -> Evaluation:
        """q⁺ = q⁻; q̇⁺ from [[M, −Jᵀ], [J, 0]] (q̇⁺, Λ) = (M q̇⁻, 0), J of the target mode."""
        target = self.model.mode(self.target)
        n_q, n_y = self.model.n_q, self.model.n_y
        lead = y.shape[:-1]
        K = target.kkt_matrix(y, order)
        M = target.mass_matrix(y, order)
        qd = y[..., n_q:2 * n_q]
        n_l = target.n_lambda
        sel = np.zeros((n_q, n_y))
        sel[np.arange(n_q), n_q + np.arange(n_q)] = 1.0
        value = np.einsum("...ij,...j->...i", M.value, qd)
        jac = hess = None
        if order >= 1:
            jac = np.einsum("...ija,...j->...ia", M.jac, qd) + M.value @ sel
        if order >= 2:
            cross = np.einsum("...ija,jb->...iab", M.jac, sel)
            hess = np.einsum("...ijab,...j->...iab", M.hess, qd) + cross + np.swapaxes(cross, -1, -2)
        axis = len(lead)
        r = Evaluation(*[None if a is None else _pad_rows(a, n_l, axis)
                         for a in (value, jac, hess)])
        w = implicit_solve(K, r, order)
        qsel = np.zeros(lead + (n_q, n_y))
        qsel[..., np.arange(n_q), np.arange(n_q)] = 1.0
        out_value = np.concatenate([y[..., :n_q], w.value[..., :n_q]], axis=-1)
        out_jac = None if order < 1 else np.concatenate([qsel, w.jac[..., :n_q, :]], axis=-2)
        out_hess = None if order < 2 else np.concatenate(
            [np.zeros(lead + (n_q, n_y, n_y)), w.hess[..., :n_q, :, :]], axis=-3)
        return Evaluation(out_value, out_jac, out_hess)


class CompiledModel:
    """A generated model module with its modes and transitions, ready to evaluate."""

    def __init__(self, module: ModuleType):
        meta = module.META
        self.module = module
        self.name: str = meta["name"]
        self.description: str = meta["description"]
        self.state_names: tuple[str, ...] = tuple(meta["states"])
        self.input_names: tuple[str, ...] = tuple(meta["inputs"])
        self.parameter_names: tuple[str, ...] = tuple(meta["parameters"])
        self.nominal_parameters = np.array(meta["nominal_parameters"], dtype=float)
        self.n_q: int = meta["n_q"]
        self.n_x, self.n_u, self.n_p = (len(self.state_names), len(self.input_names),
                                        len(self.parameter_names))
        self.n_y = self.n_x + self.n_u + self.n_p + 1
        self.modes = tuple(CompiledMode(self, i, m, module) for i, m in enumerate(meta["modes"]))
        self.transitions = tuple(CompiledTransition(self, t, module) for t in meta["transitions"])

    # y-vector layout -----------------------------------------------------------------
    @property
    def x_slice(self) -> slice:
        return slice(0, self.n_x)

    @property
    def u_slice(self) -> slice:
        return slice(self.n_x, self.n_x + self.n_u)

    @property
    def p_slice(self) -> slice:
        return slice(self.n_x + self.n_u, self.n_x + self.n_u + self.n_p)

    @property
    def t_index(self) -> int:
        return self.n_y - 1

    def stack(self, x, u, p, t) -> np.ndarray:
        """y = (x, u, p, t) broadcast over leading batch axes."""
        x, u, p = (np.asarray(a, dtype=float) for a in (x, u, p))
        t = np.asarray(t, dtype=float)
        lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], p.shape[:-1], t.shape)
        return np.concatenate([np.broadcast_to(x, lead + x.shape[-1:]),
                               np.broadcast_to(u, lead + u.shape[-1:]),
                               np.broadcast_to(p, lead + p.shape[-1:]),
                               np.broadcast_to(t, lead)[..., None]], axis=-1)

    def mode(self, name: str) -> CompiledMode:
        for mode in self.modes:
            if mode.name == name:
                return mode
        raise KeyError(f"model {self.name} has no mode {name!r} "
                       f"(modes: {', '.join(m.name for m in self.modes)})")

    def transition(self, source: str, target: str) -> CompiledTransition:
        for tr in self.transitions:
            if tr.source == source and tr.target == target:
                return tr
        raise KeyError(f"model {self.name} has no transition {source} -> {target}")



def load_model(name: str) -> CompiledModel:
    """The compiled built-in model ``name`` (imports only its generated NumPy module; one
    :class:`CompiledModel` per process — it is read-only, and a solve asks for it often)."""
    if name not in BUILTIN_MODELS:
        raise UnknownModelError(name)
    return _builtin_model(name)


@functools.lru_cache(maxsize=None)
def _builtin_model(name: str) -> CompiledModel:
    return CompiledModel(importlib.import_module(f"sqp_robust.models.generated.{name}"))
