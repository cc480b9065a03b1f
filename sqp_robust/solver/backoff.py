"""Beyond first order: a second-order back-off of the tube radius (issue 12, part 3).

The first-order tube bounds Π_c Δp over the ellipsoid (eq. 7).  The replayed constraint is
c(p) = c_n + Π_c Δp + ½ Δpᵀ H_c Δp + …; in scaled coordinates Δp = D s (‖s‖ ≤ 1) the
quadratic term is ½ sᵀ Ĥ s with Ĥ = D H_c D, whose lowest value over the unit ball is
½ min(0, λ_min(Ĥ)).  So c ≥ c_n − ρ_c − β with the back-off

    β = ½ max(0, −λ_min(Ĥ)),

and the plan imposes c − ρ_c − β ≥ 0.  Ĥ is the Hessian in s of the *true* hybrid system's
constraint value at each check point, by central differences of a fine fixed-step replay
over a stencil of 1 + 2n + 2n(n−1) parameter vectors (one vectorised replay; ``eps`` is the
stencil half-width in s, so Ĥ is a secant curvature over that part of the set).  β is
frozen within one SQP solve (as the zero-order radii are) and updated between solves
(:func:`solve_second_order`): solve → β at the plan → re-solve warm-started → … until β
settles.  Where a stencil sample is not in the planned mode at a point (near a switch), that
point takes the largest β of its interval.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np

from sqp_robust.problem.description import Problem
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan

KINDS_ON_GRID = ("constraint", "between")


def hessian_stencil(n: int, eps: float) -> np.ndarray:
    """Scaled offsets s: 0, ±ε eᵢ, and (±ε, ±ε) in every pair (i, j), i < j."""
    rows = [np.zeros(n)]
    for i in range(n):
        for sign in (1.0, -1.0):
            e = np.zeros(n)
            e[i] = sign * eps
            rows.append(e)
    for i in range(n):
        for j in range(i + 1, n):
            for si in (1.0, -1.0):
                for sj in (1.0, -1.0):
                    e = np.zeros(n)
                    e[i], e[j] = si * eps, sj * eps
                    rows.append(e)
    return np.array(rows)


def stencil_hessians(values: np.ndarray, n: int, eps: float) -> np.ndarray:
    """Ĥ (…, n, n) from values (n_stencil, …) on :func:`hessian_stencil`'s points."""
    c0 = values[0]
    H = np.empty(values.shape[1:] + (n, n))
    for i in range(n):
        H[..., i, i] = (values[1 + 2 * i] - 2.0 * c0 + values[2 + 2 * i]) / eps ** 2
    r = 1 + 2 * n
    for i in range(n):
        for j in range(i + 1, n):
            pp, pm, mp, mm = values[r:r + 4]
            H[..., i, j] = H[..., j, i] = (pp - pm - mp + mm) / (4.0 * eps ** 2)
            r += 4
    return H


def backoff_of_hessians(H: np.ndarray) -> np.ndarray:
    """β = ½ max(0, −λ_min(Ĥ)): the worst quadratic term over the unit ball."""
    return 0.5 * np.maximum(0.0, -np.linalg.eigvalsh(H)[..., 0])


def _fine_factor(between_points: int) -> int:
    """Fine sub-steps per plan sub-step: a multiple of (between_points + 1), at least 16."""
    n = between_points + 1
    return n * int(np.ceil(16 / n))


def second_order_backoff(problem: Problem, z: np.ndarray, eps: float = 0.5) -> dict:
    """β per NLP row block {(mode index, constraint name, kind): array over its points}.

    Only the checked constraints (those with a failure label, as the replay checks them) get
    a back-off; the event-window rows take the β of the mode's nearest plan point.
    """
    return second_order_bounds(problem, z, eps)[0]


