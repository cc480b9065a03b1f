"""What one SQP iteration records and works with (:mod:`sqp_robust.solver.iteration`).

:class:`IterationRecord` (one per iteration: ``SolveResult.history`` and callbacks),
:class:`Scaling` (the fixed scalings of one run), :class:`Direction` (the QP step at one
iterate) and :class:`Iterate` (what changes from one iteration to the next); the progress
callbacks that take the records are in :mod:`~sqp_robust.solver.progress`.

Callbacks: one protocol, one list.  ``solve(..., callbacks=[f, g])`` calls every callable of
the list with every record of the solve, in order: an :class:`IterationRecord` per SQP
iteration and a :class:`StageRecord` when a stage begins (:class:`Callbacks`).  The 0.2 form
``callback=f`` — f called with the iteration records, and with a stage through its
``f.stage`` method if it had one — still works, with a :class:`DeprecationWarning`, until 0.4.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import warnings
from typing import TYPE_CHECKING, Callable, Optional, Sequence, Union

import numpy as np

from sqp_robust.solver.nlp import NLPData, NLPValues
from sqp_robust.solver.qp import ElasticQP, QPSolution

if TYPE_CHECKING:
    from sqp_robust.solver.backoff import BackoffSchedule
    from sqp_robust.solver.curvature import Curvature
    from sqp_robust.solver.filter import Filter

COST_RESCALE = 10.0        # the cost scale follows the cost when it has fallen by this factor


@dataclass(frozen=True)
class StageRecord:
    """A stage of a solve begins: its name (``continuation: nominal plan``, ``second-order
    back-off``, …) and why it started.  Given to a callback that has a ``stage`` method (the
    progress printers of :mod:`~sqp_robust.solver.progress`); iteration numbers restart at
    every run of the SQP, and the header says which run the lines that follow belong to."""

    name: str
    reason: str
    restarts: bool = True          # the iteration count restarts with it (a new SQP run)

    def to_json(self) -> dict:
        return asdict(self)


def announce(callback, name: str, reason: str, restarts: bool = True) -> None:
    """Tell the solve's :class:`Callbacks` that a stage begins (a :class:`StageRecord`)."""
    if callback is not None:
        as_callbacks(callback)(StageRecord(name, reason, restarts))


class Callbacks:
    """The callback list of a solve: ``callbacks(record)`` calls each callable of it with
    ``record`` — an :class:`IterationRecord` or a :class:`StageRecord` — in order."""

    def __init__(self, callables: Sequence[Callable] = ()):
        self.callables = tuple(callables)
        for f in self.callables:
            if not callable(f):
                raise TypeError(f"callbacks: {f!r} is not callable")

    def __call__(self, record: Union["IterationRecord", StageRecord]) -> None:
        for f in self.callables:
            f(record)

    def __bool__(self) -> bool:
        return bool(self.callables)


class _OldCallback:
    """A 0.2 ``callback=``: iteration records to the callable, a stage to its ``stage``
    method if it has one."""

    def __init__(self, callback):
        self.callback = callback

    def __call__(self, record) -> None:
        if isinstance(record, StageRecord):
            listener = getattr(self.callback, "stage", None)
            if listener is not None:
                listener(record)
        else:
            self.callback(record)


def as_callbacks(callback=None, callbacks: Sequence[Callable] = (),
                 stacklevel: int = 3) -> Optional[Callbacks]:
    """The one :class:`Callbacks` of a solve from ``callbacks`` (the list) and the deprecated
    ``callback`` (a callable of 0.2, or a :class:`Callbacks` passed on inside the solver);
    None when there is none.  Idempotent."""
    if isinstance(callback, Callbacks) and not callbacks:
        return callback or None
    out = list(callbacks)
    if isinstance(callback, Callbacks):
        out = list(callback.callables) + out
    elif callback is not None:
        warnings.warn("callback= is deprecated since sqp-robust 0.3; pass callbacks=[...] "
                      "(each is called with every IterationRecord and StageRecord)",
                      DeprecationWarning, stacklevel=stacklevel)
        out.insert(0, _OldCallback(callback))
    return Callbacks(out) if out else None


