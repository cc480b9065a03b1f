"""The nonlinear program of one planning problem in one formulation (paper eqs. 21–25).

Decision variables z = (inputs of every interval, δt per mode) (:class:`PlanLayout`).  States
and sensitivities come from single-shooting simulation (:mod:`sqp_robust.simulation.planned`), so the
NLP is

    minimise    J(z) = ‖r(z)‖²                 (inputs √R u, terminal √Q (x_N − x_ref))
    subject to  g_m(x_{m,N}(z)) = 0            (every planned switch)
                c(z) − ρ_c(z) ≥ 0              (every path constraint at every RK4 sub-step
                                                point, the robust ones also at the check
                                                points between them and in the event-timing
                                                windows; c ≥ 0 in the ``nominal``
                                                formulation, at the plan and between points)
                (u − u_min) − ρ_u ≥ 0,  (u_max − u) − ρ_u ≥ 0   (input tubes, closed loop)
                lower ≤ z ≤ upper

The formulations: ``nominal`` (c ≥ 0 at the plan and between points: with Δ = 0 it is the
robust problem), ``robust`` (c ≥ ρ_c with the exact ∂ρ/∂z from
second-order sensitivities) and ``zero_order`` (ρ frozen at the last linearisation, as in
acados' zoRO).  :meth:`PlanningNLP.evaluate` is a pure function of (z, feedback gains, frozen
radii, :class:`NLPData`); everything fixed — layout, row structure, objective weights — is
computed once in the constructor, and what a re-solve may change without rebuilding them —
the initial state, the terminal target, the uncertainty set, the imposed back-off β, the
time-step bounds, the input weights' values — is an
:class:`NLPData` value passed to every evaluation (the constructor's is :attr:`PlanningNLP.data`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping, Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.compiled.rigid3d.contact import EulerSingularityError
from sqp_robust.problem.description import FORMULATIONS, Problem
from sqp_robust.problem.layout import PlanLayout, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import SensitivitySpec, UncertaintySet, uncertainty_of
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.simulation.feedback import feedback_gains
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.simulation.trajectory import (NUMERICAL_FAILURES, PlannedTrajectory,  # noqa: F401
                                              SingularStateError)
from sqp_robust.solver.sanity import vanishing_at_entry
from sqp_robust.tubes.between_points import refine_batch_key
from sqp_robust.tubes.continuous import window_constraints
from sqp_robust.tubes.guard_clearance import guard_clearance_constraints
from sqp_robust.tubes.kinds import ROW_KINDS, row_kind
from sqp_robust.tubes.nonfinite import NonFiniteRowError, describe_non_finite
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowBlock, RowContext, RowPass


@dataclass(frozen=True)
class RowStructure:
    """The fixed row structure of the NLP: the blocks of every row kind
    (:mod:`sqp_robust.tubes.kinds`, in registry order) and the causal sparsity masks."""

    blocks: tuple[RowBlock, ...]
    eq_mask: np.ndarray        # (n_eq, n_z) structural non-zeros of the guard rows
    in_mask: np.ndarray        # (n_in, n_z) of the inequality rows
    context: Optional[RowContext] = None

    @property
    def offsets(self) -> np.ndarray:
        """First stacked row of every block, and the total (len(blocks) + 1)."""
        return np.concatenate([[0], np.cumsum([b.size for b in self.blocks])]).astype(int)

    @property
    def windows(self) -> tuple:
        """Per switch: (ante names, post names) on the extended branches."""
        return () if self.context is None else self.context.windows


def _causal_mask(layout: PlanLayout, rows: Sequence[tuple[int, int]]) -> np.ndarray:
    """Structural non-zeros in z of rows given as (mode index, interval): a row at interval k
    of mode i depends on the inputs up to interval k and the time steps of modes 0…i."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 2)
    mode_index, interval = rows[:, 0], rows[:, 1]
    offsets = np.concatenate([[0], np.cumsum(layout.intervals)]) * layout.n_u
    input_stop = offsets[mode_index] + (interval + 1) * layout.n_u
    column = np.arange(layout.n_z)
    dt_mode = column - layout.n_inputs          # the time step columns: mode 0, 1, …
    return ((column[None, :] < input_stop[:, None])
            | ((dt_mode[None, :] >= 0) & (dt_mode[None, :] <= mode_index[:, None])))


