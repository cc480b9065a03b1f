"""The extended branches (eqs. 18–20) on the compiled kernels: M RK4 steps of x, Θ and their
z-tangents in one call (issues 33, 36).

:func:`sqp_robust.tubes.continuous.sub_stepped_branch` calls :func:`compiled_branch` first;
None sends it to its NumPy reference (M calls of
:func:`~sqp_robust.tubes.continuous.partial_steps`), as for every other kernel: numba
missing, ``SQP_ROBUST_KERNELS=numpy``, a model module without point functions
(:func:`sqp_robust.kernels.mode_kernels`).  Three passes, as in the planned simulation
(:mod:`sqp_robust.simulation.planned`):

1. the stage points of every branch, x alone (:meth:`~sqp_robust.kernels.ModeKernels.stage_points`,
   the branch's M steps as M sub-steps of one interval);
2. f, f_y (and f_yy) at all of them in one batched call of the generated code (the NumPy
   reference makes one such call per step);
3. the recursion of x, Θ, ∂x/∂z, ∂Θ/∂z over the M steps (``_branch.branch_propagate``: the
   arithmetic of ``partial_steps`` one point at a time, with its dense ∂h/∂z).

``partial_steps`` itself (one step from every point of a batch: the between-sub-step check
points, :func:`~sqp_robust.tubes.continuous.between_points`) runs pass 3 compiled on its own
batched stage evaluations (:func:`compiled_partial_step`), and x alone (the back-offs'
samples) on the replays' batched RK4 step (:func:`compiled_state_steps`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.kernels import branch_loop, kkt_solver, mode_kernels
from sqp_robust.simulation.flow import RK4_NODES, RK4_TABLEAU


def _empty(a: Optional[np.ndarray], shape) -> np.ndarray:
    return np.zeros(shape) if a is None else np.ascontiguousarray(a, dtype=float)


def compiled_branch(model: CompiledModel, mode_name: str, start, p, S, h, h_z, M: int):
    """Every point b of ``start`` (a :class:`~sqp_robust.tubes.continuous.PointStates`)
    integrated over h[b] with M RK4 steps of h[b]/M, compiled: (x, Θ, x_z, Θ_z, t, t_z) at
    the end (None where the start has none), or None when the kernels cannot run it (then the
    NumPy reference does)."""
    mode = model.mode(mode_name)
    kernels = mode_kernels(model, mode)
    loop = branch_loop()
    if kernels is None or loop is None or np.ndim(p) != 1 or M < 1:
        return None
    flags, order = _flags(start)
    B, M_, n_y = start.x.shape[0], int(M), model.n_y
    h = np.asarray(h, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    Y = np.empty((B, M_, len(RK4_NODES), n_y))
    for b in range(B):
        Y[b] = kernels.stage_points(np.ascontiguousarray(start.x[b], dtype=float),
                                    np.asarray(start.u[b], dtype=float)[None], p,
                                    float(start.t[b]), float(h[b] / M_), M_)[0][0]
    ev, _ = mode.dynamics(Y.reshape(-1, n_y), order, kkt_solver())
    lead = (B, M_, len(RK4_NODES))
    x, P, x_z, P_z, t_z = _recursion(loop, model, start, S, h, h_z, flags, [
        None if a is None else a.reshape(lead + a.shape[1:]) for a in (ev.value, ev.jac, ev.hess)])
    t = start.t
    for _ in range(M_):
        t = t + h / M_
    return x, P, x_z, P_z, t, t_z


def compiled_partial_step(model: CompiledModel, mode_name: str, start, S, h, h_z, stages):
    """:func:`~sqp_robust.tubes.continuous.partial_steps`' recursion (one RK4 step of x, Θ
    and their z-tangents from every point) compiled, from its four batched stage
    evaluations ``stages``: (x, Θ, x_z, Θ_z), or None when the kernels cannot run it."""
    loop = branch_loop()
    if loop is None or mode_kernels(model, model.mode(mode_name)) is None:
        return None
    flags, _ = _flags(start)
    parts = []
    for field in ("value", "jac", "hess"):                 # (B, 4, …) → (B, M = 1, 4, …)
        arrays = [getattr(ev, field) for ev in stages]
        parts.append(None if arrays[0] is None else np.stack(arrays, axis=1)[:, None])
    return _recursion(loop, model, start, S, np.asarray(h, dtype=float), h_z, flags, parts)[:4]


def _flags(start):
    """(Θ?, ∂x/∂z?, ∂Θ/∂z?, Θ_u held?) of a start and the derivative order it needs."""
    want_pi, want_tan = start.theta is not None, start.x_z is not None
    second = want_pi and want_tan and start.theta_z is not None
    closed = want_pi and start.theta_u is not None
    return (want_pi, want_tan, second, closed), (2 if second else
                                                  (1 if want_pi or want_tan else 0))


def _recursion(loop, model: CompiledModel, start, S, h, h_z, flags, stages):
    """``_branch.branch_propagate`` on the stage evaluations (f, f_y, f_yy), each
    (B, M, 4, …) or None: (x, Θ, x_z, Θ_z, t_z) at the end, None where not computed."""
    want_pi, want_tan, second, closed = flags
    value, jac, hess = stages
    B, M = value.shape[:2]
    n_x, n_u = model.n_x, model.n_u
    lead = (B, M, len(RK4_NODES))
    n_th = start.theta.shape[-1] if want_pi else 0
    n_z = h_z.shape[1] if want_tan else 0
    n_zs = n_z if second else 0
    X = np.array(start.x, dtype=float, order="C")
    P = np.array(_empty(start.theta, (B, n_x, 0)), order="C")
    Xz = np.array(_empty(start.x_z, (B, n_x, 0)), order="C")
    Pz = np.array(_empty(start.theta_z if second else None, (B, n_x, n_th, 0)), order="C")
    Tz = np.array(_empty(start.t_z if want_tan else None, (B, 0)), order="C")
    loop.branch_propagate(
        _empty(value, ()), _empty(jac if (want_pi or want_tan) else None, lead + (n_x, 0)),
        _empty(hess if second else None, lead + (n_x, 0, 0)), X, P, Xz, Pz,
        _empty(start.theta_u if closed else None, (B, n_u, n_th)),
        _empty(start.theta_u_z if (closed and second) else None, (B, n_u, n_th, n_zs)),
        _empty(S if want_pi else None, (model.n_p, n_th)),
        _empty(start.u_z if want_tan else None, (B, n_u, 0)), Tz, np.ascontiguousarray(h),
        _empty(h_z if want_tan else None, (B, 0)), flags)
    return (X, P if want_pi else None, Xz if want_tan else None, Pz if second else None,
            Tz if want_tan else None)


def compiled_state_steps(model: CompiledModel, mode_name: str, x, u, p, t, h):
    """One RK4 step of x alone from every row b (length h[b], parameters p or p[b]),
    compiled (:meth:`~sqp_robust.kernels.ModeKernels.rk_step`, the replays' batched step):
    the new states, or None when the kernels cannot run it (then the NumPy reference does).
    The guard-crossing back-off's samples (:mod:`sqp_robust.tubes.guard_crossing`)."""
    kernels = mode_kernels(model, model.mode(mode_name))
    if kernels is None:
        return None
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    P = np.broadcast_to(np.asarray(p, dtype=float), (n, model.n_p))
    U = np.broadcast_to(np.asarray(u, dtype=float), (n, model.n_u))
    T = np.broadcast_to(np.asarray(t, dtype=float), (n,))
    return kernels.rk_step(RK4_TABLEAU, x, U, P, T, np.broadcast_to(np.asarray(h, float), (n,)))[0]