@dataclass(frozen=True)
class IterationRecord:
    """One SQP iteration, as kept in ``SolveResult.history`` and passed to callbacks."""

    iteration: int
    cost: float
    violation: float
    step: float
    alpha: float
    second_order_correction: bool
    merit: float
    penalty: float
    qp_status: str
    qp_iterations: int
    qp_time_s: float
    simulation_time_s: float
    tubes_time_s: float
    gains_time_s: float
    line_search_time_s: float
    # where the rest of the iteration's time went (issue 33, lever 5): the direction's wall
    # time (every QP solve of it — penalty retries, the re-solves after rows were made exact
    # — with their set-up, and those rows' re-evaluation; qp_time_s is its last solve's time
    # as the backend reports it), the second-order back-off's replays, and the rest of the
    # move to the next iterate (the secant update, a direction computed before a new β made
    # it obsolete); the status of every QP solve of the iteration, line search and recovery
    # included (``backend:status``)
    direction_time_s: float = 0.0
    backoff_time_s: float = 0.0
    other_time_s: float = 0.0
    qp_solves: tuple = ()
    # the solve's seconds outside its runs' iterations, on the last record of the run they
    # follow: the tube check of the plan the run ended at (its replays) and the set-up of
    # the re-solve it starts (solver/tube_check.py), a continuation stage's set-up and its
    # grazing check (solver/globalisation.py)
    check_time_s: float = 0.0

    @property
    def accounted_s(self) -> float:
        """The iteration's seconds: the linearisation of its iterate (simulation, tubes,
        gains), its direction, line search (with its recovery), back-off, the rest, and
        the solve's checks and set-up that followed it (:attr:`check_time_s`)."""
        return (self.simulation_time_s + self.tubes_time_s + self.gains_time_s
                + self.direction_time_s + self.line_search_time_s + self.backoff_time_s
                + self.other_time_s + self.check_time_s)

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Scaling:
    """Fixed scalings of one solve (they keep the merit function consistent).

    Variables by their bound width (by their magnitude where a bound is absent or absurdly
    wide: 1e300 = a user's "unbounded" would overflow the scaled Hessian), every constraint
    row by its Jacobian norm at the starting point.  The cost scale J_s = max(1, J) follows
    the iterate's cost by decades (:meth:`with_cost`, once per iteration; the merit function
    of one line search uses one J_s): fixed from a poor initial guess (J(z₀) ≫ J*), it made
    the scaled QP objective near the optimum smaller than the QP tolerance, so that the QP
    step predicted no decrease and the line search could never succeed.
    """

    variables: np.ndarray
    cost: float
    eq_rows: np.ndarray
    in_rows: np.ndarray

    @staticmethod
    def at(first: NLPValues, lower: np.ndarray, upper: np.ndarray) -> "Scaling":
        z = first.z
        width = upper - lower
        wide = ~np.isfinite(width) | (width > 1e6 * np.maximum(1.0, np.abs(z)))
        variables = np.where(wide, np.maximum(1.0, np.abs(z)), width)
        variables = np.where(variables > 0, variables, 1.0)

        def rows(jac):
            return 1.0 / np.maximum(1.0, np.abs(jac * variables).max(axis=1, initial=0))

        return Scaling(variables, max(1.0, first.cost), rows(first.guards_z),
                       rows(first.tightened_z))

    def with_cost(self, values: NLPValues) -> "Scaling":
        """The scaling at the iterate ``values``: the cost scale follows the cost once it has
        fallen by more than :data:`COST_RESCALE` (in decades, so that a solve from a
        reasonable guess keeps one scale and its quadratic local convergence)."""
        if values.cost * COST_RESCALE >= self.cost:
            return self
        return replace(self, cost=max(1.0, values.cost))

    def violation(self, values: NLPValues) -> float:
        return float(np.abs(self.eq_rows * values.guards).sum()
                     + np.maximum(0.0, -self.in_rows * values.tightened).sum())


