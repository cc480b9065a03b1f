"""Batched projected pattern search: many local minimisations over a convex set at once.

Used by :mod:`sqp_robust.analysis.verify` to minimise the true hybrid system's constraint
margins over the uncertainty set, in scaled coordinates s (the set is ‖s‖ ≤ 1 per group, or a
box).  Why a derivative-free method: the replay's margin is only piecewise smooth in s (a
kink wherever the time of the minimum jumps, or the event order changes), and the replay has
no sensitivities of its own; the search dimension is small (n_θ ≲ 8), so a poll of 2n points
per start is cheap, and the polls of every start go to the objective in one batched call.

Each start k holds (s_k, f_k, δ_k).  One round polls, for every active start, the projected
points P(s_k ± δ_k b_i) along the columns b_i of an orthonormal ``frame(s_k)`` (the set's:
for a ball, the radial direction and the tangent space at s_k, so that a poll along the
boundary moves by δ_k and is not shortened by the projection; the identity for a box) and —
after its first poll — the projected minimiser of the separable quadratic model of that poll
(central differences gᵢ and curvatures cᵢ along bᵢ: the step −gᵢ/cᵢ where cᵢ > 0, else
2δ_k downhill, each at most 4δ_k), which turns the poll into a finite-difference
quasi-Newton step where the margin is smooth.  The best poll replaces s_k if it is lower by
at least ``decrease``·δ_k² (a sufficient decrease: the projected polls are not on a lattice,
and without it a start creeps along a curved boundary by ever smaller gains); if none is,
δ_k is halved.  A start has converged when δ_k < ``min_step`` after an
unsuccessful poll: no better point at the final step size.  Two starts of the same objective
closer than half their step sizes are one: the higher stops (``merged_into``); so does a
start that comes that close to the lower end point of an earlier search (``previous``).  A
round funds the starts with the lowest f_k first until the budget is spent.

The objective is evaluated as a matrix F (m, C) of C columns (one replay gives every
constraint's margin); start k minimises column ``columns[k]`` (−1: the smallest column).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np


@dataclass(frozen=True)
class SearchOptions:
    """Step sizes (in s) and the poll budget of :func:`pattern_search`."""

    initial_step: float = 0.25
    min_step: float = 1e-4
    decrease: float = 1e-3
    max_rounds: int = 200

    def __post_init__(self):
        if not 0 < self.min_step <= self.initial_step:
            raise ValueError("need 0 < min_step <= initial_step")


@dataclass(frozen=True)
class LocalSearch:
    """The end of one start's search: where it stopped, and why."""

    column: int
    start: np.ndarray
    start_value: float
    s: np.ndarray
    value: float
    step: float
    rounds: int
    evaluations: int
    converged: bool                  # δ < min_step after an unsuccessful poll
    merged_into: Optional[int]       # the start it ran into (same column), or None
    gradient: Optional[np.ndarray]   # central differences of its last poll (None: never polled)
    curvature: Optional[np.ndarray] = None   # along the frame of its last poll


