"""The SQP subproblem: one elastic (Sℓ1) convex QP over the scaled step, set up once.

    minimise    ½ dᵀ H d + gᵀ d + ν (Σ s_eq + Σ s_in)
    subject to  −s_eq ≤ c_eq + A_eq d ≤ s_eq           (guards, linearised)
                c_in + A_in d + s_in ≥ 0               (ρ-tightened path constraints)
                lb ≤ d ≤ ub,  s ≥ 0

The slacks make every linearisation feasible; when the linearisation is consistent and ν
exceeds the multipliers they are zero and the step is that of the plain QP.

Backends (``solver.qp_solver``):

* ``daqp`` — the dense dual active-set solver DAQP solves the *plain* QP (no slacks) exactly;
  when it is feasible and every multiplier is ≤ ν, (d, s = 0) satisfies the KKT conditions of
  the elastic QP, so it is the elastic step.  Otherwise (an inconsistent linearisation, or ν
  below a multiplier) DAQP solves the elastic QP with slacks on a working set of rows (the
  rows violated at the iterate — and at a re-solve in the same iteration the set the last
  solve ended with, :func:`~sqp_robust.solver.qp_steps.hinted` —, then those whose
  multiplier exceeds ν; exact, issue 35:
  0.02 s where OSQP took 21 s on the 3-D touchdown's 1068 rows); only where that set grows
  too large is the elastic QP solved by OSQP as below, and where ADMM stops
  inexact (``inaccurate``) by DAQP itself, over d and the slacks (exact; issue 33, lever 5),
  when that QP is small (:data:`DENSE_ELASTIC_MAX_VARIABLES`).
  On the built-in problems
  (32–123 variables, 150–600 rows) a plain DAQP solve takes 0.1–3 ms against 3–700 ms of ADMM
  (docs/performance.md, "The QP").
* ``osqp`` — the elastic QP by OSQP, set up once with the structural sparsity of the problem,
  then updated in place (same pattern, values only) and warm-started.
* ``auto`` (the default) — ``daqp`` when the step has at most :data:`DENSE_QP_MAX_VARIABLES`
  variables, ``osqp`` (sparse) above.
* any other installed ``qpsolvers`` backend — the elastic QP through ``qpsolvers``.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sparse

DENSE_QP_MAX_VARIABLES = 400    # "auto": dense active set (DAQP) up to here, sparse ADMM above
DAQP_INFINITY = 1e30            # DAQP's "no bound"
# the elastic QP by DAQP where ADMM stopped inexact, up to this many variables (d and the
# slacks): dense and singular in the slacks, it took 16–20 s at 1078 (two_mass_hopper's
# contact-robust QPs, where OSQP's polished step took 0.1–0.8 s and agreed to 1e-14)
DENSE_ELASTIC_MAX_VARIABLES = 300
MULTIPLIER_SLACK = 1e-9         # relative: a plain-QP multiplier ≤ ν(1 + this) keeps s = 0
WORKING_SET_ROUNDS = 8          # the working-set elastic QP: rows joining, at most this often
WORKING_SET_MAX_VARIABLES = 600  # … and its size (d, every guard's and the set's slacks)
# … started from the rows an inexact ADMM iterate violates (only where OSQP stopped
# "inaccurate"): an exact step at up to this size (690: 2.4 s of DAQP, wheel_box_corner)
ADMM_WORKING_SET_MAX_VARIABLES = 1200
# DAQP's proximal loop (the elastic QP's Hessian is singular in the slacks) stops when an outer
# iterate moves by less than this: 1e-8 gives the 1e-12 steps to ~1e-10 in 0.14 s where 1e-12
# took 1–6 s and could end in DAQP's iteration limit (docs/notes/2026-12-25-elastic-qp.md)
ELASTIC_PROXIMAL_TOLERANCE = 1e-8
STALLED_SLACK = 0.999  # the penalty is raised while each re-solve cuts the slacks by > 0.1 %


@dataclass(frozen=True)
class QPSolution:
    step: np.ndarray            # d
    slack_eq: np.ndarray
    slack_in: np.ndarray
    dual_eq: np.ndarray         # multipliers of the linearised guards
    dual_in: np.ndarray         # multipliers of the linearised path constraints (≥ 0)
    status: str                 # "solved", "inaccurate", or the backend's failure status
    iterations: int
    time_s: float
    exact: bool = False         # an active-set solution (DAQP): no tolerance to tighten
    # the working-set elastic step's final set of slack rows (a mask of the path rows), the
    # start of the next solve of the same iteration's QP (:meth:`ElasticQP.solve`'s
    # ``working_hint``; a plain DAQP step passes its hint on); None from every other path
    working_set: "np.ndarray | None" = None
    # the (penalty, QP data, solution) of every solve of the same iteration's QP before and
    # with this one (solver/qp_steps.py ``hinted``): a later QP that differs only in rows
    # inactive there reuses that solution (``still_optimal``); () from every other path
    earlier: tuple = ()

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "inaccurate")


def penalty_steered_solve(solve, penalty: float, viol0: float, retries: int, cap: float):
    """(solution, its slack sum, penalty, inconsistent) of the elastic QP ``solve(ν)``, ν
    raised 10× while its slacks stay non-zero — at most ``retries`` solves, ν up to ``cap``.

    A re-solve whose slack sum is not below :data:`STALLED_SLACK` × the previous one's ends
    the loop with the previous (smaller-penalty) solution: the linearisation is inconsistent
    within the step box, and a larger ν would only worsen the QP's conditioning without
    reducing the linearised violation (the test of Byrd, Nocedal & Waltz's steering rule,
    "Steering exact penalty methods for nonlinear programming", 2008); ``inconsistent`` says
    so, the evidence of local infeasibility that reaching ``cap`` gave before."""
    previous = None
    for _ in range(retries):
        sol = solve(penalty)
        slack = float(sol.slack_eq.sum() + sol.slack_in.sum())
        if previous is not None and sol.ok and slack >= STALLED_SLACK * previous[1]:
            return previous[0], previous[1], penalty / 10.0, True
        if not sol.ok or slack <= 1e-8 * (1 + viol0) or penalty >= cap:
            break
        previous = (sol, slack)
        penalty *= 10.0
    return sol, slack, penalty, False


class ElasticQP:
    """Elastic QP with a fixed sparsity pattern.

    ``eq_mask`` (n_eq, n) and ``in_mask`` (n_in, n) are the structural non-zeros of the
    constraint Jacobians; values outside them must be zero.
    """

    def __init__(self, n: int, eq_mask: np.ndarray, in_mask: np.ndarray, solver: str = "auto",
                 eps: float = 1e-3, max_iter: int = 20000, eps_fallback: float = 1e-5):
        self.n, self.n_eq, self.n_in = n, eq_mask.shape[0], in_mask.shape[0]
        if solver == "auto":
            solver = "daqp" if n <= DENSE_QP_MAX_VARIABLES and _daqp_available() else "osqp"
        self.solver = solver
        self.eps, self.max_iter, self.eps_fallback = eps, max_iter, eps_fallback
        self._eps0 = (eps, eps_fallback)
        self.elastic_solves = 0     # daqp: how many steps needed the elastic QP (OSQP)
        self.solves: list = []      # "backend:status" of every solve (IterationRecord)
        self.n_var = n + self.n_eq + self.n_in
        self._eq_mask, self._in_mask = eq_mask, in_mask
        self._A = None              # the elastic QP's sparse structure, built on first use
        self._osqp = None

    def _elastic_structure(self) -> None:
        """The sparse constraint matrix and Hessian pattern of the elastic QP, with the
        position in their data arrays of every structural Jacobian entry."""
        n, n_eq, n_in = self.n, self.n_eq, self.n_in
        # rows: [eq upper | eq lower | in | bounds on d | bounds on s]
        eye_eq, eye_in = sparse.identity(n_eq, format="csr"), sparse.identity(n_in, format="csr")
        pattern_eq = sparse.csr_matrix(self._eq_mask.astype(float))
        pattern_in = sparse.csr_matrix(self._in_mask.astype(float))
        blocks = [
            [pattern_eq, -eye_eq, None],
            [pattern_eq, eye_eq, None],
            [pattern_in, None, eye_in],
            [sparse.identity(n), None, None],
            [None, sparse.identity(n_eq), None],
            [None, None, sparse.identity(n_in)],
        ]
        self._A = sparse.bmat(blocks, format="csc")
        self._A.sort_indices()
        self._eq_rows, self._eq_cols = np.nonzero(self._eq_mask)
        self._in_rows, self._in_cols = np.nonzero(self._in_mask)
        self._slot_eq_hi = self._slots(self._eq_rows, self._eq_cols)
        self._slot_eq_lo = self._slots(self._eq_rows + n_eq, self._eq_cols)
        self._slot_in = self._slots(self._in_rows + 2 * n_eq, self._in_cols)
        P = sparse.triu(sparse.bmat([[np.ones((n, n)), None], [None, sparse.csr_matrix(
            (n_eq + n_in, n_eq + n_in))]]), format="csc")
        P.sort_indices()
        self._P = P
        self._rows_P, self._cols_P = self._triu_indices(P)

    def reset(self) -> None:
        """Back to the options' tolerances with no ADMM state, keeping the sparse structure:
        a new run solves its QPs as a fresh solver would (osqp's setup, not the workspace)."""
        self.eps, self.eps_fallback = self._eps0
        self._osqp = None
        self.elastic_solves = 0
        self.solves = []

    def fresh(self) -> "ElasticQP":
        """A QP of the same structure with the options' tolerances and no ADMM workspace —
        one SQP run's own (its tolerance and warm start are nobody else's); the sparse
        structure, once built, is shared (it never changes)."""
        if self._A is None and self.solver != "daqp":
            self._elastic_structure()
        qp = copy.copy(self)
        qp.reset()
        return qp

    @property
    def exact(self) -> bool:
        """Whether the backend's steps are exact (an active-set solve): no tolerance to tighten."""
        return self.solver == "daqp"

    def set_tolerance(self, eps: float) -> None:
        """Solve to ``eps`` from now on (the fallback tolerance no looser than it; OSQP)."""
        self.eps = eps
        self.eps_fallback = min(self.eps_fallback, eps)
        if self._osqp is not None:
            self._osqp.update_settings(eps_abs=eps, eps_rel=eps)

    def _slots(self, rows, cols) -> np.ndarray:
        """Position in A.data of each structural entry (rows[i], cols[i]), vectorised.

        A is CSC with sorted indices, so the column-major keys col·n_rows + row of its stored
        entries are sorted and one searchsorted finds them all.
        """
        A = self._A
        n_rows = A.shape[0]
        stored = (np.repeat(np.arange(A.shape[1], dtype=np.int64), np.diff(A.indptr)) * n_rows
                  + A.indices)
        return np.searchsorted(stored, np.asarray(cols, np.int64) * n_rows + rows)

    @staticmethod
    def _triu_indices(P):
        cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))
        return P.indices.copy(), cols

    def _assemble(self, H, A_eq, A_in):
        if self._A is None:
            self._elastic_structure()
        Ax = self._A.data.copy()
        Ax[self._slot_eq_hi] = A_eq[self._eq_rows, self._eq_cols]
        Ax[self._slot_eq_lo] = A_eq[self._eq_rows, self._eq_cols]
        Ax[self._slot_in] = A_in[self._in_rows, self._in_cols]
        Hfull = np.zeros((self.n_var, self.n_var))
        Hfull[:self.n, :self.n] = H
        Px = Hfull[self._rows_P, self._cols_P]
        return Px, Ax

    def take_solves(self) -> tuple:
        """The "backend:status" of every solve since the last call (and forget them)."""
        out, self.solves = tuple(self.solves), []
        return out

    def solve(self, H: np.ndarray, g: np.ndarray, c_eq: np.ndarray, A_eq: np.ndarray,
              c_in: np.ndarray, A_in: np.ndarray, lb: np.ndarray, ub: np.ndarray,
              penalty: float, working_hint: "np.ndarray | None" = None) -> QPSolution:
        """The elastic step (module docstring).  ``working_hint``: path rows that start in
        the DAQP working set besides the violated ones — the ``working_set`` of an earlier
        solve of the same iteration (a higher penalty, refined rows); the step is the same
        (the set only ends where the KKT conditions of the whole elastic QP hold), the rows
        that would join one round at a time are there from the start."""
        solution = self._solve(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty, working_hint)
        backend = "daqp" if solution.exact else (
            "osqp" if self.solver in ("osqp", "daqp") else self.solver)
        self.solves.append(f"{backend}:{solution.status}")
        return solution

    def _solve(self, H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty, working_hint=None
               ) -> QPSolution:
        n, n_eq, n_in = self.n, self.n_eq, self.n_in
        if self.solver == "daqp":
            plain = self._solve_daqp_plain(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty)
            if plain is not None:     # the hint stays the set a later elastic solve starts from
                return plain if working_hint is None else replace(plain, working_set=working_hint)
            self.elastic_solves += 1
            working = self._solve_daqp_working_set(H, g, c_eq, A_eq, c_in, A_in, lb, ub,
                                                   penalty, working_hint)
            if working is not None:
                return working
        q = np.concatenate([g, np.full(n_eq + n_in, penalty)])
        inf = np.inf
        lower = np.concatenate([np.full(n_eq, -inf), -c_eq, -c_in, lb, np.zeros(n_eq + n_in)])
        upper = np.concatenate([-c_eq, np.full(n_eq, inf), np.full(n_in, inf), ub,
                                np.full(n_eq + n_in, inf)])
        Px, Ax = self._assemble(H, A_eq, A_in)
        if np.any(lower > upper):
            # OSQP's update refuses such data with a message on stderr and keeps the previous
            # QP's, whose solution it would then return as solved
            zeros = np.zeros
            return QPSolution(zeros(n), zeros(n_eq), zeros(n_in), zeros(n_eq), zeros(n_in),
                              "invalid_bounds", 0, 0.0)
        if not (np.all(np.isfinite(Px)) and np.all(np.isfinite(q)) and np.all(np.isfinite(Ax))
                and not np.any(np.isnan(lower)) and not np.any(np.isnan(upper))):
            zeros = np.zeros          # overflowed linearisation: report, do not call OSQP
            return QPSolution(zeros(n), zeros(n_eq), zeros(n_in), zeros(n_eq), zeros(n_in),
                              "non_finite_data", 0, 0.0)
        if self.solver in ("osqp", "daqp"):
            x, y, status, iters, time_s = self._solve_osqp(Px, q, Ax, lower, upper)
            if status == "inaccurate" and self.solver == "daqp":
                exact = self._exact_after_admm(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty,
                                               x)
                if exact is not None:
                    return replace(exact, iterations=exact.iterations + iters,
                                   time_s=exact.time_s + time_s)
        else:
            x, y, status, iters, time_s = self._solve_qpsolvers(Px, q, Ax, lower, upper)
        if x is None:
            zeros = np.zeros
            return QPSolution(zeros(n), zeros(n_eq), zeros(n_in), zeros(n_eq), zeros(n_in),
                              status, iters, time_s)
        dual_eq = -(y[:n_eq] + y[n_eq:2 * n_eq])
        dual_in = -y[2 * n_eq:2 * n_eq + n_in]
        return QPSolution(x[:n], x[n:n + n_eq], x[n + n_eq:], dual_eq, dual_in, status, iters,
                          time_s)

    def _solve_osqp(self, Px, q, Ax, lower, upper):
        import osqp

        if self._osqp is None:
            P = self._P.copy()
            P.data = Px
            A = self._A.copy()
            A.data = Ax
            self._osqp = osqp.OSQP()
            self._osqp.setup(P, q, A, lower, upper, verbose=False, eps_abs=self.eps,
                             eps_rel=self.eps, max_iter=self.max_iter, polishing=True,
                             warm_starting=True, adaptive_rho=True, scaling=10,
                             # re-tune ρ on a 2× (not 5×) residual imbalance: the first QPs
                             # of the quadruped take 1500–1600 instead of 1975–3775 ADMM
                             # iterations, same polished solution (docs/performance.md)
                             adaptive_rho_tolerance=2.0)
        else:
            self._osqp.update(q=q, l=lower, u=upper, Px=Px, Ax=Ax)
        # ADMM to a loose tolerance, then OSQP's polish (a KKT solve on the guessed active set)
        # gives the exact solution in a fraction of the iterations; if polishing fails, the
        # ADMM iterations go on to the tight tolerance
        res = self._osqp.solve(raise_error=False)
        iters, run_time = res.info.iter, res.info.run_time
        # tighten step by step (warm-started from the previous ADMM iterate) until polishing
        # identifies the active set
        for eps in (self.eps * 0.1, self.eps_fallback):
            if res.info.status_polish == 1 or eps >= self.eps:
                break
            self._osqp.update_settings(eps_abs=eps, eps_rel=eps)
            res = self._osqp.solve(raise_error=False)
            iters, run_time = iters + res.info.iter, run_time + res.info.run_time
        self._osqp.update_settings(eps_abs=self.eps, eps_rel=self.eps)
        status = res.info.status
        # an ADMM iterate at the iteration limit is still a usable (inexact) step: the line
        # search of the SQP decides whether it helps
        mapped = {"solved": "solved", "solved inaccurate": "inaccurate",
                  "maximum iterations reached": "inaccurate"}.get(status, status)
        if res.x is None or not np.all(np.isfinite(res.x)) or mapped not in ("solved",
                                                                              "inaccurate"):
            return None, None, mapped, iters, run_time
        return res.x, res.y, mapped, iters, run_time

    def _solve_daqp_plain(self, H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty
                          ) -> "QPSolution | None":
        """The plain QP by DAQP; None when it is not the elastic step (see the module doc)."""
        import daqp

        n, n_eq = self.n, self.n_eq
        big = DAQP_INFINITY
        upper = np.concatenate([np.minimum(ub, big), -c_eq, np.full(self.n_in, big)])
        lower = np.concatenate([np.maximum(lb, -big), -c_eq, -c_in])
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(g)) and np.all(np.isfinite(A_eq))
                and np.all(np.isfinite(A_in)) and np.all(np.isfinite(upper))
                and np.all(np.isfinite(lower))):
            return None                    # the elastic path reports non-finite data
        sense = np.zeros(upper.size, dtype=np.intc)
        sense[n:n + n_eq] = 5              # DAQP: equality constraint
        start = time.perf_counter()
        x, _, exitflag, info = daqp.solve(np.ascontiguousarray(H), np.ascontiguousarray(g),
                                          np.ascontiguousarray(np.vstack([A_eq, A_in])),
                                          upper, lower, sense)
        elapsed = time.perf_counter() - start
        if exitflag < 1 or not np.all(np.isfinite(x)):
            return None                    # infeasible linearisation (or a DAQP failure)
        lam = np.asarray(info["lam"])[n:]  # OSQP's sign convention: > 0 upper, < 0 lower
        dual_eq, dual_in = -lam[:n_eq], -lam[n_eq:]
        worst = max(np.abs(dual_eq).max(initial=0.0), dual_in.max(initial=0.0))
        if worst > penalty * (1.0 + MULTIPLIER_SLACK):
            return None                    # ν below a multiplier: the elastic step differs
        return QPSolution(np.array(x), np.zeros(n_eq), np.zeros(self.n_in), dual_eq,
                          np.maximum(dual_in, 0.0), "solved", int(info["iterations"]), elapsed,
                          exact=True)

    def _exact_after_admm(self, H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty, x
                          ) -> "QPSolution | None":
        """The exact elastic step where ADMM stopped ``inaccurate``: DAQP over every slack
        when the elastic QP is small, else DAQP's working set started from the rows the
        ADMM iterate ``x`` leaves within OSQP's tolerance of violation (wheel_box_corner's
        first iteration: 1015 rows violated at d₀, too many to start from; 657 at ADMM's d,
        of which 651 need a slack: 2 rounds; issue 33, item 5).  None: DAQP fails too."""
        if self.n_var <= DENSE_ELASTIC_MAX_VARIABLES:
            return self._solve_daqp_elastic(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty)
        if x is None:
            return None
        near = c_in + A_in @ x[:self.n] < self.eps
        return self._solve_daqp_working_set(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty,
                                            start=near, cap=ADMM_WORKING_SET_MAX_VARIABLES)

    def _solve_daqp_working_set(self, H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty,
                                hint=None, start=None, cap=WORKING_SET_MAX_VARIABLES
                                ) -> "QPSolution | None":
        """The elastic QP by DAQP with slacks on a *working set* of rows only (issue 35: at
        the 3-D landing's guess the plain QP is inconsistent and the elastic QP with one
        slack per row — ~3000 — took OSQP 15–35 s and thousands of ADMM iterations).

        The set starts with every guard and every path row violated at d₀ = the point of
        the step bounds nearest 0 (c_in + A_in d₀ < 0), so that d₀ is feasible and DAQP
        always finds a solution.  A row outside the set whose multiplier exceeds ν joins it
        and the QP is solved again; when none does, (d, s) with s = 0 outside the set
        satisfies the elastic QP's KKT conditions (s_i = 0 with 0 ≤ λ_i ≤ ν), so it is the
        elastic step, exact.  None (OSQP takes over) if the set would exceed
        :data:`WORKING_SET_MAX_VARIABLES` variables, or DAQP fails.  ``hint`` (a mask of
        the path rows): rows that start in the set too (:meth:`solve`); the solution's
        ``working_set`` is the final set.  ``start`` (a mask): the set starts there instead
        of at the rows violated at d₀ (DAQP may then find the hard rows infeasible: None),
        ``cap`` its variables."""
        if np.any(lb > ub):
            return None
        working = c_in + A_in @ np.clip(0.0, lb, ub) < 0.0 if start is None else start.copy()
        if hint is not None and hint.shape == working.shape:
            working = working | hint
        for _ in range(WORKING_SET_ROUNDS):
            if self.n + self.n_eq + int(working.sum()) > cap:
                return None
            sol = self._solve_daqp_elastic(H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty,
                                           slack_rows=working)
            if sol is None:
                return None
            joining = ~working & (sol.dual_in > penalty * (1.0 + MULTIPLIER_SLACK))
            if not joining.any():
                return replace(sol, working_set=working)
            working = working | joining
        return None

    def _solve_daqp_elastic(self, H, g, c_eq, A_eq, c_in, A_in, lb, ub, penalty,
                            slack_rows=None) -> "QPSolution | None":
        """The elastic QP itself by DAQP (dense, over d and the slacks; its Hessian singular
        in the slacks, so with DAQP's proximal regularisation), where ADMM stopped inexact:
        an active-set solution instead of an ADMM iterate.  ``slack_rows`` (a mask of the
        path rows; default all) have a slack, the others are hard rows c + A d ≥ 0.
        None when DAQP fails too."""
        import daqp

        n, n_eq, n_in = self.n, self.n_eq, self.n_in
        rows = np.ones(n_in, bool) if slack_rows is None else np.asarray(slack_rows, bool)
        n_s = int(rows.sum())
        big = DAQP_INFINITY
        m = n + n_eq + n_s
        Hx = np.zeros((m, m))
        Hx[:n, :n] = H
        f = np.concatenate([g, np.full(n_eq + n_s, penalty)])
        A = np.zeros((2 * n_eq + n_in, m))
        A[:n_eq, :n], A[:n_eq, n:n + n_eq] = A_eq, -np.eye(n_eq)           # c + A d ≤ s
        A[n_eq:2 * n_eq, :n], A[n_eq:2 * n_eq, n:n + n_eq] = A_eq, np.eye(n_eq)  # ≥ −s
        A[2 * n_eq:, :n] = A_in                                            # c + A d + s ≥ 0
        A[2 * n_eq + np.flatnonzero(rows), n + n_eq + np.arange(n_s)] = 1.0
        upper = np.concatenate([np.minimum(ub, big), np.full(n_eq + n_s, big), -c_eq,
                                np.full(n_eq + n_in, big)])
        lower = np.concatenate([np.maximum(lb, -big), np.zeros(n_eq + n_s),
                                np.full(n_eq, -big), -c_eq, -c_in])
        start = time.perf_counter()
        x, _, exitflag, info = daqp.solve(Hx, f, A, upper, lower,
                                          np.zeros(upper.size, dtype=np.intc), eps_prox=-1,
                                          eta_prox=ELASTIC_PROXIMAL_TOLERANCE)
        elapsed = time.perf_counter() - start
        if exitflag < 1 or not np.all(np.isfinite(x)):
            return None
        lam = np.asarray(info["lam"])[m:]         # OSQP's sign convention, as above
        x = np.array(x)
        slack_in = np.zeros(n_in)
        slack_in[rows] = np.maximum(x[n + n_eq:], 0.0)
        return QPSolution(x[:n], np.maximum(x[n:n + n_eq], 0.0), slack_in,
                          -(lam[:n_eq] + lam[n_eq:2 * n_eq]), np.maximum(-lam[2 * n_eq:], 0.0),
                          "solved", int(info["iterations"]), elapsed, exact=True)

    def _solve_qpsolvers(self, Px, q, Ax, lower, upper):
        import qpsolvers

        P = self._P.copy()
        P.data = Px
        P = (P + sparse.triu(P, k=1).T).tocsc()
        A = self._A.copy()
        A.data = Ax
        finite_hi, finite_lo = np.isfinite(upper), np.isfinite(lower)
        G = sparse.vstack([A[finite_hi], -A[finite_lo]]).tocsc()
        h = np.concatenate([upper[finite_hi], -lower[finite_lo]])
        if self.solver in qpsolvers.dense_solvers:
            P, G = P.toarray(), G.toarray()
        start = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(qpsolvers.Problem(P, q, G, h), solver=self.solver)
        except (qpsolvers.QPError, ValueError) as exc:     # e.g. a solver needing P ≻ 0
            return None, None, f"{self.solver}: {exc}", 0, time.perf_counter() - start
        elapsed = time.perf_counter() - start
        if not sol.found or sol.x is None:
            return None, None, "failed", 0, elapsed
        z = np.zeros(A.shape[0])
        n_hi = int(finite_hi.sum())
        z[finite_hi] += sol.z[:n_hi]
        z[finite_lo] -= sol.z[n_hi:]
        return sol.x, z, "solved", 0, elapsed


def _daqp_available() -> bool:
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True