def row_context(problem: Problem, formulation: str, scenarios=()) -> RowContext:
    """What the row kinds need of ``problem``: its model, whether rows are tightened, per
    switch the constraints on each side of the event window, and the scenario rows."""
    model = problem.compiled_model()
    tight = formulation != "nominal"
    windows, clearance = (), frozenset()
    vanishing = frozenset((f.switch + 1, f.constraint) for f in vanishing_at_entry(problem)) \
        if tight else frozenset()
    if tight and problem.tube_options.event_timing:
        robust = [(c.mode, c.name) for c in problem.constraints if c.tightened]
        y_ref = model.stack(problem.x0, problem.modes[0].guess_u[0], problem.p_nominal, 0.0)
        windows = window_constraints(model, problem.mode_names, robust, y_ref, vanishing)
    if tight:
        y_ref = model.stack(problem.x0, problem.modes[0].guess_u[0], problem.p_nominal, 0.0)
        clearance = guard_clearance_constraints(problem, model, y_ref)
    return RowContext(problem, model, tight, windows, tuple(scenarios), vanishing, clearance)


def row_structure(problem: Problem, formulation: str, scenarios=()) -> RowStructure:
    """The inequality blocks in the order :meth:`PlanningNLP.evaluate` stacks them."""
    ctx = row_context(problem, formulation, scenarios)
    blocks = tuple(b for kind in ROW_KINDS for b in kind.blocks(ctx))
    layout = plan_layout(problem)
    in_rows = [(b.mode_index, k) for b in blocks for k in b.intervals]
    eq_rows = [(i, layout.intervals[i] - 1) for i in range(layout.n_modes - 1)]
    return RowStructure(blocks, _causal_mask(layout, eq_rows), _causal_mask(layout, in_rows),
                        ctx)


@dataclass(frozen=True)
class NLPData:
    """What one evaluation reads besides z (the Crocoddyl *data* of a fixed NLP *model*).

    ``problem`` gives the initial state x₀, the terminal target, the uncertainty set (Δp_max,
    Δx₀), the radius scale and the input weights R of the cost — it differs from the problem
    the NLP was built for in those alone (:meth:`PlanningNLP.data_for` checks);
    ``sensitivity`` and ``uncertainty`` are the θ directions and the set D of eq. 7 derived
    from it; ``backoff`` the imposed second-order back-off β {(mode index, constraint, row
    kind): β per point}, read-only; ``sqrt_r`` √R per input of every interval (the cost's
    input residual √R u, eq. 21; None: the NLP's own, :func:`sqrt_input_weights`).
    """

    problem: Problem
    sensitivity: SensitivitySpec
    uncertainty: UncertaintySet
    backoff: Mapping = field(default_factory=lambda: MappingProxyType({}))
    sqrt_r: Optional[np.ndarray] = None

    def with_backoff(self, backoff: Optional[dict]) -> "NLPData":
        """The same data with β replaced (a new value; this one is unchanged)."""
        frozen = {k: np.asarray(v, dtype=float) for k, v in (backoff or {}).items()}
        return replace(self, backoff=MappingProxyType(frozen))


@dataclass(frozen=True)
class NLPValues:
    """The NLP functions at one z, and their Jacobians when linearised.

    ``constraints`` holds every path constraint and input tube (value, radius, derivatives);
    ``radii`` the radius of each used in ``tightened`` (frozen ones for ``zero_order``);
    ``timings`` the seconds spent simulating and evaluating constraints and tubes.
    """

    z: np.ndarray
    trajectory: PlannedTrajectory
    cost: float
    residual: np.ndarray
    guards: np.ndarray
    constraints: tuple[PathConstraint, ...]
    radii: tuple[np.ndarray, ...]
    tightened: np.ndarray                  # c − ρ (or c) of every inequality row, stacked
    residual_z: Optional[np.ndarray] = None
    guards_z: Optional[np.ndarray] = None
    tightened_z: Optional[np.ndarray] = None
    timings: dict = field(default_factory=dict)
    exact_rows: Optional[np.ndarray] = None   # screened: which rows' derivatives are exact

    @property
    def linearised(self) -> bool:
        return self.residual_z is not None

    def violation(self) -> float:
        """ℓ1 constraint violation Σ|g| + Σ max(0, −(c − ρ))."""
        return float(np.abs(self.guards).sum() + np.maximum(0.0, -self.tightened).sum())

    def max_violation(self) -> float:
        parts = [np.abs(self.guards), np.maximum(0.0, -self.tightened)]
        return float(max((p.max() for p in parts if p.size), default=0.0))


