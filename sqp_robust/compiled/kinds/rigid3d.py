"""3-D rigid-body dynamics with point contacts, and their plastic impact (docs/urdf.md).

A ``rigid3d`` mode's M(q, p), h(q, q̇, p), J_c(q) and J̇_c q̇ are the tree's generated module
(``RIGID3D_SOURCE`` of the model's generated code, :mod:`sqp_robust.compiled.rigid3d.generate`:
traced RNEA/CRBA with forward-mode first and second derivatives); only the applied forces
Q(x, u, p, t) (joint torques) are a SymPy group, ``<mode>_Q``.  The accelerations and contact
forces s = (q̈, λ) solve the contact KKT system (PROBLEMS.md §3, the 3-D stance dynamics)

    F(y, s) = [M q̈ + h − J_cᵀλ − Q ;  J_c q̈ + J̇_c q̇] = 0,

so K s_y = −F_y (K = [[M, −J_cᵀ], [J_c, 0]]) and K s_yy[δ₁, δ₂] = −D²F[(δ₁, s_y δ₁), (δ₂, s_y δ₂)]
with D²F of the rigid part from the generated ``kkt_second`` and of Q from its SymPy
Hessian — the implicit-function theorem, as :mod:`~sqp_robust.compiled.rigid3d.contact`
derives it for one state; here every function is evaluated batched over all points at once
(the simulation's stage points, the replay's samples).  The plastic impact (eq. 13's Δ in
3-D, :mod:`~sqp_robust.compiled.rigid3d.impact`): K (q̇⁺, Λ) = (M q̇⁻, 0) with the target
mode's contacts.

The ZYX-Euler base is singular at pitch ±π/2: a point whose cos(pitch) is below the model's
``min_margin`` (which includes a pitch already past ±π/2) raises
:class:`~sqp_robust.compiled.rigid3d.contact.EulerSingularityError` naming the pitch; it is
never evaluated across.
"""

from __future__ import annotations

import types
from types import ModuleType
from typing import Optional

import numpy as np

from sqp_robust.compiled.evaluation import Evaluation, group, kkt_block
from sqp_robust.compiled.kinds.rigid3d_hessian import (FirstOrder, HessianLayout,
                                                       second_derivatives, used_coordinates)
from sqp_robust.compiled.rigid3d.contact import PITCH, EulerSingularityError

PAIR_BATCH = 60_000      # (points × direction pairs) per kkt_second call: bounds its memory
STRUCTURED_FROM = 2      # points from which s_yy comes from the structure (fewer: all pairs,
#                          cheaper on NumPy scalars; docs/notes/2026-12-25-rigid3d-speed.md)


def tree_functions(module: ModuleType) -> types.SimpleNamespace:
    """The tree's generated functions of a model module (its ``RIGID3D_SOURCE``, executed
    once per module)."""
    held = module.__dict__.get("_RIGID3D_FUNCTIONS")
    if held is None:
        namespace: dict = {}
        code = compile(module.RIGID3D_SOURCE, f"<rigid3d code of model {module.META['name']}>",
                       "exec")
        exec(code, namespace)  # noqa: S102 - generated code, made by codegen from the URDF
        namespace.pop("__builtins__", None)
        held = types.SimpleNamespace(**namespace)
        module._RIGID3D_FUNCTIONS = held
    return held


class _OnePoint:
    """A batch of one point evaluated without its batch axis: the generated straight-line
    code then runs on NumPy scalars, about ten times faster than on arrays of one element
    (the simulation integrates its stage points one at a time)."""

    def __init__(self, functions):
        self._functions = functions

    def __getattr__(self, name):
        fn = getattr(self._functions, name)
        if not callable(fn):
            return fn

        def call(*args):
            if args[0].shape[0] != 1:
                return fn(*args)
            return fn(*[a[0] for a in args])[None]

        return call


