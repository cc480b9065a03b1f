"""The uncertainty set in scaled coordinates, and where a worst-case search starts.

θ = (p[, x₀]) = θ_n + D s over the uncertain coordinates (Δθ_max,i > 0), D = diag(Δθ_max).
The set is the problem's (``tube``): a product of unit balls ‖s_g‖ ≤ 1, one per group (p,
and x₀ when the problem has an initial-state set; PROBLEMS.md's E and Remark 2), or the unit
box ‖s‖_∞ ≤ 1 for a box tube.

Starts (:mod:`sqp_robust.analysis.verify`) for a constraint c at a plan point with sensitivity
Π_c (eq. 6) and scaled gradient g = Π_c D:

* **first order** — the minimiser of the linear model c + gᵀs over the set: s* = −g/‖g‖ per
  ball (−sign(g) for the box), where the model's minimum is c − ρ_c (eq. 7);
* **second order** — the minimiser of c + gᵀs + ½ sᵀĤs over the ball (a trust-region
  subproblem, :func:`trust_region_minimiser`), Ĥ the curvature in s of the true system's
  constraint value at that point (central differences of a fine replay on
  :func:`sqp_robust.solver.backoff.hessian_stencil`, as the second-order back-off measures
  it);
* **switch timing** — ±(∂τ/∂θ) D normalised for every planned switch (eq. 15): the
  earliest and latest contacts;
* **space filling** — a scrambled Sobol sequence mapped onto the set.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.stats import qmc

from sqp_robust.problem.layout import plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.backoff import hessian_stencil, stencil_hessians
from sqp_robust.tubes.path import constraint_sensitivity

TRS_ITERATIONS = 200


@dataclass(frozen=True, eq=False)
class ScaledSet:
    """θ = nominal + delta·(embedded s); s (n,) lives in the uncertain coordinates only."""

    names: tuple[str, ...]
    nominal: np.ndarray          # (n_θ,)
    delta: np.ndarray            # (n_θ,)
    shape: str                   # "ellipsoid" (a product of balls) or "box"
    groups: tuple[np.ndarray, ...]   # positions in s of each group
    uncertain: np.ndarray        # positions in θ of the coordinates of s
    n_p: int

    @classmethod
    def of(cls, problem) -> "ScaledSet":
        model = problem.compiled_model()
        names = list(model.parameter_names)
        nominal, delta = [problem.p_nominal], [problem.delta_max]
        owner = [np.zeros(model.n_p, dtype=int)]
        if problem.x0_delta is not None:
            names += [f"x0_{s}" for s in model.state_names]
            nominal.append(problem.x0)
            delta.append(problem.x0_delta)
            owner.append(np.ones(model.n_x, dtype=int))
        nominal, delta, owner = (np.concatenate(a) for a in (nominal, delta, owner))
        uncertain = np.nonzero(delta > 0)[0]
        groups = tuple(np.nonzero(owner[uncertain] == g)[0] for g in np.unique(owner)
                       if np.any(owner[uncertain] == g))
        return cls(tuple(names), nominal, delta, problem.tube, groups, uncertain, model.n_p)

    @property
    def n(self) -> int:
        return self.uncertain.size

    def theta(self, S) -> np.ndarray:
        """θ (m, n_θ) of scaled points S (m, n)."""
        S = np.atleast_2d(np.asarray(S, dtype=float))
        out = np.tile(self.nominal, (len(S), 1))
        out[:, self.uncertain] += S * self.delta[self.uncertain]
        return out

    def split(self, Theta):
        """(P (m, n_p), X0 (m, n_x) or None) of θ rows."""
        return Theta[:, :self.n_p], (Theta[:, self.n_p:] if Theta.shape[1] > self.n_p else None)

    def scaled(self, gradient) -> np.ndarray:
        """A θ-gradient (…, n_θ) in s: its uncertain columns times Δθ."""
        return np.asarray(gradient)[..., self.uncertain] * self.delta[self.uncertain]

    def norms(self, S) -> np.ndarray:
        """(m, groups): ‖s_g‖₂ per ball, or ‖s‖_∞ (one group) for the box."""
        S = np.atleast_2d(S)
        if self.shape == "box":
            return np.abs(S).max(axis=1, initial=0.0)[:, None]
        return np.stack([np.linalg.norm(S[:, g], axis=1) for g in self.groups], axis=1)

    def project(self, S) -> np.ndarray:
        """The nearest points of the set."""
        S = np.array(np.atleast_2d(S), dtype=float)
        if self.shape == "box":
            return np.clip(S, -1.0, 1.0)
        for g in self.groups:
            r = np.linalg.norm(S[:, g], axis=1, keepdims=True)
            S[:, g] /= np.maximum(r, 1.0)
        return S

    def frame(self, s) -> np.ndarray:
        """Orthonormal poll directions at s (columns): per ball whose point is on or near its
        sphere, the radial direction and a tangent basis (a Householder reflection of the
        axes); the axes elsewhere and for the box."""
        B = np.eye(self.n)
        if self.shape == "box":
            return B
        for g in self.groups:
            r = np.linalg.norm(s[g])
            if r < 0.5:
                continue
            v = s[g] / r
            w = v.copy()
            w[0] -= 1.0
            if w @ w > 1e-24:
                B[np.ix_(g, g)] = np.eye(g.size) - 2.0 * np.outer(w, w) / (w @ w)
        return B

    def worst_direction(self, G) -> np.ndarray:
        """The minimiser over the set of gᵀs for each row of G (m, n) (first order)."""
        G = np.atleast_2d(G)
        if self.shape == "box":
            return -np.sign(G)
        S = np.zeros_like(G)
        for g in self.groups:
            r = np.linalg.norm(G[:, g], axis=1, keepdims=True)
            S[:, g] = -G[:, g] / np.where(r > 0, r, 1.0)
        return S

    def space_filling(self, count: int, seed: Optional[int]) -> np.ndarray:
        """``count`` scrambled Sobol points mapped onto the set (per ball: Gaussian direction
        by the inverse normal CDF, radius U^(1/n_g); the box: 2U − 1)."""
        if count < 1 or not self.n:
            return np.zeros((0, self.n))
        extra = 0 if self.shape == "box" else len(self.groups)
        U = qmc.Sobol(self.n + extra, scramble=True, seed=seed).random(count)
        if self.shape == "box":
            return 2.0 * U - 1.0
        from scipy.special import ndtri

        S = np.zeros((count, self.n))
        for j, g in enumerate(self.groups):
            d = ndtri(np.clip(U[:, g], 1e-12, 1 - 1e-12))
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
            S[:, g] = d * U[:, self.n + j, None] ** (1.0 / g.size)
        return S

    def to_json(self) -> dict:
        return {"shape": self.shape, "names": list(self.names),
                "nominal": self.nominal.tolist(), "delta": self.delta.tolist(),
                "uncertain": [self.names[i] for i in self.uncertain],
                "groups": [[self.names[self.uncertain[i]] for i in g] for g in self.groups]}


def trust_region_minimiser(g, H) -> np.ndarray:
    """argmin gᵀs + ½ sᵀHs over ‖s‖ ≤ 1 for each row (g (m, n), H (m, n, n)), batched.

    Interior when H ≻ 0 and ‖H⁻¹g‖ ≤ 1; else s = −(H + μI)⁻¹g on the sphere with μ ≥
    max(0, −λ_min) found by bisection on the secular equation ‖s(μ)‖ = 1; in the hard
    case (g ⟂ the lowest eigenvector, ‖s(−λ_min)‖ < 1) the lowest eigenvector fills the
    norm.
    """
    g, H = np.atleast_2d(g), np.atleast_3d(H)
    lam, Q = np.linalg.eigh(0.5 * (H + np.swapaxes(H, 1, 2)))
    gh = np.einsum("mji,mj->mi", Q, g)
    low = np.maximum(0.0, -lam[:, 0])

    def step(mu):
        den = lam + mu[:, None]
        return np.where(np.abs(den) > 1e-14, -gh / np.where(np.abs(den) > 1e-14, den, 1.0),
                        0.0)

    interior = (lam[:, 0] > 0) & (np.linalg.norm(step(np.zeros(len(g))), axis=1) <= 1.0)
    lo, hi = low.copy(), low + np.linalg.norm(g, axis=1) + 1.0
    for _ in range(TRS_ITERATIONS):
        mid = 0.5 * (lo + hi)
        outside = np.linalg.norm(step(mid), axis=1) > 1.0
        lo, hi = np.where(outside, mid, lo), np.where(outside, hi, mid)
    mu = np.where(interior, 0.0, hi)
    sh = step(mu)
    short = ~interior & (np.linalg.norm(sh, axis=1) < 1.0 - 1e-9)
    fill = np.sqrt(np.maximum(0.0, 1.0 - np.sum(sh ** 2, axis=1)))
    sh[short, 0] += fill[short]
    return np.einsum("mij,mj->mi", Q, sh)


@dataclass(frozen=True, eq=False)
class PlanRows:
    """Every checked constraint at every plan sub-step point: ``column`` (index into the
    replay's checks), ``t``, ``value`` c, ``gradient`` g = Π_c D in s (rows, n)."""

    column: np.ndarray
    t: np.ndarray
    value: np.ndarray
    gradient: np.ndarray
    mode_index: np.ndarray
    point: np.ndarray            # position within its mode's points (interval-major)


def planned_trajectory(problem, result):
    """The plan of ``result`` simulated at p_n with its sensitivity Θ (eqs. 4, 12–15) and its
    switch records (∂τ/∂θ, eq. 15) — what the starts need; a result read from JSON records
    x and Θ at the sub-step points, not the switches."""
    model = problem.compiled_model()
    spec, _ = uncertainty_of(problem, model)
    with np.errstate(all="ignore"):
        return simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal,
                             result.z, sensitivity=spec, gains=result.gains)


