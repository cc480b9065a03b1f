"""Exact derivatives only for the rows that can bind (issue 27, lever 1).

Most check-point rows of the contact-robust tube are far from active, and their exact
z-derivatives (second-order tangents of a partial RK4 step at every point) were most of a
linearisation's cost.  The screened row kinds (:attr:`~sqp_robust.tubes.rows.RowKind.
screened`) therefore evaluate value and radius at every point — so the merit function, the
line search and the convergence test see every row exactly — but exact derivatives only at
the points asked for, and interpolate the others' from the plan points' rows.  Which points
get exact derivatives, at every linearisation:

* the points of rows that the last QP found active (a positive multiplier), so that the
  secant pairs of :mod:`~.curvature` see exact Jacobians of every row that carries a
  multiplier, and the next QP starts from exact active rows;
* after each QP, the points of rows with interpolated derivatives that the QP found active
  (multiplier > 0 or linearised value ≤ 0): they are made exact and the QP is solved again
  (:meth:`Screening.refine_active`, until none is left: each round makes at least one row
  exact, and :data:`Screening.MAX_REFINEMENTS` only guards against a loop).

(Making violated rows exact up front as well cost the quadruped 0.5–0.8 s more per solve
for the same iterations: far from the plan most violated rows are not active in the QP.)
So every row the step depends on has its exact derivative, and at a converged plan every
active row is exact: the plan is the one of the unscreened NLP (to the solver's tolerance);
only the work differs.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from sqp_robust.solver.nlp import NLPData, NLPValues, PlanningNLP

ACTIVE_TOLERANCE = 1e-9    # a scaled linearised row at most this is active in the QP


class Screening:
    """Which rows of the screened kinds get exact derivatives (module docstring).

    Fixed per NLP (which rows are screened, their blocks and points); what a run remembers —
    the points of the rows active in its last QP, made exact at its next linearisation — is
    the run's own ``sticky`` {(mode index, kind): points}, passed in and returned.
    """

    MAX_REFINEMENTS = 50

    def __init__(self, nlp: PlanningNLP):
        self.nlp = nlp
        structure = nlp.structure
        offsets = structure.offsets
        self._screened = np.zeros(offsets[-1], dtype=bool)
        self._point = np.zeros(offsets[-1], dtype=np.int64)
        self._key = [None] * len(structure.blocks)
        self._block = np.zeros(offsets[-1], dtype=np.int64)
        from sqp_robust.tubes.kinds import row_kind

        for b, block in enumerate(structure.blocks):
            rows = slice(offsets[b], offsets[b + 1])
            self._block[rows] = b
            self._point[rows] = np.arange(block.size)
            self._key[b] = (block.mode_index, block.kind)
            self._screened[rows] = row_kind(block.kind).screened
        self.active = bool(self._screened.any())

    def _points(self, rows: np.ndarray) -> dict:
        """{(mode index, kind): point indices} of the stacked ``rows``."""
        out: dict = {}
        for r in rows:
            out.setdefault(self._key[self._block[r]], set()).add(int(self._point[r]))
        return out

    def evaluate(self, z: np.ndarray, gains, data: Optional[NLPData] = None,
                 sticky: Optional[dict] = None) -> NLPValues:
        """The NLP linearised at z, exact derivatives where they are needed (the points of
        ``sticky`` among the screened rows')."""
        if not self.active:
            return self.nlp.evaluate(z, gains, linearise=True, data=data)
        return self.nlp.evaluate(z, gains, linearise=True, data=data,
                                 exact_points={k: sorted(v) for k, v in (sticky or {}).items()})

    def refine_active(self, values: NLPValues, step, scaling, data: Optional[NLPData] = None
                      ) -> Optional[NLPValues]:
        """``values`` with exact derivatives at the interpolated rows the QP step found
        active, or None when there are none."""
        if not self.active or values.exact_rows is None or not step.qp.ok:
            return None
        approx = np.nonzero(~values.exact_rows)[0]
        if not approx.size:
            return None
        linearised = (scaling.in_rows[approx] * values.tightened[approx]
                      + step.A_in[approx] @ step.d)
        active = approx[(step.qp.dual_in[approx] > 0) | (linearised <= ACTIVE_TOLERANCE)]
        if not active.size:
            return None
        return self.nlp.refine(values, active, data)

    def remember(self, step, sticky: dict) -> dict:
        """The points to make exact at the next linearisation: those of the screened rows
        active in this QP (``sticky`` unchanged after a failed or restoration step)."""
        if not self.active or not step.qp.ok or step.restoration:
            return sticky
        return self._points(np.nonzero(self._screened & (step.qp.dual_in > 0))[0])