def sqrt_input_weights(problem: Problem) -> np.ndarray:
    """√R of the cost's input residual √R u (eq. 21): every mode's input weights, once per
    interval, in the layout's order of the inputs."""
    return np.sqrt(np.concatenate([np.tile(m.input_weights, m.intervals)
                                   for m in problem.modes]))


def _same_structure(a: Problem, b: Problem) -> bool:
    """Whether ``a`` and ``b`` have one NLP: they differ at most in x₀, the terminal target,
    the uncertainty set's half-widths, the radius scale, the modes' time-step bounds, input
    weights (values of the cost, not its structure) and initial guesses."""
    def same(x, y):
        if x is y:
            return True
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            return np.shape(x) == np.shape(y) and bool(np.array_equal(x, y))
        if isinstance(x, tuple) and isinstance(y, tuple):
            return len(x) == len(y) and all(same(u, v) for u, v in zip(x, y))
        if hasattr(x, "__dataclass_fields__") and type(x) is type(y):
            return all(same(getattr(x, f), getattr(y, f)) for f in x.__dataclass_fields__)
        return x == y

    def mode_structure(p: Problem):
        return tuple((m.name, m.intervals, m.u_lower, m.u_upper, np.shape(m.input_weights))
                     for m in p.modes)

    fixed = ("model", "constraints", "substeps", "tube", "feedback", "p_nominal",
             "terminal_weights", "input_tubes", "missed_contact_failure")
    return (all(same(getattr(a, f), getattr(b, f)) for f in fixed)
            and same(mode_structure(a), mode_structure(b))
            and a.compiled_model() is b.compiled_model()
            and (a.x0_delta is None) == (b.x0_delta is None)
            and same(replace(a.tube_options, radius_scale=1.0),
                     replace(b.tube_options, radius_scale=1.0)))


