"""The worst case over the uncertainty set, on the true hybrid system (issue 23).

A robust plan promises that its checked constraints hold for every θ = (p[, x₀]) in the set.
:func:`verify` searches the set (:class:`~sqp_robust.analysis.worst_case.ScaledSet`: the ellipsoid —
a product of balls with an initial-state set — or the box of a box tube) for the θ where the
**accurate replay** (:mod:`sqp_robust.replays.engine`: its own switch times, early and late
contacts, missed contacts; Monte Carlo's failure rule and labels) comes closest to failing.

* **Margins.**  One replay per θ gives, for every checked constraint (mode, constraint), its
  smallest value over the replay (``Replay.margins``: failed samples followed to the end, so
  a failure is a negative margin), and the contact margin T_end − τ_last (negative for a
  missed contact).  The search compares them in units of each column's largest first-order
  tube radius over the plan (a margin of −1 is one tube radius short); samples whose replay
  fails numerically count as no evidence (+inf).
* **Starts** (:mod:`sqp_robust.analysis.worst_case`): for every checked constraint at every plan
  sub-step point the first-order worst direction s* = −Π_c D/‖Π_c D‖ (per ball), ranked by
  the first-order margin c − ρ_c and de-duplicated; with the second-order back-off
  (``tube.second_order``) the trust-region minimiser of the second-order model at the best of
  those points; ± the switch-time sensitivity ∂τ/∂θ D of every planned switch; the nominal θ;
  and a scrambled Sobol set on the set.  All are replayed in one batch, in rank order.
* **Local refinement**: the best starts (their own column's margin, then distinct points)
  run a batched projected pattern search (:mod:`sqp_robust.analysis.pattern_search`; why
  derivative-free: the replay's margin is piecewise smooth in θ and the replay has no
  sensitivities), every start's polls in one replay call per round, the budget going to the
  lowest margins first.
* **Verdict**: ``falsified`` when a replayed θ in the set fails (a margin < 0), else
  ``no_violation_found``.  θ_worst is then replayed again (:mod:`sqp_robust.analysis.verify_report`
  keeps the report): at a 10× tighter tolerance, and — open loop — by fixed-step RK4 with
  h ≤ 1e-4 s on the refined plan grid, crossings located on every step (a different
  integrator and event location from the adaptive DOPRI5 of the search).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.common.progress import progress_lines
from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.pattern_search import SearchOptions, objective_values, pattern_search
from sqp_robust.analysis.verify_report import VerifyResult, WorstCase, confirm, search_evidence
from sqp_robust.analysis.worst_case import (PlanRows, ScaledSet, plan_point_hessians,
                                            plan_rows, planned_trajectory,
                                            trust_region_minimiser)
from sqp_robust.common.parallel import executor, worker_count
from sqp_robust.common.threads import limited_blas_threads
from sqp_robust.replays.engine import replay
from sqp_robust.replays.events import TIE_TOLERANCE
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.outcome import NUMERICAL_FAILURE
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.problem.loading import load_problem
from sqp_robust.results.solve_result import SolveResult, as_solve_result
from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

DEFAULT_BUDGET = 2000
PER_COLUMN = 8                 # first-order (and second-order) starts per checked constraint
LOCAL_SEARCHES = 8
SAME_POINT = 0.05              # starts closer than this (in s) are one
FINE_STEP = 1e-4               # s: the fixed-step confirmation replay


@dataclass(frozen=True, eq=False)
class MarginTask:
    """One batch of θ to replay (picklable: the unit of work of a worker)."""

    model: object               # montecarlo.ModelRef
    plan: ReplayPlan
    p: np.ndarray
    x0: Optional[np.ndarray]
    options: IntegratorOptions


def margin_chunk(task: MarginTask):
    """(margins with the contact margin as the last column (m, C+1), their times, labels)."""
    rep = replay(task.model.load(), task.plan, task.p, record=False, x0_samples=task.x0,
                 options=task.options, margins=True)
    last_contact = rep.switch_times[:, -1:] if rep.switch_times.shape[1] else \
        np.full((len(task.p), 1), np.nan)
    return (np.hstack([rep.margins, rep.contact_margin[:, None]]),
            np.hstack([rep.margin_times, last_contact]), rep.failure, rep.switch_times)


class Archive:
    """Every replayed θ in evaluation order, and the search's objective on it.

    ``__call__(S)`` replays the scaled points S (in chunks over ``mapper``) and returns the
    normalised margins F (m, C+1) = margin / scale (+inf where the replay failed
    numerically)."""

    def __init__(self, model_ref, plan, sset: ScaledSet, options, scales, mapper, workers):
        self.model_ref, self.plan, self.sset, self.options = model_ref, plan, sset, options
        self.scales, self.mapper, self.workers = scales, mapper, workers
        self.S, self.margins, self.times, self.labels, self.batches = [], [], [], [], []
        self.switches = []

    def __call__(self, S) -> np.ndarray:
        S = np.atleast_2d(S)
        P, X0 = self.sset.split(self.sset.theta(S))
        pieces = max(1, min(self.workers, len(S) // 16))
        bounds = np.linspace(0, len(S), pieces + 1).astype(int)
        tasks = [MarginTask(self.model_ref, self.plan, P[a:b], None if X0 is None else X0[a:b],
                            self.options) for a, b in zip(bounds[:-1], bounds[1:])]
        parts = list(self.mapper(margin_chunk, tasks))
        margins, times, labels, switches = (np.concatenate(a) for a in zip(*parts))
        self.S.append(S)
        self.switches.append(switches)
        self.margins.append(margins)
        self.times.append(times)
        self.labels.append(labels)
        self.batches.append(len(S))
        return self.normalised(margins, labels)

    def normalised(self, margins, labels) -> np.ndarray:
        F = margins / self.scales
        F[labels == NUMERICAL_FAILURE] = np.inf
        return F

    @property
    def count(self) -> int:
        return int(sum(self.batches))

    def progress(self, what: str) -> str:
        failed = int(np.sum(self.failed_mask()))
        numerical = int(np.sum(self.numerical_mask()))
        return f"verify: {what}: {self.count} replays, {failed} failed" + \
            (f" ({numerical} numerically)" if numerical else "")

    def stacked(self):
        """(S, margins, times, labels, switch times) of every replay so far."""
        return tuple(np.concatenate(a) for a in (self.S, self.margins, self.times, self.labels,
                                                 self.switches))

    def _labels(self) -> np.ndarray:
        return np.concatenate(self.labels) if self.labels else np.zeros(0, dtype=object)

    def failed_mask(self) -> np.ndarray:
        """Replays that fail — a checked constraint < 0, a missed contact, or numerically
        (Monte Carlo's rule: every label counts)."""
        return self._labels() != None  # noqa: E711

    def numerical_mask(self) -> np.ndarray:
        return self._labels() == NUMERICAL_FAILURE


def margin_columns(plan: ReplayPlan):
    """(mode, constraint, label) of every margin column: the checks, then the contact."""
    return list(plan.checks) + [(plan.modes[-1], "contact", plan.missed_contact_failure)]


def column_scales(rows: PlanRows, columns, traj, plan: ReplayPlan, sset: ScaledSet
                  ) -> np.ndarray:
    """Each column's largest first-order radius over the plan (the contact: the largest
    switch-time tube ρ_τ, at least 1e-3 of the horizon); 1 where nothing is sensitive."""
    scales = np.ones(len(columns))
    radius = np.linalg.norm(rows.gradient, axis=1)
    for j in range(len(columns) - 1):
        r = radius[rows.column == j]
        if r.size and r.max() > 0:
            scales[j] = r.max()
    rho = [float(np.linalg.norm(sset.scaled(sw.dtau_dtheta))) for sw in traj.switches
           if sw.dtau_dtheta is not None]
    horizon = plan.mode_starts[-1] - plan.mode_starts[0]
    scales[-1] = max(rho + [1e-3 * horizon])
    return scales


def _dedupe(S, columns, predicted, per_column: int):
    """Per column, in order of predicted margin: drop points within SAME_POINT of a kept one;
    keep at most ``per_column``.  Returns the kept indices."""
    keep = []
    for c in np.unique(columns):
        idx = np.nonzero(columns == c)[0]
        idx = idx[np.argsort(predicted[idx], kind="stable")]
        kept = []
        for k in idx:
            if len(kept) >= per_column:
                break
            if all(np.linalg.norm(S[k] - S[j]) > SAME_POINT for j in kept):
                kept.append(k)
        keep += kept
    return np.array(sorted(keep), dtype=int)


def first_order_starts(rows: PlanRows, sset: ScaledSet, scales):
    """(S, columns, predicted normalised margin (c − ρ)/scale) at every plan point."""
    S = sset.worst_direction(rows.gradient)
    predicted = (rows.value + np.einsum("ki,ki->k", rows.gradient, S)) / scales[rows.column]
    keep = _dedupe(S, rows.column, predicted, PER_COLUMN)
    return S[keep], rows.column[keep], predicted[keep], keep


def second_order_starts(problem, z, rows: PlanRows, keep, sset: ScaledSet, checks, scales):
    """The trust-region minimisers of c + gᵀs + ½ sᵀĤs at the kept first-order rows (ball
    sets; the x₀ block first order), and the stencil replays it took."""
    sub = PlanRows(*(getattr(rows, f)[keep] for f in PlanRows.__dataclass_fields__))
    H, replays = plan_point_hessians(problem, z, sub, checks, sset)
    ok = np.isfinite(H).all(axis=(1, 2))
    S = sset.worst_direction(sub.gradient)
    p_cols = np.nonzero(sset.uncertain < sset.n_p)[0]
    if ok.any():
        g = sub.gradient[np.ix_(ok, p_cols)]
        S[np.ix_(ok, p_cols)] = trust_region_minimiser(g, H[np.ix_(ok, p_cols, p_cols)])
    model = sub.value + np.einsum("ki,ki->k", sub.gradient, S) + \
        0.5 * np.einsum("ki,kij,kj->k", S, np.nan_to_num(H), S)
    return S[ok], sub.column[ok], (model / scales[sub.column])[ok], replays


def switch_starts(traj, sset: ScaledSet):
    """± the worst switch-time directions of every planned switch (eq. 15), all columns."""
    rows = [sset.scaled(sw.dtau_dtheta) for sw in traj.switches
            if sw.dtau_dtheta is not None and np.any(sset.scaled(sw.dtau_dtheta))]
    if not rows:
        return np.zeros((0, sset.n))
    G = np.array(rows)
    return np.vstack([sset.worst_direction(G), sset.worst_direction(-G)])


def collect_starts(problem, result, traj, rows, sset, checks, scales, seed,
                   second_order: bool):
    """Every start, ranked: (S, columns, predicted, sources, stencil replays)."""
    S1, c1, m1, keep = first_order_starts(rows, sset, scales)
    parts = [(S1, c1, m1, "first_order")]
    stencil = 0
    if second_order and sset.shape == "ellipsoid" and len(keep):
        S2, c2, m2, stencil = second_order_starts(problem, result.z, rows, keep, sset, checks,
                                                  scales)
        parts.append((S2, c2, m2, "second_order"))
    Sw = switch_starts(traj, sset)
    parts.append((Sw, np.full(len(Sw), -1), np.full(len(Sw), np.nan), "switch_timing"))
    parts.append((np.zeros((1, sset.n)), np.array([-1]), np.array([np.nan]), "nominal"))
    Sq = sset.space_filling(16 if sset.n > 2 else 8, seed)
    parts.append((Sq, np.full(len(Sq), -1), np.full(len(Sq), np.nan), "space_filling"))
    S = np.vstack([p[0] for p in parts])
    columns = np.concatenate([p[1] for p in parts]).astype(int)
    predicted = np.concatenate([p[2] for p in parts])
    sources = np.concatenate([np.full(len(p[0]), p[3], dtype=object) for p in parts])
    order = np.argsort(np.where(np.isnan(predicted), np.inf, predicted), kind="stable")
    return S[order], columns[order], predicted[order], sources[order], stencil


def choose_searches(S, columns, values, count: int, taken=(), ends=(), per_column: int = 2):
    """The next ``count`` starts to refine: the lowest by their own column's value, at most
    ``per_column`` per column while others wait (then any), none within SAME_POINT of a
    start already chosen or ``taken``, or of an earlier search's end in its column."""
    order = [k for k in np.argsort(values, kind="stable") if np.isfinite(values[k])]
    seen = [(columns[j], S[j]) for j in taken] + [(e.column, e.s) for e in ends]
    chosen = []
    for cap in (per_column, count):
        for k in order:
            if len(chosen) >= count:
                break
            if k in chosen or sum(columns[j] == columns[k] for j in chosen) >= cap:
                continue
            if all(c != columns[k] or np.linalg.norm(s - S[k]) > SAME_POINT for c, s in
                   seen + [(columns[j], S[j]) for j in chosen]):
                chosen.append(k)
    return np.array(chosen, dtype=int)


def refine(archive, S0, c0, values, budget: int, search: SearchOptions, count: int,
           log=None):
    """Batched local searches (:func:`pattern_search`) from the best starts, ``count`` at a
    time, until the budget is spent or no distinct start is left: (chosen, ends)."""
    chosen, ends = np.zeros(0, dtype=int), []
    poll = 2 * archive.sset.n + 1
    while budget - archive.count >= poll:
        new = choose_searches(S0, c0, values, count, chosen, ends)
        if not new.size:
            break
        ends += pattern_search(archive, S0[new], values[new], c0[new], archive.sset.project,
                               budget - archive.count, search, archive.sset.frame, ends)
        chosen = np.concatenate([chosen, new])
        if log is not None:
            log(archive.progress(f"{len(ends)} local searches"))
    return chosen, ends


ZERO_AT_SWITCH = 1e-9          # tube radii: a margin this close to 0 at its own switch


def _at_own_switch(margin, time, scale, exits) -> bool:
    """A margin that is 0 (to ZERO_AT_SWITCH tube radii) at the sample's own switch out of
    the column's mode: a guard, or a constraint vanishing with it, at its switch — 0 by
    construction (the failure rule counts that crossing as the switch), no information."""
    return bool(np.isfinite(margin) and abs(margin) <= ZERO_AT_SWITCH * scale and
                np.any(np.abs(exits - time) <= TIE_TOLERANCE))


def worst_cases(archive: Archive, columns, scales, exits):
    """Per column its lowest replayed margin, with θ, s and time (:class:`WorstCase`);
    replays that failed numerically hold no margin (+inf: none, when every one did);
    ``exits[j]``: the planned indices of the switches out of column j's mode."""
    S, margins, times, labels, switches = archive.stacked()
    F = archive.normalised(margins, labels)
    out = []
    for j, (mode, name, label) in enumerate(columns):
        k = int(np.argmin(F[:, j]))
        # +inf: no margin (every replay failed numerically); −inf is a margin: a sample that
        # never reaches its last planned contact has the contact margin −inf, and fails
        margin = np.inf if np.isnan(F[k, j]) or F[k, j] == np.inf else float(margins[k, j])
        own = j < len(columns) - 1 and _at_own_switch(margin, times[k, j], scales[j],
                                                      switches[k, exits[j]])
        out.append(WorstCase(mode, name, label, float(scales[j]), margin,
                             archive.sset.theta(S[k])[0], S[k], float(times[k, j]),
                             bool(margin < 0), k, not own))
    return out


def mode_exits(plan: ReplayPlan, columns) -> list[list[int]]:
    """Per margin column, the planned switches (indices into the switch times) out of its
    mode."""
    return [[i for i, m in enumerate(plan.modes[:-1]) if m == mode] for mode, _, _ in columns]


def numerical_failures(archive: Archive) -> dict:
    """How many replays failed numerically (a non-finite state, a singular system, the step
    budget), and the first: its position in the evaluation order, θ and s."""
    bad = np.nonzero(archive.numerical_mask())[0]
    out = {"count": int(bad.size), "first_replay": None, "theta": None, "s": None}
    if bad.size:
        S = np.concatenate(archive.S)
        out.update(first_replay=int(bad[0]) + 1, s=S[bad[0]].tolist(),
                   theta=archive.sset.theta(S[bad[0]])[0].tolist())
    return out


def first_failure(archive: Archive) -> Optional[int]:
    """1-based position, in evaluation order, of the first replay that fails (None: none)."""
    failed = np.nonzero(archive.failed_mask())[0]
    return int(failed[0]) + 1 if failed.size else None


class PlanNotSimulated(ValueError):
    """The plan fails numerically at the nominal parameters (a non-finite state, a singular
    system): no worst case to search for."""


def _simulated(problem, result, sset: ScaledSet):
    """The planned trajectory with Θ (ValueError when the plan does not simulate or the set
    is a point)."""
    if not sset.n:
        raise ValueError("verify needs an uncertainty set with a non-zero half-width")
    try:
        return planned_trajectory(problem, result)
    except NUMERICAL_FAILURES as exc:
        raise PlanNotSimulated(f"the plan does not simulate: {exc}") from None


def check_verifiable(result) -> None:
    """A plan to verify: not the output of a solve that failed (ValueError naming the
    status; a plan stopped at max_iterations or infeasible is verified as it is)."""
    if result.status == "failed":
        raise ValueError("status: is 'failed': the solve produced no plan to verify")


def _is_result(value) -> bool:
    return isinstance(value, SolveResult) or (isinstance(value, dict) and "modes" in value
                                              and "status" in value)


@limited_blas_threads
def verify(problem, result=None, budget: int = DEFAULT_BUDGET, workers=1,
           options: Optional[IntegratorOptions] = None, seed: Optional[int] = 0,
           search: SearchOptions = SearchOptions(), local_searches: int = LOCAL_SEARCHES,
           model_file: Optional[str] = None, progress=False) -> VerifyResult:
    """Search the uncertainty set for the plan's worst case on the true system (module
    docstring).  The calls of the analysis take the problem first, then the plan, as
    :func:`~sqp_robust.analysis.montecarlo.monte_carlo` does: ``problem`` (a Problem, or None
    for the result's own), ``result`` a :class:`~sqp_robust.results.solve_result.SolveResult`
    or its JSON; ``budget`` bounds the accurate replays of the search; ``workers`` as in
    ``monte_carlo``.  The 0.2 order ``verify(result[, problem])`` still works, with a
    :class:`DeprecationWarning`, until 0.4."""
    if _is_result(problem) and not _is_result(result):
        warnings.warn("verify(result, problem) is deprecated since sqp-robust 0.3; call "
                      "verify(problem, result) (problem None: the result's own)",
                      DeprecationWarning, stacklevel=3)
        problem, result = result, problem
    if result is None:
        raise TypeError("verify(problem, result): the result (a SolveResult or its JSON) "
                        "is missing")
    if problem is not None:
        problem = load_problem(problem)
    if budget < 1:
        raise ValueError(f"budget must be at least 1, got {budget}")
    start, cpu = time.perf_counter(), time.process_time()
    result = as_solve_result(result, problem)
    check_verifiable(result)
    problem = problem or result.problem
    options = options or IntegratorOptions()
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(result, problem)
    sset, columns = ScaledSet.of(problem), margin_columns(plan)
    traj = _simulated(problem, result, sset)
    rows = plan_rows(traj, model, plan.checks, sset)
    scales = column_scales(rows, columns, traj, plan, sset)
    S0, c0, predicted, sources, stencil = collect_starts(
        problem, result, traj, rows, sset, plan.checks, scales, seed,
        problem.tube_options.second_order)
    S0, c0, predicted, sources = (a[:max(1, budget // 3)] for a in (S0, c0, predicted, sources))
    log = progress_lines(progress)
    ref = ModelRef.of(model, model_file)
    with executor(workers) as mapper:
        archive = Archive(ref, plan, sset, options, scales, mapper, worker_count(workers))
        values = objective_values(archive(S0), c0)
        if log is not None:
            log(archive.progress(f"{len(S0)} starts"))
        chosen, ends = refine(archive, S0, c0, values, budget, search, local_searches, log)
    worst = worst_cases(archive, columns, scales, mode_exits(plan, columns))
    evidence = search_evidence(budget, sources, chosen, ends, columns, sset, search, stencil)
    return VerifyResult.build(problem, result, sset, options, worst, archive.count,
                              first_failure(archive), evidence,
                              lambda w: confirm(model, plan, sset, w, columns, options,
                                                FINE_STEP),
                              (start, cpu), numerical_failures(archive))

