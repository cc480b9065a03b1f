"""Beyond first order: a second-order back-off of the tube radius (issue 12 part 3, issue 27).

The first-order tube bounds Π_c Δp over the ellipsoid (eq. 7).  The replayed constraint is
c(p) = c_n + Π_c Δp + ½ Δpᵀ H_c Δp + …; in scaled coordinates Δp = D s (‖s‖ ≤ 1) the
quadratic term is ½ sᵀ Ĥ s with Ĥ = D H_c D, whose lowest value over the unit ball is
½ min(0, λ_min(Ĥ)).  So c ≥ c_n − ρ_c − β with the back-off

    β = ½ max(0, −λ_min(Ĥ)),

and the plan imposes c − ρ_c − β ≥ 0.  Ĥ is the Hessian in s of the *true* hybrid system's
constraint value at each check point, by central differences of one replay over a stencil of
1 + 2n + 2n(n−1) parameter vectors (``eps`` is the stencil half-width in s, so Ĥ is a secant
curvature over that part of the set), recorded on a fine grid (16 points per plan sub-step).
The replay is the accurate one (error-controlled DOPRI5, the compiled per-sample loop when
numba is there): the 33 quadruped samples take ≈ 0.04 s.  Where a stencil sample is not in
the planned mode at a point (near a switch), that point takes the largest β of its interval.
Each row kind maps the grid's β onto its points (:meth:`~sqp_robust.tubes.rows.RowKind.backoff`).

β is frozen within each QP and line search (as the zero-order radii are: its z-derivative is
not used) and updated *inside* the SQP iteration (:class:`BackoffSchedule`): from the first
iterate whose step is below ``trigger``, β is recomputed whenever the plan has moved by
``trigger`` (the sum of the scaled steps) since the last computation, merged
with the β imposed so far (β only grows) and imposed when it changes by more than
``tolerance`` (relative); a converged plan stops only when β at the plan itself is within
``tolerance`` of the one imposed — the test the separate re-solve rounds applied, without
their restarts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from sqp_robust.kernels import ball_kernel
from sqp_robust.problem.description import Problem
from sqp_robust.problem.layout import plan_layout
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.tubes.guard_clearance import clearance_backoff
from sqp_robust.tubes.guard_crossing import crossing_backoff
from sqp_robust.tubes.kinds import row_kind
from sqp_robust.tubes.rows import RowBlock, RowContext

FINE_POINTS = 16           # stencil grid points per plan sub-step (at least)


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
    return n * int(np.ceil(FINE_POINTS / n))


def second_order_backoff(problem: Problem, z: np.ndarray, eps: float = 0.5) -> dict:
    """β per NLP row block {(mode index, constraint name, kind): array over its points}.

    Only the checked constraints (those with a failure label, as the replay checks them) get
    a back-off; the event-window rows take the β of the mode's nearest plan point.
    """
    return second_order_bounds(problem, z, eps)[0]


def second_order_bounds(problem: Problem, z: np.ndarray, eps: float = 0.5,
                        blocks: Optional[Sequence[RowBlock]] = None,
                        context: Optional[RowContext] = None,
                        integrator: Optional[IntegratorOptions] = None,
                        boundary: bool = False, replays: Optional["StencilReplays"] = None,
                        replay_boundary: bool = False) -> tuple[dict, dict]:
    """(β⁻, β⁺): the back-off below (imposed) and its counterpart above, ½ max(0, λ_max(Ĥ)),
    so that the second-order tube is [c − ρ − β⁻, c + ρ + β⁺] (reported, not imposed), per
    row block of ``blocks`` (default: the robust NLP's).  ``integrator``: the stencil's
    replay (default the accurate one; ``IntegratorOptions("plan")`` is the fixed-step RK4
    on the fine grid that earlier versions used).  ``boundary``: the stencil's directions
    on the boundary of the set replayed too (:func:`boundary_samples`), and β what the
    samples and the quadratic model's exact minimum over the set ask for beyond the
    first-order tube (:func:`_sampled_backoff`; the tube check of
    :mod:`sqp_robust.solver.tube_check`).  ``replay_boundary``: the boundary samples
    replayed along but not used (β from the stencil alone, as without them), so that the
    tube check of the same plan reads the replay from ``replays`` (:class:`StencilReplays`)."""
    if blocks is None or context is None:
        from sqp_robust.solver.nlp import row_structure

        structure = row_structure(problem, "robust")
        blocks, context = structure.blocks, structure.context
    rep, n_s, edge, L, S = _stencil_replay(problem, z, eps, boundary or replay_boundary,
                                           integrator, replays)
    used = edge if boundary else edge[:0]
    n_p = problem.compiled_model().n_p
    grids = [_grid_backoff(rec, stencil_hessians(rec.constraints[:n_s], n_p, eps),
                           [_sampled_backoff(rec.constraints, n_s, used, eps, problem.tube,
                                             sign) for sign in (1.0, -1.0)],
                           None if boundary else n_s)
             for rec in rep.modes]
    impacts = _impact_backoff(rep, n_p, eps, n_s)
    lower, upper = (_per_row_block(rep, blocks, context, S, L, [g[k] for g in grids],
                                   impacts[k]) for k in (0, 1))
    crossing = _crossing_bounds(problem, z, eps, boundary, blocks)
    clear = _clearance_bounds(problem, z, eps, boundary, context)
    return {**lower, **crossing[0], **clear[0]}, {**upper, **crossing[1], **clear[1]}


def tube_check_bounds(problem: Problem, z: np.ndarray, blocks: Sequence[RowBlock],
                      context: RowContext, eps: float = 0.5,
                      replays: Optional["StencilReplays"] = None) -> tuple[dict, dict, tuple]:
    """(β_req, violation, missed) per row block from one replay of the stencil and the
    boundary samples: the back-off the samples and the quadratic model's minimum over the set
    ask for (:func:`second_order_bounds` with ``boundary``), how far a boundary sample of the
    true system goes below 0, max(0, −min_k c(s_k)) (the evidence that the tube is short),
    and the scaled offsets s of the samples that never make their planned switches (a missed
    contact: no back-off can mend it).  ``replays``: a replay of this plan already made
    (:class:`StencilReplays`) is read, not made again."""
    rep, n_s, edge, L, S = _stencil_replay(problem, z, eps, True, None, replays)
    offsets = np.vstack([hessian_stencil(problem.compiled_model().n_p, eps), edge])
    missed_label = ReplayPlan.missed_contact_failure
    missed = tuple(tuple(float(v) for v in offsets[k]) for k, label in enumerate(rep.failure)
                   if label == missed_label)
    n_p = problem.compiled_model().n_p
    out = []
    for samples_only in (False, True):
        grids = [_grid_backoff(rec, stencil_hessians(rec.constraints[:n_s], n_p, eps),
                               (_sampled_backoff(rec.constraints, n_s, edge, eps, problem.tube,
                                                 1.0, samples_only), None))
                 for rec in rep.modes]
        # the impact rows' β is the stencil's curvature, not a sample's violation
        impacts = ({},) if samples_only else _impact_backoff(rep, n_p, eps, n_s)
        beta = _per_row_block(rep, blocks, context, S, L, [g[0] for g in grids], impacts[0])
        out.append({**beta, **_crossing_bounds(problem, z, eps, True, blocks,
                                               samples_only)[0],
                    **_clearance_bounds(problem, z, eps, True, context, samples_only)[0]})
    return out[0], out[1], missed


def _crossing_bounds(problem: Problem, z: np.ndarray, eps: float, boundary: bool, blocks,
                     samples_only: bool = False) -> tuple[dict, dict]:
    """(β⁻, β⁺) of the guard-crossing rows (:func:`~sqp_robust.tubes.guard_crossing.
    crossing_backoff`) by the rule of the other rows: the stencil's curvature, or with the
    boundary samples :func:`_sampled_backoff` (``samples_only``: how far a sample is from
    having crossed); ({}, {}) without such rows."""
    if not any(b.kind == "crossing" for b in blocks):
        return {}, {}
    n_p = problem.compiled_model().n_p
    stencil = hessian_stencil(n_p, eps)
    edge = boundary_samples(n_p, problem.tube) if boundary else stencil[:0]
    found = {}

    def rule(sample):
        found["values"] = values = sample(np.vstack([stencil, edge]))
        return _crossing_rule(values, n_p, len(stencil), edge, eps, problem.tube, 1.0,
                              boundary, samples_only)

    lower = crossing_backoff(problem, z, eps, rule)
    if not lower:
        return {}, {}
    upper = _crossing_rule(found["values"], n_p, len(stencil), edge, eps, problem.tube, -1.0,
                           boundary, samples_only)
    return lower, {k: np.array([float(b)]) for k, b in zip(lower, upper)}


def _clearance_bounds(problem: Problem, z: np.ndarray, eps: float, boundary: bool,
                      context: RowContext, samples_only: bool = False) -> tuple[dict, dict]:
    """(β⁻, β⁺) of the guard-clearance rows (:mod:`~sqp_robust.tubes.guard_clearance`) by
    the crossing rows' rule (:func:`_crossing_rule`) on the guard's values at the samples,
    the plan re-simulated there (:func:`~sqp_robust.tubes.guard_clearance.
    clearance_samples`); ({}, {}) without such rows."""
    if not context.clearance or not problem.tube_options.event_timing:
        return {}, {}
    n_p = problem.compiled_model().n_p
    stencil = hessian_stencil(n_p, eps)
    edge = boundary_samples(n_p, problem.tube) if boundary else stencil[:0]
    offsets = np.vstack([stencil, edge])
    return tuple(clearance_backoff(
        problem, z, offsets, context.clearance,
        lambda values, sign=sign: _crossing_rule(values, n_p, len(stencil), edge, eps,
                                                 problem.tube, sign, boundary, samples_only))
        for sign in (1.0, -1.0))


def _crossing_rule(values, n_p: int, n_s: int, edge, eps: float, norm: str, sign: float,
                   boundary: bool, samples_only: bool) -> np.ndarray:
    """β (n_switches,) from the crossing rows' values at the samples: the stencil's
    curvature (:func:`backoff_of_hessians`) or, with the boundary samples,
    :func:`_sampled_backoff`; ``sign`` −1: the bound above."""
    if not boundary:
        return backoff_of_hessians(stencil_hessians(sign * values, n_p, eps))
    return _sampled_backoff(values, n_s, edge, eps, norm, sign, samples_only)


@dataclass
class StencilReplays:
    """The last accurate replay of the stencil *and* the boundary samples made by one
    solver, for the tube check of the plan it was made at (issue 33: two_mass_hopper's
    replays were half its contact-robust solve).  The β check at a converged iterate
    (:meth:`BackoffSchedule.update`, ``final``) replays the boundary samples along — its β
    still the stencil's alone — and :func:`tube_check_bounds` at that plan reads it instead
    of replaying again.  Keyed on the problem (the object), z and ε; one entry."""

    key: Optional[tuple] = None
    value: Optional[tuple] = None

    def get(self, problem: Problem, z: np.ndarray, eps: float) -> Optional[tuple]:
        if (self.key is not None and self.key[0] is problem and self.key[2] == eps
                and np.array_equal(self.key[1], z)):
            return self.value
        return None

    def put(self, problem: Problem, z: np.ndarray, eps: float, value: tuple) -> None:
        self.key, self.value = (problem, np.array(z, dtype=float), eps), value


def _stencil_replay(problem: Problem, z: np.ndarray, eps: float, boundary: bool, integrator,
                    replays: Optional[StencilReplays] = None):
    """The replay of the stencil (and the boundary samples) on the fine grid: (replay,
    stencil size, boundary samples, fine factor L, plan sub-steps S); the accurate replay
    with the boundary samples is read from / kept in ``replays`` when given."""
    keep = replays is not None and boundary and integrator is None
    if keep and (kept := replays.get(problem, z, eps)) is not None:
        return kept
    model = problem.compiled_model()
    layout = plan_layout(problem)
    L = _fine_factor(problem.tube_options.between_points)
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * L)
    s = hessian_stencil(model.n_p, eps)
    edge = boundary_samples(model.n_p, problem.tube) if boundary else s[:0]
    rep = replay(model, plan, problem.p_nominal + np.vstack([s, edge]) * problem.delta_max,
                 record=True, options=IntegratorOptions() if integrator is None else integrator)
    out = rep, len(s), edge, L, layout.substeps
    if keep:
        replays.put(problem, z, eps, out)
    return out


def boundary_samples(n: int, norm: str = "ellipsoid") -> np.ndarray:
    """Scaled offsets s on the boundary of the uncertainty set: ±eᵢ and (±1, ±1) in every
    pair (i, j) — :func:`hessian_stencil`'s directions at full size; for the ellipsoid
    (‖s‖₂ ≤ 1) the pairs are scaled to ‖s‖ = 1, for the box they are its corners' faces."""
    s = hessian_stencil(n, 1.0)[1:]
    if norm == "box":
        return s
    return s / np.linalg.norm(s, axis=1, keepdims=True)


def ball_minimum(g: np.ndarray, H: np.ndarray, iterations: int = 60,
                 compiled: bool = True) -> np.ndarray:
    """min over ‖s‖₂ ≤ 1 of g·s + ½ sᵀHs (…), vectorised: the trust-region subproblem by its
    dual, max over μ ≥ max(0, −λ_min) of −½ Σ g̃ᵢ²/(λᵢ + μ) − ½μ (g̃ = Qᵀg, H = QΛQᵀ;
    strong duality holds for this problem), a concave function of μ maximised by bisection
    on its derivative ½(Σ g̃ᵢ²/(λᵢ + μ)² − 1).  The bisection runs on the compiled kernel
    where it runs (``compiled``, :func:`sqp_robust.kernels.ball_kernel`: the same arithmetic
    one problem at a time); the NumPy loop below is its reference."""
    lam, Q = np.linalg.eigh(H)
    gt2 = np.einsum("...ji,...j->...i", Q, g) ** 2
    kernel = ball_kernel() if compiled else None
    if kernel is not None and lam.shape[-1] > 0:
        lead = lam.shape[:-1]
        flat = (lambda a: np.ascontiguousarray(a, dtype=float).reshape(-1, a.shape[-1]))
        return kernel.ball_bisection(flat(lam), flat(gt2), int(iterations)).reshape(lead)
    lo = np.maximum(0.0, -lam[..., 0])
    hi = lo + np.sqrt(np.sum(gt2, axis=-1)) + 1.0

    def slope(mu):
        d = lam + mu[..., None]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(gt2 > 0.0, gt2 / np.maximum(d, 1e-300) ** 2, 0.0)
        return np.sum(q, axis=-1) - 1.0

    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        up = slope(mid) > 0.0
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    mu = np.where(slope(np.maximum(0.0, -lam[..., 0])) <= 0.0,
                  np.maximum(0.0, -lam[..., 0]), hi)
    d = lam + mu[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(gt2 > 0.0, gt2 / np.maximum(d, 1e-300), 0.0)
    return -0.5 * np.sum(q, axis=-1) - 0.5 * mu


def stencil_gradients(values: np.ndarray, n: int, eps: float) -> np.ndarray:
    """g (…, n): central differences of :func:`hessian_stencil`'s values ±ε eᵢ, in s."""
    return np.stack([(values[1 + 2 * i] - values[2 + 2 * i]) / (2.0 * eps) for i in range(n)],
                    axis=-1)


def _sampled_backoff(values: np.ndarray, n_s: int, edge: np.ndarray, eps: float, norm: str,
                     sign: float, samples_only: bool = False) -> Optional[np.ndarray]:
    """The back-off the stencil and the boundary samples s_k (``values[n_s:]``) ask for
    beyond the first-order tube ρ̃ = ‖g‖ (g from the stencil's central differences; ‖g‖₁ for
    the box): max of c₀ − ρ̃ − min_k c(s_k) (a sample below the tube) and, for the
    ellipsoid, c₀ − ρ̃ − min_{‖s‖≤1} (c₀ + g·s + ½ sᵀĤs) (the quadratic model's exact minimum
    over the set, :func:`ball_minimum`); ``sign`` −1: the bound above.  None without
    boundary samples.  ``samples_only``: instead, how far the samples' true constraint goes
    below 0, max(0, −min_k c(s_k)) — a failure of the plan at a sample of the set."""
    if not len(edge):
        return None
    values = sign * values
    if samples_only:
        return np.maximum(-np.min(values[n_s:], axis=0), 0.0)
    n = edge.shape[1]
    g = stencil_gradients(values[:n_s], n, eps)
    rho = np.sum(np.abs(g), axis=-1) if norm == "box" else np.linalg.norm(g, axis=-1)
    beta = values[0] - rho - np.min(values[n_s:], axis=0)
    if norm != "box" and not samples_only:
        H = stencil_hessians(values[:n_s], n, eps)
        beta = np.maximum(beta, -rho - ball_minimum(g, H))
    return np.maximum(beta, 0.0)


def _impact_backoff(rep, n_p: int, eps: float, n_s: Optional[int] = None
                    ) -> tuple[dict, dict]:
    """(β⁻, β⁺) {switch j: (n_c,)} of every checked impact's constraints, from their values
    at each stencil sample's own impact (0 where a stencil sample did not switch; the
    first ``n_s`` samples are the stencil)."""
    out: tuple[dict, dict] = ({}, {})
    for j, values in (rep.impact_values or {}).items():
        H = stencil_hessians(values[:n_s], n_p, eps)
        for k, sign in enumerate((1.0, -1.0)):
            out[k][j] = np.nan_to_num(backoff_of_hessians(np.nan_to_num(sign * H, nan=0.0)))
    return out


def _grid_backoff(rec, H: np.ndarray, sampled=(None, None), samples: Optional[int] = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(β⁻, β⁺) (N, S·L+1, n_c) on one mode's fine grid; a point where a stencil sample is in
    another mode takes the largest valid value of its interval.  ``sampled``: (β⁻, β⁺) from
    the boundary samples (:func:`_sampled_backoff`), used instead of the quadratic bound.
    ``samples``: the replay's first samples that count (default: all)."""
    valid = rec.in_mode[:samples].all(axis=0)                             # (N, S·L+1)
    out = []
    for k, sign in enumerate((1.0, -1.0)):
        beta = backoff_of_hessians(sign * H) if sampled[k] is None else sampled[k]
        beta = np.where(valid[..., None], beta, np.nan)
        worst = np.nanmax(np.where(np.isnan(beta), -np.inf, beta), axis=1, keepdims=True)
        out.append(np.where(np.isnan(beta), np.maximum(worst, 0.0), beta))
    return tuple(out)


def _per_row_block(rep, blocks, context, S: int, L: int, grids, impacts=None) -> dict:
    """β of every block whose constraint the replay checks, by its kind's rule (an impact
    row's from ``impacts``: switch → β of its transition's constraints)."""
    out = {}
    for block in blocks:
        rec = rep.modes[block.mode_index]
        if block.kind == "impact" and block.mode_index in (impacts or {}):
            grid = impacts[block.mode_index]
        elif block.name not in rec.constraint_names or block.kind == "input":
            continue
        else:
            grid = grids[block.mode_index][..., rec.constraint_names.index(block.name)]
        beta = row_kind(block.kind).backoff(block, grid, S, L, context)
        if beta is not None:
            out[block.key] = beta
    return out


@dataclass
class BackoffSchedule:
    """The second-order back-off inside one SQP iteration (module docstring).

    :meth:`update` computes β at an iterate and says whether the imposed β changed;
    :attr:`log` keeps one entry per computation (the result's ``second_order``).
    """

    problem: Problem
    blocks: tuple
    context: RowContext
    trigger: float = 1e-2
    tolerance: float = 0.05
    eps: float = 0.5
    beta: Optional[dict] = None          # imposed
    boundary: bool = False               # β also from the boundary samples (tube check)
    replays: Optional[StencilReplays] = None   # the solver's, for the tube check
    upper: Optional[dict] = None         # β⁺ of the last computation (reported)
    log: list = field(default_factory=list)
    _at: Optional[np.ndarray] = None
    _moved: float = 0.0

    def due(self, step: float) -> bool:
        """Whether to compute β at the iterate just accepted after a step of this (scaled)
        norm: the first time once a step is below ``trigger``, then whenever the steps since
        the last computation add up to ``trigger`` (β follows the plan, and a converged plan
        is checked by :meth:`update` anyway)."""
        self._moved += step
        if self.beta is None:
            return step < self.trigger
        return self._moved >= self.trigger

    def summary(self) -> str:
        """Where β was imposed, for the result's message ("" when it never was)."""
        imposed = [e["iteration"] for e in self.log if e.get("applied")]
        if not imposed:
            return ""
        text = f"; second-order back-off imposed at iteration {imposed[0]}"
        if len(imposed) > 1:
            text += f", updated at {len(imposed) - 1} later iterations (the last {imposed[-1]})"
        return text

    def update(self, z: np.ndarray, cost: float, iteration: int, final: bool = False) -> bool:
        """β at z merged with the imposed one; imposed if it moved by more than the
        tolerance (or if none was and it is not zero).  Returns whether the imposed β
        changed.  ``final``: z is a converged iterate, which the tube check replays next:
        the boundary samples are replayed along, kept in :attr:`replays`.  Raises the
        replay's numerical errors (ArithmeticError, ValueError, LinAlgError)."""
        if self._at is not None and np.array_equal(self._at, z):
            return False
        self._at, self._moved = np.array(z, dtype=float), 0.0
        new, self.upper = second_order_bounds(
            self.problem, z, self.eps, self.blocks, self.context, boundary=self.boundary,
            replays=self.replays, replay_boundary=final and self.replays is not None)
        old = self.beta
        merged = new if old is None else {k: np.maximum(old.get(k, 0.0), v)
                                          for k, v in new.items()}
        change = max((float(np.max(np.abs(v - (0.0 if old is None else old.get(k, 0.0)))))
                      for k, v in merged.items()), default=0.0)
        scale = max((float(np.max(v)) for v in merged.values()), default=0.0)
        # the first β is imposed unless it is zero everywhere (Δ = 0: nothing to tighten)
        applied = scale > 0.0 if old is None else change > self.tolerance * max(scale, 1e-12)
        self.log.append({"round": len(self.log), "iteration": iteration, "cost": cost,
                         "max_backoff": scale, "change": change, "applied": applied})
        if applied:
            self.beta = merged
        return applied
