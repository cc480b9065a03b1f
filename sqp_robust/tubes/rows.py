"""Kinds of inequality rows: the interface every kind implements (issue 22, item 4).

A *row kind* is one way the plan imposes a tube-tightened constraint c − ρ_c (− β) ≥ 0: at the
plan's RK4 sub-step points (eqs. 6–7, 24–25), at check points inside the sub-steps, on the
extended branches of an event window (eqs. 15, 18–20), or on an input bound under feedback.
Each kind is one subclass of :class:`RowKind` in its own module, registered in
:mod:`sqp_robust.tubes.kinds`; it says

* where its rows are — :meth:`RowKind.blocks`: one :class:`RowBlock` per (mode, constraint),
  with the interval whose input and time step each row's point depends on last (the causal
  sparsity of the QP rows);
* how to evaluate them — :meth:`RowKind.evaluate`: value c, radius ρ and, when asked, their
  z-derivatives, as :class:`~sqp_robust.tubes.path.PathConstraint` per block key;
* which second-order back-off β its points take from the stencil's fine grid —
  :meth:`RowKind.backoff` (:mod:`sqp_robust.solver.backoff`);
* where the result writes it — :attr:`RowKind.result_key`.

The NLP stacks the blocks of every kind in registry order; a kind that is *screened*
(:attr:`RowKind.screened`) evaluates value and radius everywhere but exact derivatives only at
the points asked for, and interpolates the rest from the plan points' rows
(:mod:`sqp_robust.solver.screening`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem
from sqp_robust.problem.uncertainty import UncertaintySet
from sqp_robust.simulation.trajectory import PlannedTrajectory
from sqp_robust.tubes.path import PathConstraint


@dataclass(frozen=True)
class RowBlock:
    """The rows of one constraint (or one side of an input tube) of one kind in one mode.

    ``intervals`` holds, per row, the interval of mode ``mode_index`` whose input (and time
    step) the row's point depends on last; ``sign``/``bound`` map an input tube value u to
    ±(u − bound); ``tightened``: c − ρ (True) or c alone (False).
    """

    mode_index: int
    name: str
    kind: str
    intervals: tuple[int, ...]
    tightened: bool
    sign: float = 1.0
    bound: float = 0.0

    @property
    def key(self) -> tuple[int, str, str]:
        return (self.mode_index, self.name, self.kind)

    @property
    def size(self) -> int:
        return len(self.intervals)


@dataclass(frozen=True)
class RowContext:
    """What the row blocks of a problem depend on, computed once per NLP."""

    problem: Problem
    model: CompiledModel
    tightened: bool                       # robust formulations: rows carry their tube
    windows: tuple = ()                   # per switch: (ante names, post names)
    scenarios: tuple = ()                 # scenario rows (tubes/scenarios.py)
    # (mode index, name) of the robust constraints that vanish at their mode's start by
    # construction (solver.sanity.vanishing_at_entry): no tube at the switch instant
    vanishing: frozenset = frozenset()
    # (mode index, name) of the robust constraints equal to the guard that ends their mode:
    # tightened at the guard's valleys alone (tubes/guard_clearance.py)
    clearance: frozenset = frozenset()

    @property
    def robust_names(self) -> dict:
        """Mode name → its robust constraints, in problem order."""
        out: dict = {m.name: [] for m in self.problem.modes}
        for c in self.problem.constraints:
            if c.tightened:
                out[c.mode].append(c.name)
        return out


@dataclass
class RowPass:
    """One evaluation of every kind's rows at one plan (shared by the kinds).

    ``derivatives`` is ``none``, ``value`` (∂c/∂z) or ``full`` (∂c/∂z and ∂ρ/∂z); ``found``
    holds the constraints evaluated so far by key (a screened kind interpolates from the plan
    points'); ``exact`` (screened kinds, when linearised): {(mode index, kind): point
    indices} that must get exact derivatives — None evaluates every point exactly;
    ``cache`` is scratch shared by kinds that use one computation (both window sides);
    ``z`` and ``gains`` are the plan's, for kinds that simulate it again (scenario rows).
    """

    model: CompiledModel
    traj: PlannedTrajectory
    uncertainty: UncertaintySet
    derivatives: str
    found: dict = field(default_factory=dict)
    exact: Optional[dict] = None
    cache: dict = field(default_factory=dict)
    z: Optional[np.ndarray] = None        # the plan (kinds that simulate at other θ)
    gains: Optional[Sequence] = None      # its feedback gains


class RowKind:
    """One kind of inequality row (module docstring).  Subclasses set :attr:`name` — the
    ``kind`` of its blocks, of its constraints and of the result entries."""

    name: str = ""
    result_key: str = "constraints"       # "constraints", "check_points" or "input_tubes"
    screened: bool = False
    scales_radius: bool = True            # ``tube.radius_scale`` applies to its radius

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        """Its blocks for the problem of ``ctx`` (none when the kind does not apply)."""
        raise NotImplementedError

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks: Sequence[RowBlock]
                 ) -> list[PathConstraint]:
        """Value, radius (and derivatives as ``rows.derivatives`` asks) of its blocks'
        constraints at the plan ``rows.traj`` — one PathConstraint per distinct (mode index,
        name) of ``blocks``."""
        raise NotImplementedError

    def backoff(self, block: RowBlock, grid_beta: np.ndarray, substeps: int, fine: int,
                ctx: RowContext) -> Optional[np.ndarray]:
        """β at the block's points from β on the stencil's fine grid of its mode
        (``grid_beta`` (N, S·fine + 1) for its constraint), or None: no back-off."""
        return None

    def refine(self, ctx: RowContext, rows: RowPass, constraint: PathConstraint,
               points: np.ndarray) -> PathConstraint:
        """The constraint with exact derivatives at ``points`` too (screened kinds)."""
        raise NotImplementedError(f"row kind {self.name} is not screened")


def causal_intervals(n_intervals: int, per_interval: int) -> tuple[int, ...]:
    """Interval of each row of a block with ``per_interval`` points in each interval."""
    return tuple(int(k) for k in np.repeat(np.arange(n_intervals), per_interval))