def second_order_bounds(problem: Problem, z: np.ndarray, eps: float = 0.5
                        ) -> tuple[dict, dict]:
    """(β⁻, β⁺): the back-off below (imposed) and its counterpart above, ½ max(0, λ_max(Ĥ)),
    so that the second-order tube is [c − ρ − β⁻, c + ρ + β⁺] (reported, not imposed)."""
    from sqp_robust.problem.layout import plan_layout

    model = problem.compiled_model()
    layout = plan_layout(problem)
    options = problem.tube_options
    L = _fine_factor(options.between_points)
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * L)
    s = hessian_stencil(model.n_p, eps)
    rep = replay(model, plan, problem.p_nominal + s * problem.delta_max, record=True, options=IntegratorOptions.plan_grid())
    hessians = [stencil_hessians(rec.constraints, model.n_p, eps) for rec in rep.modes]
    return tuple(_per_row_block(rep, options, layout.substeps, L, [sign * H for H in hessians])
                 for sign in (1.0, -1.0))


def _per_row_block(rep, options, S: int, L: int, hessians) -> dict:
    """β of Ĥ per mode, laid out as the NLP's row blocks (see :func:`second_order_bounds`)."""
    out = {}
    for i, (rec, H) in enumerate(zip(rep.modes, hessians)):
        valid = rec.in_mode.all(axis=0)                                   # (N, S·L+1)
        beta = backoff_of_hessians(H)                                     # (N, S·L+1, n_c)
        beta = np.where(valid[..., None], beta, np.nan)
        worst = np.nanmax(np.where(np.isnan(beta), -np.inf, beta), axis=1, keepdims=True)
        beta = np.where(np.isnan(beta), np.maximum(worst, 0.0), beta)
        for c, name in enumerate(rec.constraint_names):
            b = beta[..., c]
            out[(i, name, "constraint")] = b[:, ::L].reshape(-1)
            if options.between_points:
                idx = (L * np.arange(S)[:, None] + np.round(
                    L * np.asarray(options.between_fractions))[None, :]).astype(int).ravel()
                out[(i, name, "between")] = b[:, idx].reshape(-1)
            n_w = options.window_points
            out[(i, name, "ante")] = np.full(n_w, b[-1, -1])
            out[(i, name, "post")] = np.full(n_w, b[0, 0])
    return out


def solve_second_order(problem: Problem, formulation: str = "robust",
                       z0: Optional[np.ndarray] = None, rounds: int = 3,
                       tolerance: float = 0.05, eps: float = 0.5, callback=None):
    """Solve, then re-solve with the second-order back-off β of the last plan (β only grows:
    the maximum over the rounds), until β changes by less than ``tolerance`` relative (or
    ``rounds`` re-solves).  The result carries β (``backoff``) and one ``refinement`` entry
    per round; its solve time and iteration count are the totals over all solves.  A plan
    that is not solved (or whose stencil replay breaks down numerically) is returned as it is,
    with the reason in its last ``refinement`` entry."""
    from sqp_robust.solver.sqp import SQPSolver

    start = time.perf_counter()
    result = SQPSolver(problem, formulation).solve(z0, callback)
    beta, log, iterations = None, [], result.iterations
    upper = None
    for r in range(rounds):
        if result.status != "solved":          # nothing to refine (the status says why)
            log.append({"round": r, "status": result.status, "skipped": "plan not solved"})
            break
        try:
            new, upper = second_order_bounds(problem, result.z, eps)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            log.append({"round": r, "status": result.status, "skipped": f"replay: {exc}"})
            break
        merged = new if beta is None else {k: np.maximum(beta[k], v) for k, v in new.items()}
        change = max(float(np.max(np.abs(merged[k] - (0.0 if beta is None else beta[k]))))
                     for k in merged)
        scale = max(float(np.max(v)) for v in merged.values())
        log.append({"round": r, "cost": result.cost, "status": result.status,
                    "max_backoff": scale, "change": change})
        if beta is not None and change <= tolerance * max(scale, 1e-12):
            break
        beta = merged
        result = SQPSolver(problem, formulation, backoff=beta).solve(result.z, callback)
        iterations += result.iterations
    return dataclasses.replace(result, solve_time_s=time.perf_counter() - start,
                               iterations=iterations, backoff=beta, backoff_upper=upper,
                               refinement=tuple(log))