class PlanningNLP:
    """The NLP of ``problem`` in ``formulation``; :meth:`evaluate` is pure.

    Nothing of it changes after construction: a solve that changes x₀, the target, the
    uncertainty set or β passes another :class:`NLPData` (:meth:`data_for`).
    """

    def __init__(self, problem: Problem, formulation: str = "robust",
                 backoff: Optional[dict] = None, scenarios=()):
        """``backoff``: {(mode index, constraint, row kind): β per point}, subtracted from
        the tightened rows (the second-order back-off, :mod:`sqp_robust.solver.backoff`);
        ``scenarios``: :class:`~sqp_robust.tubes.scenarios.Scenario` rows, c ≥ b_s at fixed
        θ_s (scenario refinement, :mod:`sqp_robust.solver.refinement`)."""
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {', '.join(FORMULATIONS)}, "
                             f"got {formulation!r}")
        self.problem, self.formulation = problem, formulation
        self.scenarios = tuple(scenarios)
        self.model: CompiledModel = problem.compiled_model()
        self.layout = plan_layout(problem)
        self.structure = row_structure(problem, formulation, self.scenarios)
        self._kinds = [(kind, [b for b in self.structure.blocks if b.kind == kind.name])
                       for kind in ROW_KINDS]
        self._kinds = [(kind, blocks) for kind, blocks in self._kinds if blocks]
        self.selected = tuple((c.mode, c.name) for c in problem.constraints)
        self.sqrt_r = sqrt_input_weights(problem)
        self.sqrt_q = np.sqrt(problem.terminal_weights)
        self.data = self.data_for(problem, backoff)

    def data_for(self, problem: Problem, backoff: Optional[dict] = None) -> NLPData:
        """The :class:`NLPData` of ``problem`` — this NLP's problem with another x₀, terminal
        target, uncertainty set, radius scale, time-step bounds or input weights (anything
        else would need another NLP: ``ValueError``) — and the back-off β."""
        if problem is self.problem:
            sqrt_r = self.sqrt_r
        elif _same_structure(problem, self.problem):
            sqrt_r = sqrt_input_weights(problem)
        else:
            raise ValueError("the problem differs from the NLP's in more than x0, the "
                             "terminal target, the uncertainty set, the time-step bounds "
                             "and the input weights: build a new NLP")
        sensitivity, uncertainty = uncertainty_of(problem, self.model)
        return NLPData(problem, sensitivity, uncertainty, sqrt_r=sqrt_r).with_backoff(backoff)

    @property
    def backoff(self) -> Mapping:
        """β of the constructor's data (read-only; a solve's β is in its own data)."""
        return self.data.backoff

    @property
    def sensitivity(self) -> SensitivitySpec:
        return self.data.sensitivity

    @property
    def uncertainty(self) -> UncertaintySet:
        return self.data.uncertainty

    @property
    def updates_gains(self) -> bool:
        """Whether the feedback gains follow the iterate (time-varying LQR)."""
        return self.problem.feedback is not None and self.problem.feedback.kind == "lqr"

    def feedback_gains(self, z: np.ndarray, data: Optional[NLPData] = None
                       ) -> Optional[list[np.ndarray]]:
        """The tracking-law gains for the plan z (None open loop); see :mod:`feedback`."""
        problem = (data or self.data).problem
        feedback = problem.feedback
        if feedback is None:
            return None
        nominal = simulate_plan(self.model, self.layout, problem.x0, problem.p_nominal, z)
        return feedback_gains(self.model, nominal, feedback, problem.terminal_weights)

    def evaluate(self, z: np.ndarray, gains: Optional[Sequence[np.ndarray]] = None,
                 frozen_radii: Optional[Sequence[np.ndarray]] = None,
                 linearise: bool = False, exact_points: Optional[dict] = None,
                 data: Optional[NLPData] = None) -> NLPValues:
        """Cost, guards and tightened constraints at z (with Jacobians when ``linearise``).

        ``gains`` closes the loop (fixed: not differentiated); ``frozen_radii`` replaces the
        radii in the tightened rows (``zero_order`` between linearisations).
        ``exact_points`` (linearised): the screened kinds' rows get exact derivatives only at
        these points {(mode index, kind): point indices}, interpolated ones elsewhere
        (``NLPValues.exact_rows``; :mod:`sqp_robust.solver.screening`); None: everywhere.
        ``data``: x₀, target, uncertainty set and β (default: :attr:`data`).
        Raises :class:`SimulationError` subclasses when the plan cannot be simulated.
        """
        data = data or self.data
        problem = data.problem
        z = np.asarray(z, dtype=float)
        full = linearise and self.formulation == "robust"
        start = time.perf_counter()
        with np.errstate(all="ignore"):      # non-finite values are reported by simulate
            traj = simulate_plan(self.model, self.layout, problem.x0,
                                 problem.p_nominal, z, sensitivity=data.sensitivity,
                                 tangents=linearise, gains=gains, sensitivity_tangents=full)
            simulated = time.perf_counter()
            derivs = "none" if not linearise else ("full" if full else "value")
            rows = RowPass(self.model, traj, data.uncertainty, derivs,
                           exact=exact_points if linearise else None, z=z, gains=gains)
            found = []
            try:
                for kind, blocks in self._kinds:
                    for c in kind.evaluate(self.structure.context, rows, blocks):
                        rows.found[(c.mode_index, c.name, c.kind)] = c
                        found.append(c)
            except EulerSingularityError as exc:   # a tube's branch off the planned points
                raise SingularStateError(f"the tubes' {kind.name} rows: {exc}") from None
        constraints = tuple(found)
        radii = tuple(c.radius for c in constraints) if frozen_radii is None \
            else tuple(frozen_radii)
        stacked, stacked_z, exact = self._rows(constraints, radii, linearise, full, data)
        if linearise:
            _raise_non_finite(self.model, traj, data.uncertainty, constraints, stacked,
                              stacked_z)
        sqrt_r = self.sqrt_r if data.sqrt_r is None else data.sqrt_r
        residual = np.concatenate([sqrt_r * z[:self.layout.n_inputs],
                                   self.sqrt_q * (traj.final_x - problem.terminal_target)])
        values = dict(z=z, trajectory=traj, cost=float(residual @ residual), residual=residual,
                      guards=np.array([sw.guard for sw in traj.switches]),
                      constraints=constraints, radii=radii, tightened=stacked,
                      exact_rows=exact)
        if linearise:
            n_z = self.layout.n_z
            values.update(residual_z=self._residual_z(traj, sqrt_r),
                          guards_z=np.array([sw.guard_z for sw in traj.switches]
                                            ).reshape(-1, n_z),
                          tightened_z=stacked_z)
        values["timings"] = {"simulation_s": simulated - start,
                             "tubes_s": time.perf_counter() - simulated}
        return NLPValues(**values)

    def with_backoff(self, values: NLPValues, data: NLPData) -> NLPValues:
        """``values`` with the rows re-tightened by the β of ``data`` (β is frozen in z, so
        the derivatives do not change)."""
        stacked, _, _ = self._rows(values.constraints, values.radii, False, False, data)
        return replace(values, tightened=stacked)

    def refine(self, values: NLPValues, rows: np.ndarray, data: Optional[NLPData] = None
               ) -> NLPValues:
        """``values`` with exact derivatives at the stacked inequality ``rows`` too (rows of
        screened kinds whose derivatives were interpolated; :mod:`~.screening`)."""
        data = data or self.data
        rows = np.asarray(rows, dtype=np.int64)
        if values.exact_rows is None or not rows.size:
            return values
        offsets = self.structure.offsets
        block_of = np.searchsorted(offsets, rows, side="right") - 1
        wanted: dict = {}
        for b, r in zip(block_of, rows):
            block = self.structure.blocks[b]
            wanted.setdefault((block.mode_index, block.name, block.kind), set()).add(
                int(r - offsets[b]))
        full = self.formulation == "robust"
        rows_pass = RowPass(self.model, values.trajectory, data.uncertainty,
                            "full" if full else "value")
        for (mode_index, _, kind), points in wanted.items():     # one batch per mode, kind
            key = refine_batch_key(mode_index, kind)
            rows_pass.cache[key] = np.union1d(rows_pass.cache.get(key, []), sorted(points)
                                              ).astype(np.int64)
        ctx = self.structure.context
        refined = []
        for c in values.constraints:
            points = wanted.get((c.mode_index, c.name, c.kind))
            if points:
                c = row_kind(c.kind).refine(ctx, rows_pass, c, np.array(sorted(points)))
            refined.append(c)
        refined = tuple(refined)
        _, stacked_z, exact = self._rows(refined, values.radii, True, full, data)
        return replace(values, constraints=refined, tightened_z=stacked_z, exact_rows=exact)

    def _rows(self, constraints, radii, linearise: bool, full: bool, data: NLPData):
        """Stack the inequality rows of :attr:`structure` (and their z-derivatives, and which
        rows have exact ones: None when all do)."""
        by_key = {(c.mode_index, c.name, c.kind): (c, r) for c, r in zip(constraints, radii)}
        rows, rows_z, exact = [], [], []
        scale = data.problem.tube_options.radius_scale
        screened = False
        for block in self.structure.blocks:
            c, radius = by_key[block.key]
            value = block.sign * (c.value - block.bound)
            s = scale if row_kind(block.kind).scales_radius else 1.0
            beta = data.backoff.get(block.key, 0.0)
            rows.append(value - s * radius - beta if block.tightened else value)
            if linearise:
                value_z = block.sign * c.value_z
                rows_z.append(value_z - s * c.radius_z if (block.tightened and full)
                              else value_z)
                screened |= c.exact is not None
                exact.append(np.ones(block.size, dtype=bool) if c.exact is None else c.exact)
        n_z = self.layout.n_z
        tightened = np.concatenate(rows) if rows else np.zeros(0)
        tightened_z = (np.vstack(rows_z) if rows_z else np.zeros((0, n_z))) if linearise \
            else None
        return tightened, tightened_z, (np.concatenate(exact) if screened else None)

    def _residual_z(self, traj: PlannedTrajectory, sqrt_r: np.ndarray) -> np.ndarray:
        n_in, n_z = self.layout.n_inputs, self.layout.n_z
        top = np.zeros((n_in, n_z))
        top[np.arange(n_in), np.arange(n_in)] = sqrt_r
        return np.vstack([top, self.sqrt_q[:, None] * traj.final_x_z])


def _raise_non_finite(model, traj, uncertainty, constraints, stacked, stacked_z) -> None:
    """A linearisation whose rows or Jacobian are not finite cannot make a QP: raise
    :class:`NonFiniteRowError` naming the row and why (never a bare ``non_finite_data``)."""
    if np.all(np.isfinite(stacked)) and (stacked_z is None or np.all(np.isfinite(stacked_z))):
        return
    line = describe_non_finite(model, traj, uncertainty, constraints)
    raise NonFiniteRowError(line or "the stacked inequality rows are not finite")


def evaluate_plan(problem, formulation: str, z) -> SolveResult:
    """The plan z of ``problem`` evaluated (not solved) as a result, status ``evaluated``:
    its NLP values, trajectory and tubes, e.g. to replay a plan that another solver found."""
    nlp = PlanningNLP(load_problem(problem), formulation)
    gains = nlp.feedback_gains(np.asarray(z, dtype=float))
    values = nlp.evaluate(z, gains)
    return SolveResult("evaluated", "the plan evaluated, not solved", nlp.problem, formulation,
                       values.z, values.cost, 0, 0.0, values.max_violation(), values.trajectory,
                       values.constraints, (), gains)
