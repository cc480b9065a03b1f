"""One iteration's elastic QP solved at several penalties and after refined rows: the solves
share what they can (issue 33, item 5) — DAQP's working set, and a solution that is still
optimal for the next QP (:func:`still_optimal`).  Everything here lives in one
:meth:`~sqp_robust.solver.iteration.SQPIteration.direction` call."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sqp_robust.solver.qp import ElasticQP, QPSolution, penalty_steered_solve

__all__ = ["ElasticQP", "QPSolution", "hinted", "penalty_steered_solve", "still_optimal"]


def still_optimal(earlier: tuple, penalty: float, data: tuple) -> "QPSolution | None":
    """An earlier solution of the same iteration's QP that is this QP's (``data`` = (H, g,
    c_eq, A_eq, c_in, A_in, lb, ub)) exactly: the same penalty and data but for path rows
    whose Jacobian changed (the screening's refined rows), each strictly satisfied there with
    zero slack and zero multiplier — so (d, s, λ) satisfies this QP's KKT conditions too
    (stationarity does not involve those rows; d is unique: strictly convex in d).  None
    when no earlier solution is."""
    H, g, c_eq, A_eq, c_in, A_in, lb, ub = data
    for nu, old, sol in earlier:
        if nu != penalty or not sol.exact or old[5].shape != A_in.shape or not all(
                np.array_equal(a, b) for i, (a, b) in enumerate(zip(old, data)) if i != 5):
            continue
        changed = np.any(old[5] != A_in, axis=1)
        d = sol.step
        if np.all((c_in[changed] + A_in[changed] @ d > 0.0) & (sol.dual_in[changed] == 0.0)
                  & (sol.slack_in[changed] == 0.0)):
            return sol
    return None


def hinted(qp: "ElasticQP", hint, H, g, c_eq, A_eq, c_in, A_in, lb, ub):
    """``solve(ν)`` of one iteration's elastic QP for :func:`penalty_steered_solve`: each
    solve starts DAQP's working set from the last one's (``hint`` first: the set of an earlier
    QP of the same iteration, or that QP's solution) — the re-solves at 10× the penalty and
    after refined rows (:meth:`ElasticQP.solve`'s ``working_hint``; the steps are the same).
    A hint that is a :class:`QPSolution` also brings its iteration's earlier solves: one
    that is still optimal (:func:`still_optimal`; slope_lander's iteration 2: refined rows
    that stay inactive) is returned instead of solving again, recorded as the exact DAQP
    solve it is.  Local to the call: nothing is kept from one iteration to the next."""
    earlier = hint.earlier if isinstance(hint, QPSolution) else ()
    last = [hint.working_set if isinstance(hint, QPSolution) else hint]
    data = (H, g, c_eq, A_eq, c_in, A_in, lb, ub)

    def solve_at(penalty: float) -> QPSolution:
        nonlocal earlier
        sol = still_optimal(earlier, penalty, data)
        if sol is not None:
            qp.solves.append("daqp:solved")
        else:
            sol = qp.solve(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty, last[0])
        last[0] = last[0] if sol.working_set is None else sol.working_set
        earlier = earlier + ((penalty, data, sol),)
        return replace(sol, earlier=earlier)

    return solve_at