def plan_rows(traj, model, checks, sset: ScaledSet) -> PlanRows:
    """The :class:`PlanRows` of a planned trajectory with Θ (:func:`planned_trajectory`), for
    ``checks`` = (mode, constraint, label) of the replay."""
    parts = []
    for mt in traj.modes:
        cols = [j for j, (m, _, _) in enumerate(checks) if m == mt.name]
        if not cols or mt.theta is None:
            continue
        N, K = mt.t.shape
        u = traj.point_inputs(mt.index).reshape(N * K, model.n_u)
        y = model.stack(mt.x.reshape(N * K, model.n_x), u, traj.p, mt.t.reshape(-1))
        mode = model.mode(mt.name)
        idx = [mode.constraint_names.index(checks[j][1]) for j in cols]
        ev = mode.constraints(y, 1)
        theta_u = None if mt.theta_u is None else mt.theta_u.reshape((N * K,) +
                                                                     mt.theta_u.shape[2:])
        theta = mt.theta.reshape((N * K,) + mt.theta.shape[2:])
        pi = constraint_sensitivity(ev.jac[:, idx], theta, traj.sensitivity.p_select, model,
                                    theta_u)
        for a, j in enumerate(cols):
            parts.append((np.full(N * K, j), mt.t.reshape(-1), ev.value[:, idx[a]],
                          sset.scaled(pi[:, a]), np.full(N * K, mt.index), np.arange(N * K)))
    if not parts:
        none = np.zeros(0, dtype=int)
        return PlanRows(none, np.zeros(0), np.zeros(0), np.zeros((0, sset.n)), none, none)
    return PlanRows(*(np.concatenate(a) for a in zip(*parts)))