def _group_call(g, y: np.ndarray, order: int) -> Evaluation:
    """A generated SymPy group at the points y (B, n_y), a single point without its axis."""
    if y.shape[0] != 1:
        return g(y, order)
    ev = g(y[0], order)
    return Evaluation(*[None if a is None else a[None] for a in (ev.value, ev.jac, ev.hess)])


class _Tree:
    """The tree's functions with the model's layout: q, q̇ = y[:n], y[n:2n]; its parameters
    are the model parameters ``p_cols`` of y."""

    def __init__(self, model, module: ModuleType):
        meta = module.META["rigid3d"]
        self.f = _OnePoint(tree_functions(module))
        self.n, self.n_y, self.name = self.f.N, model.n_y, model.name
        self.p_cols = model.n_x + model.n_u + np.asarray(meta["parameters"], dtype=int)
        self.min_margin = float(meta["min_margin"])
        self.used = used_coordinates(module.RIGID3D_SOURCE, self.n)

    def split(self, y: np.ndarray):
        n = self.n
        q, v, p = y[:, :n], y[:, n:2 * n], y[:, self.p_cols]
        margin = np.cos(q[:, PITCH])
        bad = margin < self.min_margin     # a NaN state is not a singularity: it stays NaN
        if bad.any():
            i = int(np.argmax(bad))
            raise EulerSingularityError(
                f"model {self.name}: base pitch {q[i, PITCH]:.6g} rad is at or past the ZYX-Euler "
                f"singularity (cos pitch = {margin[i]:.3g} < {self.min_margin:g}); the Euler "
                "coordinates cannot represent this attitude")
        return q, v, p

    def kkt(self, q, p, rows):
        """(K, M, J) at the points; K = M without contacts."""
        M = self.f.mass_matrix(q, p)
        if not rows:
            return M, M, None
        J = self.f.point_jacobians(q).reshape(q.shape[0], -1, self.n)[:, rows]
        return kkt_block(M, J, 1), M, J

    def full(self, lam, rows) -> np.ndarray:
        """λ of the contacts scattered into the tree's 3 n_points force vector."""
        out = np.zeros((lam.shape[0], 3 * self.f.N_POINTS))
        out[:, rows] = lam
        return out

    def w_directions(self, s_y, rows, a_part=None) -> np.ndarray:
        """Each unit direction of y as a direction of w = (q, v, a, λ, p), the layout of
        ``kkt_second``: (B, n_y, 3n + 3 n_points + n_tp); a and λ from s_y (B, n + m, n_y)."""
        n, B, n_c = self.n, s_y.shape[0], 3 * self.f.N_POINTS
        W = np.zeros((B, self.n_y, 3 * n + n_c + len(self.p_cols)))
        W[:, np.arange(2 * n), np.arange(2 * n)] = 1.0
        W[:, :, 2 * n:3 * n] = np.swapaxes(s_y[:, :n], 1, 2) if a_part is None else a_part
        W[:, :, 3 * n + np.asarray(rows, dtype=int)] = np.swapaxes(s_y[:, n:], 1, 2)
        W[:, self.p_cols, 3 * n + n_c + np.arange(len(self.p_cols))] = 1.0
        return W