def objective_values(F: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """f of each row of F (m, C) for its column (−1: the row's smallest column)."""
    smallest = np.min(F, axis=1) if F.shape[1] else np.full(len(F), np.inf)
    picked = F[np.arange(len(F)), np.maximum(columns, 0)]
    return np.where(columns < 0, smallest, picked)


def _polls(s, step, model_point, project, basis):
    """The poll points of one start: P(s ± δ bᵢ), then the last poll's model point if any."""
    E = np.vstack([basis.T, -basis.T]) * step
    points = [s + E] + ([] if model_point is None else [model_point[None]])
    return project(np.vstack(points))


def _differences(values, f0, step, basis):
    """Central differences gᵢ and curvatures cᵢ along the frame from the first 2n poll
    values around f0 (non-finite ones as 0), and the separable model's minimiser step B d."""
    n = basis.shape[1]
    plus, minus = values[:n], values[n:2 * n]
    ok = np.isfinite(plus) & np.isfinite(minus)
    ok_c = ok & np.isfinite(f0)                  # the curvature needs f0 too
    plus, minus = np.where(ok, plus, 0.0), np.where(ok, minus, 0.0)   # no inf − inf warnings
    centre = np.where(ok_c, f0, 0.0)
    g = np.where(ok, (plus - minus) / (2.0 * step), 0.0)
    c = np.where(ok_c, (plus - 2.0 * centre + minus) / step ** 2, 0.0)
    d = np.where(c > 0, -g / np.where(c > 0, c, 1.0), -2.0 * step * np.sign(g))
    return g, c, basis @ np.clip(d, -4.0 * step, 4.0 * step)


class _Starts:
    """The mutable state of every start during :func:`pattern_search` (internal)."""

    def __init__(self, S0, f0, columns, step, previous):
        k = len(S0)
        self.previous, self.offset = previous, len(previous)
        self.start, self.start_value = S0.copy(), f0.copy()
        self.s, self.f, self.columns = S0.copy(), f0.copy(), np.asarray(columns, dtype=int)
        self.step = np.full(k, float(step))
        self.rounds = np.zeros(k, dtype=int)
        self.evaluations = np.zeros(k, dtype=int)
        self.active = np.ones(k, dtype=bool)
        self.converged = np.zeros(k, dtype=bool)
        self.merged = np.full(k, -1)
        self.gradient, self.curvature, self.model_point = [None] * k, [None] * k, [None] * k

    def merge_duplicates(self) -> None:
        """Two active starts of one column within half of both step sizes: the higher one
        stops; so does one within half its step of a lower earlier end point."""
        live = np.nonzero(self.active)[0]
        for b in live:
            for i, e in enumerate(self.previous):
                if e.column == self.columns[b] and e.value <= self.f[b] and \
                        np.linalg.norm(e.s - self.s[b]) <= 0.5 * self.step[b]:
                    self.active[b], self.merged[b] = False, i
                    break
        for a in live[np.argsort(self.f[live], kind="stable")]:
            if not self.active[a]:
                continue
            for b in live:
                if b == a or not self.active[b] or self.columns[b] != self.columns[a]:
                    continue
                near = 0.5 * min(self.step[a], self.step[b])
                if np.linalg.norm(self.s[a] - self.s[b]) <= near and self.f[b] >= self.f[a]:
                    self.active[b], self.merged[b] = False, self.offset + a

    def result(self) -> list[LocalSearch]:
        return [LocalSearch(int(self.columns[k]), self.start[k], float(self.start_value[k]),
                            self.s[k], float(self.f[k]), float(self.step[k]),
                            int(self.rounds[k]), int(self.evaluations[k]),
                            bool(self.converged[k]),
                            None if self.merged[k] < 0 else int(self.merged[k]),
                            self.gradient[k], self.curvature[k]) for k in range(len(self.s))]


def pattern_search(evaluate: Callable[[np.ndarray], np.ndarray], S0: np.ndarray,
                   f0: np.ndarray, columns, project: Callable[[np.ndarray], np.ndarray],
                   budget: int, options: SearchOptions = SearchOptions(),
                   frame: Optional[Callable[[np.ndarray], np.ndarray]] = None,
                   previous: tuple = ()) -> list[LocalSearch]:
    """Minimise from every start of S0 (k, n) with values f0 (k,) (module docstring).

    ``evaluate(S)`` returns F (m, C) for points S (m, n) (each call is one batch);
    ``project`` maps points onto the set; ``frame(s)`` (n, n) the poll directions at s as
    orthonormal columns (default: the coordinate axes); ``budget`` bounds the evaluated
    points in total; ``previous``: the :class:`LocalSearch` ends of earlier calls (the new
    searches are numbered after them, in ``merged_into`` too).
    """
    frame = frame or (lambda s: np.eye(s.size))
    st = _Starts(np.asarray(S0, dtype=float), np.asarray(f0, dtype=float), columns,
                 options.initial_step, list(previous))
    spent = 0
    for _ in range(options.max_rounds):
        st.merge_duplicates()
        order = np.nonzero(st.active)[0]
        order = order[np.argsort(st.f[order], kind="stable")]
        chosen, polls, bases = [], [], []
        for k in order:
            basis = frame(st.s[k])
            P = _polls(st.s[k], st.step[k], st.model_point[k], project, basis)
            if spent + sum(len(p) for p in polls) + len(P) > budget:
                break
            chosen.append(k)
            polls.append(P)
            bases.append(basis)
        if not chosen:
            break
        F = evaluate(np.vstack(polls))
        spent += len(F)
        offset = 0
        for k, P, basis in zip(chosen, polls, bases):
            values = objective_values(F[offset:offset + len(P)], np.full(len(P), st.columns[k]))
            offset += len(P)
            st.rounds[k] += 1
            st.evaluations[k] += len(P)
            g, c, step = _differences(values, st.f[k], st.step[k], basis)
            st.gradient[k], st.curvature[k] = basis @ g, c
            st.model_point[k] = project((st.s[k] + step)[None])[0]
            best = int(np.argmin(values))
            if values[best] < st.f[k] - options.decrease * st.step[k] ** 2:
                st.s[k], st.f[k] = P[best], values[best]
            else:
                st.step[k] *= 0.5
                if st.step[k] < options.min_step:
                    st.active[k], st.converged[k] = False, True
    return st.result()