def plan_point_hessians(problem, z, rows: PlanRows, checks, sset: ScaledSet,
                        eps: float = 0.5, refine: int = 16):
    """Ĥ (rows, n, n) in s of the true system's checked constraint at each plan point, by
    central differences of one fine fixed-step replay (``refine`` RK4 steps per plan
    sub-step) over :func:`~sqp_robust.solver.backoff.hessian_stencil` in the uncertain
    parameters (the x₀ block, if any, is left at zero curvature); NaN rows where a stencil
    sample is not in the mode at that point.  Returns (Ĥ, replays)."""
    model = problem.compiled_model()
    layout = plan_layout(problem)
    plan = dataclasses.replace(ReplayPlan.from_decision(problem, layout, z),
                               substeps=layout.substeps * refine)
    p_cols = np.nonzero(sset.uncertain < sset.n_p)[0]
    k = p_cols.size
    stencil = hessian_stencil(k, eps)
    S = np.zeros((len(stencil), sset.n))
    S[:, p_cols] = stencil
    P, _ = sset.split(sset.theta(S))
    rep = replay(model, plan, P, record=True, options=IntegratorOptions.rk4_grid())
    H = np.full((rows.column.size, sset.n, sset.n), np.nan)
    row_names = np.array([checks[j][1] for j in rows.column], dtype=object)
    for i, rec in enumerate(rep.modes):
        if not rec.constraint_names:
            continue
        values = rec.constraints[:, :, ::refine]                     # (stencil, N, S+1, n_c)
        ok = rec.in_mode[:, :, ::refine].all(axis=0).reshape(-1)
        Hm = stencil_hessians(values.reshape(len(stencil), -1, values.shape[-1]), k, eps)
        for c, name in enumerate(rec.constraint_names):
            sel = np.nonzero((rows.mode_index == i) & (row_names == name))[0]
            good = sel[ok[rows.point[sel]]]
            block = np.zeros((good.size, sset.n, sset.n))
            block[np.ix_(np.arange(good.size), p_cols, p_cols)] = Hm[rows.point[good], c]
            H[good] = block
    return H, len(stencil)
