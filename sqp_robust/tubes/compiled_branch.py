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
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.kernels import branch_loop, kkt_solver, mode_kernels
from sqp_robust.simulation.flow import RK4_NODES, RK4_WEIGHTS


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
    want_pi, want_tan = start.theta is not None, start.x_z is not None
    second = want_pi and want_tan and start.theta_z is not None
    closed = want_pi and start.theta_u is not None
    order = 2 if second else (1 if want_pi or want_tan else 0)
    X = np.array(start.x, dtype=float, order="C")
    B, n_x, n_u = X.shape[0], model.n_x, model.n_u
    h = np.asarray(h, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    Y = np.empty((B, M, len(RK4_NODES), model.n_y))
    for b in range(B):
        Y[b] = kernels.stage_points(X[b], np.asarray(start.u[b], dtype=float)[None], p,
                                    float(start.t[b]), float(h[b] / M), M)[0][0]
    ev, _ = mode.dynamics(Y.reshape(-1, model.n_y), order, kkt_solver())
    lead = (B, M, len(RK4_NODES))
    kv = np.ascontiguousarray(ev.value.reshape(lead + (n_x,)))
    jac = _empty(None if order < 1 else ev.jac.reshape(lead + ev.jac.shape[1:]),
                 lead + (n_x, model.n_y))
    hess = _empty(None if order < 2 else ev.hess.reshape(lead + ev.hess.shape[1:]),
                  lead + (n_x, 0, 0))
    n_th = start.theta.shape[-1] if want_pi else 0
    n_z = h_z.shape[1] if want_tan else 0
    n_zs = n_z if second else 0
    P = np.array(_empty(start.theta, (B, n_x, 0)), order="C")
    Xz = np.array(_empty(start.x_z, (B, n_x, 0)), order="C")
    Pz = np.array(_empty(start.theta_z if second else None, (B, n_x, n_th, 0)), order="C")
    Tz = np.array(_empty(start.t_z if want_tan else None, (B, 0)), order="C")
    loop.branch_propagate(
        kv, jac, hess, X, P, Xz, Pz, _empty(start.theta_u if closed else None, (B, n_u, n_th)),
        _empty(start.theta_u_z if (closed and second) else None, (B, n_u, n_th, n_zs)),
        _empty(S if want_pi else None, (model.n_p, n_th)),
        _empty(start.u_z if want_tan else None, (B, n_u, 0)), Tz, np.ascontiguousarray(h),
        _empty(h_z if want_tan else None, (B, 0)), (want_pi, want_tan, second, closed))
    t = start.t
    for _ in range(M):
        t = t + h / M
    return (X, P if want_pi else None, Xz if want_tan else None, Pz if second else None, t,
            Tz if want_tan else None)


# RK4 as (nodes, A, weights) for ModeKernels.rk_step (the replays' RK4, replays/ops.py)
RK4_TABLEAU = (np.asarray(RK4_NODES, dtype=float),
               np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
               np.asarray(RK4_WEIGHTS, dtype=float) / 6.0)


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