@dataclass(frozen=True)
class Direction:
    """The QP step at one iterate: scaled step d, its model and the penalty it needs."""

    d: np.ndarray
    step: np.ndarray                 # d in z units
    qp: QPSolution
    penalty: float
    slack: float
    predicted: float                 # predicted merit decrease at α = 1
    hessian: np.ndarray
    gradient: np.ndarray
    A_eq: np.ndarray
    A_in: np.ndarray
    d_lower: np.ndarray
    d_upper: np.ndarray
    restoration: bool = False        # a feasibility-restoration step (cost ignored)
    values: Optional[NLPValues] = None   # what the QP linearised (rows made exact included)
    inconsistent: bool = False       # 10× the penalty no longer reduced the QP's slacks

    @property
    def norm(self) -> float:
        return float(np.abs(self.d).max()) if self.d.size else 0.0


@dataclass
class Iterate:
    """One SQP run's own state, threaded through it (internal to the run; nothing of it lives
    on the solver, so that runs through one solver object do not see each other).

    What changes from one iteration to the next — the linearised iterate ``values``, the
    penalty, the feedback gains (frozen near convergence), the zero-order radii — and what
    the run accumulates: its ``data`` (x₀, target, uncertainty set and the imposed β:
    :class:`~sqp_robust.solver.nlp.NLPData`), its QP workspace (tolerance and warm start),
    the secant pair of :mod:`~.curvature`, the β schedule of :mod:`~.backoff` and the points
    the screening makes exact (:mod:`~.screening`).  Made by ``SQPIteration.begin``.
    """

    values: NLPValues
    penalty: float
    gains: Optional[list]
    frozen_radii: Optional[tuple]
    freeze_gains: bool = False
    data: Optional[NLPData] = None
    qp: Optional[ElasticQP] = None
    curvature: Optional["Curvature"] = None
    schedule: Optional["BackoffSchedule"] = None
    sticky: dict = field(default_factory=dict)
    lower: Optional[np.ndarray] = None       # the run's bounds on z (its problem's)
    upper: Optional[np.ndarray] = None
    stop_on_stagnation: bool = False         # the run has a fallback (termination.stagnated)
    warm_start: bool = False                 # its plan only starts the next stage
    filter: Optional["Filter"] = None        # the filter line search's (solver/filter.py)
    unrecorded: dict = field(default_factory=dict)   # seconds the next record takes
    reported: Optional[NLPValues] = None     # the iterate the last record reports
    timed: float = 0.0                       # seconds of the iteration's timed parts so far
    radius: Optional[float] = None           # the trust region's (solver/trust_region.py)
    unreported: Optional[NLPValues] = None   # a linearised trial accepted, not yet moved to


def carry(state: Iterate, part: str, seconds: float) -> None:
    """Seconds of ``part`` that the next iteration record takes (:attr:`Iterate.unrecorded`)."""
    state.unrecorded[part] = state.unrecorded.get(part, 0.0) + seconds


def linearisation_s(values: NLPValues) -> float:
    """The seconds of one linearisation (simulation, tubes, gains)."""
    t = values.timings
    return t.get("simulation_s", 0.0) + t.get("tubes_s", 0.0) + t.get("gains_s", 0.0)


def with_check_seconds(history: tuple, seconds: float) -> tuple:
    """``history`` with ``seconds`` of the solve outside its iterations (a tube check, a
    stage's set-up) added to its last record's :attr:`~IterationRecord.check_time_s`."""
    if not history or seconds <= 0.0:
        return tuple(history)
    last = history[-1]
    return tuple(history[:-1]) + (replace(last, check_time_s=last.check_time_s + seconds),)


def settle_accounts(history: list, state: Iterate) -> None:
    """After the loop: what no record took — seconds carried over, and the linearisation of
    an iterate no record reports (a run that ended at the iteration limit or at a failed
    QP after moving, or right after a search that accepted a linearised trial) — goes to the
    last record's other seconds, so that the records account for every second of the run's
    iterations."""
    if not history:
        return
    spent = sum(state.unrecorded.values())
    state.unrecorded.clear()
    if state.values is not None and state.values is not state.reported:
        spent += linearisation_s(state.values)
    if state.unreported is not None:      # accepted by the last search, the run then ended
        spent += linearisation_s(state.unreported)
    history[-1] = replace(history[-1], other_time_s=history[-1].other_time_s + spent)