def _solve(K: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """K⁻¹ rhs at every point; a point whose K is singular (a diverged replay sample) gets
    NaN — the replay labels it a numerical failure — instead of failing the whole batch."""
    try:
        return np.linalg.solve(K, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(rhs.shape, np.nan)
        for i in range(len(K)):
            try:
                out[i] = np.linalg.solve(K[i], rhs[i])
            except np.linalg.LinAlgError:
                pass
        return out


def _pairs(W: np.ndarray):
    """The upper-triangle pairs (j ≤ k) of the directions that are not zero at every point."""
    active = np.flatnonzero(np.any(W != 0.0, axis=(0, 2)))
    j, k = np.triu_indices(len(active))
    return active[j], active[k]


def _second_solve(K_inv, d2, j, k, n_y) -> np.ndarray:
    """s_yy (B, n_s, n_y, n_y) from K s_yy[e_j, e_k] = −d2 (B, pairs, n_s), symmetric."""
    s = -(K_inv @ np.swapaxes(d2, 1, 2))                     # (B, n_s, pairs)
    out = np.zeros(s.shape[:2] + (n_y, n_y))
    out[:, :, j, k] = s
    out[:, :, k, j] = s
    return out


def _kkt_second(f, args, W1, W2, j, k) -> np.ndarray:
    """kkt_second at every point and pair (B, pairs, n + 3 n_points), in chunks of points."""
    B = W1.shape[0]
    step = max(1, PAIR_BATCH // max(1, len(j)))
    out = []
    for lo in range(0, B, step):
        sl = slice(lo, lo + step)
        out.append(f.kkt_second(*[a[sl, None] for a in args], W1[sl][:, j], W2[sl][:, k]))
    return np.concatenate(out, axis=0)


def _batched(y: np.ndarray):
    lead = y.shape[:-1]
    return y.reshape(-1, y.shape[-1]), lead


def _unbatch(ev: Evaluation, lead) -> Evaluation:
    return Evaluation(*[None if a is None else a.reshape(lead + a.shape[1:])
                        for a in (ev.value, ev.jac, ev.hess)])


class Rigid3dField:
    """A ``rigid3d`` mode: ẋ = (q̇, q̈) and the contact forces λ from the tree's code."""

    kind = "rigid3d"

    def __init__(self, mode, module: ModuleType):
        self.tree = _Tree(mode.model, module)
        self.n_q = self.tree.n
        self.contacts = mode.contacts
        points = module.META["modes"][mode.index]["points"]
        self.rows = [3 * c + a for c in points for a in range(3)]
        self.n_lambda = len(self.rows)
        self.has_contact_forces = bool(self.contacts)
        self._Q = group(module, f"{mode.name}_Q")
        t = self.tree
        self._layout = HessianLayout(t.n, t.n_y, t.f.N_POINTS, t.p_cols, tuple(self.rows),
                                     *t.used)

    def accelerations(self, y: np.ndarray, order: int) -> Evaluation:
        """s = (q̈, λ) at the points y (B, n_y) with derivatives in y; the second derivatives
        of a batch from the equations' structure (:mod:`.rigid3d_hessian`), of one point
        from all pairs (:meth:`reference_second`)."""
        if order < 2:
            return self._first_order(y, order)[0]
        if len(y) < STRUCTURED_FROM:
            return self.reference_second(y)
        first, Q = self._first_order(y, 2, keep=True)
        return Evaluation(first.s, first.s_y,
                          second_derivatives(self._layout, self.tree.f, first, Q.hess))

    def reference_second(self, y: np.ndarray) -> Evaluation:
        """s with its derivatives to order 2 as before :mod:`.rigid3d_hessian`: the generated
        ``kkt_second`` at every pair of the directions of w (1 326 pairs a point for Solo-12),
        the independent check of :meth:`accelerations` (tests)."""
        first, Q = self._first_order(y, 2, keep=True)
        t, rows, n = self.tree, self.rows, self.tree.n
        W = t.w_directions(first.s_y, rows)
        j, k = _pairs(W)
        d2 = _kkt_second(t.f, (first.q, first.v, first.acc, first.full, first.p), W, W, j, k)
        d2 = np.concatenate([d2[..., :n] - np.moveaxis(Q.hess[:, :, j, k], 1, 2),
                             d2[..., n:][..., rows]], axis=-1)
        return Evaluation(first.s, first.s_y, _second_solve(first.K_inv, d2, j, k, t.n_y))

    def _first_order(self, y: np.ndarray, order: int, keep: bool = False):
        """(s with derivatives to min(order, 1), Q) — with ``keep`` a :class:`FirstOrder`
        (the solution and the tree's arguments) instead of the Evaluation."""
        t, rows, n = self.tree, self.rows, self.tree.n
        q, v, p = t.split(y)
        zero = np.zeros_like(q)
        K, M, J = t.kkt(q, p, rows)
        Q = _group_call(self._Q, y, order)
        rhs = Q.value - t.f.inverse_dynamics(q, v, zero, p)
        if rows:
            bias = t.f.point_accelerations(q, v, zero).reshape(len(q), -1)[:, rows]
            rhs = np.concatenate([rhs, -bias], axis=1)
        if order == 0:
            return Evaluation(_solve(K, rhs)), Q
        K_inv = np.linalg.inv(K)
        s = (K_inv @ rhs[..., None])[..., 0]
        acc, full = s[:, :n], t.full(s[:, n:], rows)
        d_id = t.f.inverse_dynamics_jac(q, v, acc, p)
        F_y = np.zeros(s.shape + (t.n_y,))
        F_y[:, :n, :n] = d_id[:, :, :n] - t.f.point_forces_jac(q, full)
        F_y[:, :n, n:2 * n] = d_id[:, :, n:2 * n]
        F_y[:, :n, t.p_cols] += d_id[:, :, 2 * n:]
        F_y[:, :n] -= Q.jac
        if rows:
            F_y[:, n:, :2 * n] = t.f.point_accelerations_jac(q, v, acc)[:, rows]
        s_y = -(K_inv @ F_y)
        if keep:
            return FirstOrder(s, s_y, K_inv, q, v, p, acc, full), Q
        return Evaluation(s, s_y), Q

    def dynamics(self, y: np.ndarray, order: int) -> tuple[Evaluation, Optional[Evaluation]]:
        """(ẋ, λ): ẋ = (q̇, q̈) and the contact forces λ (None without contacts)."""
        y, lead = _batched(np.asarray(y, dtype=float))
        n, B, n_y = self.n_q, y.shape[0], y.shape[1]
        s = self.accelerations(y, order)
        value = np.concatenate([y[:, n:2 * n], s.value[:, :n]], axis=1)
        jac = hess = None
        if order >= 1:
            jac = np.zeros((B, 2 * n, n_y))
            jac[:, np.arange(n), n + np.arange(n)] = 1.0
            jac[:, n:] = s.jac[:, :n]
        if order >= 2:
            hess = np.zeros((B, 2 * n, n_y, n_y))
            hess[:, n:] = s.hess[:, :n]
        forces = None
        if self.contacts:
            forces = _unbatch(Evaluation(*[None if a is None else a[:, n:]
                                           for a in (s.value, s.jac, s.hess)]), lead)
        return _unbatch(Evaluation(value, jac, hess), lead), forces


class Rigid3dImpact:
    """A plastic impact into a ``rigid3d`` mode: q⁺ = q⁻ and K (q̇⁺, Λ) = (M q̇⁻, 0) with the
    target mode's contacts (every foot in contact after it); Λ the impulse of the ground,
    M (q̇⁺ − q̇⁻) = J_cᵀΛ (names ``{contact}_Lx/_Ly/_Lz``)."""

    kind = "rigid3d"

    def __init__(self, transition, module: ModuleType):
        self.transition = transition
        self.tree = _Tree(transition.model, module)
        target = next(m for m in module.META["modes"] if m["name"] == transition.target)
        self.rows = [3 * c + a for c in target["points"] for a in range(3)]

    def solve(self, y: np.ndarray, order: int) -> Evaluation:
        """s = (q̇⁺, Λ) at the points y⁻ (B, n_y) with derivatives in y⁻."""
        t, rows, n = self.tree, self.rows, self.tree.n
        q, v, p = t.split(y)
        K, M, J = t.kkt(q, p, rows)
        rhs = np.concatenate([(M @ v[..., None])[..., 0], np.zeros((len(q), len(rows)))], axis=1)
        if order == 0:
            return Evaluation(_solve(K, rhs))
        K_inv = np.linalg.inv(K)
        s = (K_inv @ rhs[..., None])[..., 0]
        after, full = s[:, :n], t.full(s[:, n:], rows)
        zero = np.zeros_like(q)
        d_mw = t.f.inverse_dynamics_jac(q, zero, after - v, p) - \
            t.f.inverse_dynamics_jac(q, zero, zero, p)
        G_y = np.zeros(s.shape + (t.n_y,))
        G_y[:, :n, :n] = d_mw[:, :, :n] - t.f.point_forces_jac(q, full)
        G_y[:, :n, n:2 * n] = -M
        G_y[:, :n, t.p_cols] += d_mw[:, :, 2 * n:]
        G_y[:, n:, :n] = t.f.point_accelerations_jac(q, zero, after)[:, rows, :n]
        s_y = -(K_inv @ G_y)
        if order == 1:
            return Evaluation(s, s_y)
        return Evaluation(s, s_y, self._second(q, v, p, s, s_y, K_inv))

    def _second(self, q, v, p, s, s_y, K_inv) -> np.ndarray:
        """s_yy: the first block is F₁ = M q̈ + h − Jᵀλ at (q, 0, q̇⁺ − q̇⁻, Λ, p) minus its
        gravity part F₁(q, 0, 0, 0, p), the second F₂ = J q̈ + J̇ q̇ at (q, 0, q̇⁺)."""
        t, rows, n = self.tree, self.rows, self.tree.n
        zero, full = np.zeros_like(q), t.full(s[:, n:], rows)
        after = s[:, :n]
        eye_v = np.zeros((len(q), t.n_y, n))
        eye_v[:, n + np.arange(n), np.arange(n)] = 1.0
        for_v = t.w_directions(s_y, rows)                       # a part: ∂q̇⁺
        jump = t.w_directions(s_y, rows, np.swapaxes(s_y[:, :n], 1, 2) - eye_v)
        for W in (for_v, jump):
            W[:, :, n:2 * n] = 0.0                              # evaluated at v = 0
        gravity = jump.copy()
        gravity[:, :, 2 * n:] = 0.0
        gravity[:, t.p_cols, 3 * n + 3 * t.f.N_POINTS + np.arange(len(t.p_cols))] = 1.0
        j, k = _pairs(np.concatenate([jump, for_v], axis=2))
        zl = np.zeros_like(full)
        top = _kkt_second(t.f, (q, zero, after - v, full, p), jump, jump, j, k)[..., :n] - \
            _kkt_second(t.f, (q, zero, zero, zl, p), gravity, gravity, j, k)[..., :n]
        bottom = _kkt_second(t.f, (q, zero, after, full, p), for_v, for_v, j, k)[..., n:]
        d2 = np.concatenate([top, bottom[..., rows]], axis=-1)
        return _second_solve(K_inv, d2, j, k, t.n_y)

    def impulse(self, y: np.ndarray, order: int) -> Evaluation:
        """Λ (…, n_λ of the target mode) with its derivatives in y⁻."""
        y, lead = _batched(np.asarray(y, dtype=float))
        n = self.tree.n
        s = self.solve(y, order)
        return _unbatch(Evaluation(*[None if a is None else a[:, n:]
                                     for a in (s.value, s.jac, s.hess)]), lead)

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        y, lead = _batched(np.asarray(y, dtype=float))
        n, B, n_y = self.tree.n, y.shape[0], y.shape[1]
        s = self.solve(y, order)
        value = np.concatenate([y[:, :n], s.value[:, :n]], axis=1)
        jac = hess = None
        if order >= 1:
            jac = np.zeros((B, 2 * n, n_y))
            jac[:, np.arange(n), np.arange(n)] = 1.0
            jac[:, n:] = s.jac[:, :n]
        if order >= 2:
            hess = np.zeros((B, 2 * n, n_y, n_y))
            hess[:, n:] = s.hess[:, :n]
        return _unbatch(Evaluation(value, jac, hess), lead)
