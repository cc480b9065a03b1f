"""Benchmark: our SQP against the paper's own formulation (Ipopt, Π as decision variables).

The paper (§V, footnote 2) solves the robust problem by direct transcription: states, inputs,
per-mode time steps *and the sensitivity matrices Π* at every node are decision variables of
one NLP solved by Ipopt, and it notes that the size of Π slows the solver down.  sqp-robust
instead propagates Π by forward simulation and solves one small OSQP QP per iteration.  This
script builds the paper's formulation from the project's own SymPy models, on exactly our
discretisation, and runs both solvers side by side::

    python benchmarks/compare_ipopt.py                  # both problems, writes out/compare_ipopt.json
    python benchmarks/compare_ipopt.py --problems slip_hopper --repeats 3

It needs CasADi (``pip install -e '.[bench]'``, which ``make bench`` does); CasADi ships Ipopt
with MUMPS.  Nothing in the core package depends on it.

The Ipopt formulation (multiple shooting on our grid; see benchmarks/README.md)
-------------------------------------------------------------------------------

* Decision variables: for every mode i its time step δt_i, its inputs u_{i,k} (k < N_i), and
  at every node k = 0…N_i the state x_{i,k} and the sensitivity Π_{i,k} (n_x × n_p).  The
  first node of the first mode is fixed to (x₀, 0); the first node of every later mode is the
  post-reset node.
* Dynamics: x_{i,k+1} = F(x_{i,k}, u_{i,k}, p, t, δt_i) and Π_{i,k+1} = F_Π(x_{i,k}, Π_{i,k}, …),
  where F is ``substeps`` RK4 steps (the step map of ``sqp_robust.simulate``) and F_Π is RK4 on
  the variational system Π̇ = f_x Π + f_p through the same sub-steps — exactly the derivative
  of the RK4 step map, as in our simulator.  Equality constraints.
* Switches: guard g(x_{i,N}, u_{i,N−1}, p, t) = 0; x_{i+1,0} = T(x_{i,N}, …) and
  Π_{i+1,0} = eq. 13 (with fᵃ at (x⁻, u⁻), fᵖ at (x⁺, u⁺)), as equality constraints.
* Path constraints at every RK4 sub-step point of every interval (both ends, that interval's
  input), computed inside the interval by the same RK4 from the node values:
  c ≥ 0 (nominal) or c − ρ̃ ≥ 0 (robust), with ρ̃ = √(ρ² + ε²) − ε, ρ = ‖(c_x Π + c_p) D‖₂,
  D = diag(Δp_max), ε = 1e-6: smooth where ρ = 0, and ρ − ε ≤ ρ̃ ≤ ρ.
* Lagrangian modes: q̈ and λ from the contact KKT system M q̈ − J_cᵀλ = Q, J_c q̈ = −J̇_c q̇,
  solved symbolically in CasADi by the Schur complement (M⁻¹ by ``ca.solve``; the same
  solution as the KKT solve); the plastic impact likewise.  The constraints see λ(x, u, p).
* Cost: Σ input_weights·u² + Σ terminal_weights·(x_end − target)², as ours.
* Ipopt: exact Hessian of the Lagrangian by CasADi AD, MUMPS, tol = constr_viol_tol = 1e-6.
  Nominal: from the problem's initial guess (inputs, δt), with x and Π initialised by
  simulating that guess.  Robust: warm-started from the Ipopt baseline solution (primal and
  multipliers, ``warm_start_init_point``).  Our SQP solves both from the initial guess.

What is measured
----------------

Solves alternate in one process (ours nominal, Ipopt nominal, ours robust, Ipopt robust, then
again), ``--repeats`` times.  Reported per problem and plan: median wall time of the solver
call (building the CasADi graph and Ipopt's set-up are reported apart), iterations, final cost,
max constraint violation (the solver's own, and the common measure: our single-shooting
evaluator run on the plan's inputs and δt — guards and c − ρ at every sub-step point), and the
Monte Carlo failures of each plan replayed by ``sqp_robust.montecarlo`` on the same samples.
Then a per-iteration profile of our SQP (simulation + sensitivities, constraint/tube
evaluation, QP assembly, OSQP, line search) by wrapping those functions.  A Markdown report is
printed and the JSON written atomically to ``out/compare_ipopt.json``.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

try:
    import casadi as ca
except ImportError:  # pragma: no cover - exercised by `make test` without the extra
    ca = None

import sqp_robust.qp as sqp_qp
import sqp_robust.sqp as sqp_mod
from sqp_robust.io import dumps_json, write_text_atomic
from sqp_robust.model import (IDENTITY, ExplicitDynamics, HybridModel, LagrangianDynamics,
                              PlasticImpact)
from sqp_robust.montecarlo import monte_carlo
from sqp_robust.problem import Problem, load_problem
from sqp_robust.simulate import SensitivitySpec, simulate_plan

RHO_EPS = 1e-6
DEFAULT_SAMPLES = {"slip_hopper": 100, "planar_quadruped": 625}
DEFAULT_REPEATS = {"slip_hopper": 5, "planar_quadruped": 3}
IPOPT_OPTIONS = {
    "tol": 1e-6,                     # our SQP: step and violation ≤ 1e-6
    "constr_viol_tol": 1e-6,
    "max_iter": 3000,
    "hessian_approximation": "exact",
    "linear_solver": "mumps",
    "print_level": 0,
    "sb": "yes",
}
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-4,
}


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------
# SymPy → CasADi

def _casadi_namespace() -> dict:
    return {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
            "sqrt": ca.sqrt, "Abs": ca.fabs, "sign": ca.sign, "atan2": ca.atan2,
            "asin": ca.asin, "acos": ca.acos, "atan": ca.atan, "sinh": ca.sinh,
            "cosh": ca.cosh, "tanh": ca.tanh, "Max": ca.fmax, "Min": ca.fmin, "pi": np.pi,
            "E": np.e}


def sympy_to_casadi(exprs, symbols, values):
    """The column ``exprs`` (SymPy) as a CasADi SX column, ``symbols[i]`` ↦ ``values[i]``."""
    if isinstance(exprs, (sp.MatrixBase, list, tuple)):
        exprs = list(sp.Matrix(exprs))
    else:
        exprs = [sp.sympify(exprs)]
    fn = sp.lambdify(list(symbols), exprs, modules=[_casadi_namespace(), "math"], cse=True)
    out = fn(*values)
    return ca.vertcat(*[ca.SX(float(o)) if isinstance(o, (int, float, sp.Number)) else o
                        for o in out])


class CasadiModel:
    """The project's SymPy HybridModel as CasADi functions of (x, u, p, t).

    ``f[mode]``: ẋ; ``c[mode]``: the mode's constraint functions (λ substituted);
    ``guard[(a, b)]``, ``reset[(a, b)]``.  Lagrangian modes solve the contact KKT system by
    its Schur complement.
    """

    def __init__(self, model: HybridModel):
        self.model = model
        self.n_x, self.n_u, self.n_p = model.n_x, model.n_u, model.n_p
        self.x = ca.SX.sym("x", self.n_x)
        self.u = ca.SX.sym("u", self.n_u)
        self.p = ca.SX.sym("p", self.n_p)
        self.t = ca.SX.sym("t")
        self.base_symbols = list(model.states) + list(model.inputs) + list(model.parameters) \
            + [model.time]
        self.base_values = [self.x[i] for i in range(self.n_x)] + \
            [self.u[i] for i in range(self.n_u)] + [self.p[i] for i in range(self.n_p)] + [self.t]
        args = [self.x, self.u, self.p, self.t]
        self.f, self.c, self.lam = {}, {}, {}
        for mode in model.modes:
            xdot, lam = self._dynamics(mode)
            self.f[mode.name] = ca.Function(f"f_{mode.name}", args, [xdot])
            syms = self.base_symbols + list(model.mode_force_symbols(mode))
            vals = self.base_values + [lam[i] for i in range(lam.shape[0])]
            cons = sympy_to_casadi(sp.Matrix([e for _, e in mode.constraints]), syms, vals) \
                if mode.constraints else ca.SX(0, 1)
            self.c[mode.name] = ca.Function(f"c_{mode.name}", args, [cons])
            self.lam[mode.name] = ca.Function(f"lam_{mode.name}", args, [lam])
        self.guard, self.reset = {}, {}
        for tr in model.transitions:
            key = (tr.source, tr.target)
            g = sympy_to_casadi(tr.guard, self.base_symbols, self.base_values)
            self.guard[key] = ca.Function(f"g_{tr.source}_{tr.target}", args, [g])
            if isinstance(tr.reset, PlasticImpact):
                xp = self._plastic(model.mode(tr.target))
            elif isinstance(tr.reset, str) and tr.reset == IDENTITY:
                xp = self.x
            else:
                xp = sympy_to_casadi(tr.reset, self.base_symbols, self.base_values)
            self.reset[key] = ca.Function(f"T_{tr.source}_{tr.target}", args, [xp])

    def _sx(self, exprs):
        return sympy_to_casadi(exprs, self.base_symbols, self.base_values)

    def _contact(self, names):
        """J_c(q) and J̇_c q̇ of the stacked contact points ``names`` (CasADi AD)."""
        n_q = len(self.model.coordinates)
        q, qd = self.x[:n_q], self.x[n_q:]
        pos = ca.vertcat(*[self._sx(self.model.contact_point(c)) for c in names])
        J = ca.jacobian(pos, q)
        Jdqd = ca.jacobian(ca.mtimes(J, qd), q) @ qd
        return J, Jdqd

    def _dynamics(self, mode):
        dyn = mode.dynamics
        if isinstance(dyn, ExplicitDynamics):
            return self._sx(dyn.rhs), ca.SX(0, 1)
        assert isinstance(dyn, LagrangianDynamics)
        n_q = len(self.model.coordinates)
        qd = self.x[n_q:]
        M = ca.reshape(self._sx(sp.Matrix(dyn.mass_matrix).T.reshape(n_q * n_q, 1)), n_q, n_q)
        Q = self._sx(dyn.forces)
        Minv_Q = ca.solve(M, Q)
        if not dyn.contacts:
            return ca.vertcat(qd, Minv_Q), ca.SX(0, 1)
        J, Jdqd = self._contact(dyn.contacts)
        Minv_JT = ca.solve(M, J.T)
        # M q̈ − Jᵀλ = Q, J q̈ = −J̇q̇  ⇒  (J M⁻¹ Jᵀ) λ = −J̇q̇ − J M⁻¹ Q
        lam = ca.solve(ca.mtimes(J, Minv_JT), -Jdqd - ca.mtimes(J, Minv_Q))
        qdd = Minv_Q + ca.mtimes(Minv_JT, lam)
        return ca.vertcat(qd, qdd), lam

    def _plastic(self, target):
        """q⁺ = q⁻, q̇⁺ = (I − M⁻¹Jᵀ(JM⁻¹Jᵀ)⁻¹J) q̇⁻ with J of the target mode's contacts."""
        dyn = target.dynamics
        n_q = len(self.model.coordinates)
        q, qd = self.x[:n_q], self.x[n_q:]
        M = ca.reshape(self._sx(sp.Matrix(dyn.mass_matrix).T.reshape(n_q * n_q, 1)), n_q, n_q)
        J, _ = self._contact(dyn.contacts)
        Minv_JT = ca.solve(M, J.T)
        qd_plus = qd - ca.mtimes(Minv_JT, ca.solve(ca.mtimes(J, Minv_JT), ca.mtimes(J, qd)))
        return ca.vertcat(q, qd_plus)


# ---------------------------------------------------------------------------------------
# the paper's NLP on our grid

@dataclass
class IpoptRun:
    status: str
    success: bool
    z: np.ndarray
    cost: float
    iterations: int
    wall_s: float
    ipopt_wall_s: float
    max_violation: float
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray


class PaperNLP:
    """Direct multiple shooting with x and Π at every node (paper §V, footnote 2)."""

    def __init__(self, problem: Problem, cmodel: CasadiModel, robust: bool, expand: bool = True):
        self.problem, self.cm, self.robust = problem, cmodel, robust
        n_x, n_u, n_p = cmodel.n_x, cmodel.n_u, cmodel.n_p
        S = problem.substeps
        D = ca.DM(problem.delta_max)
        p = ca.DM(problem.p_nominal)
        start = time.perf_counter()
        w, lbw, ubw = [], [], []          # decision variables (blocks)
        g, lbg, ubg = [], [], []          # constraints
        self.index = {}                   # name -> slice in w

        def var(name, n, lo, hi):
            sym = ca.MX.sym(name, n)
            offset = sum(int(b.numel()) for b in w)
            w.append(sym)
            lbw.append(np.broadcast_to(lo, (n,)).astype(float))
            ubw.append(np.broadcast_to(hi, (n,)).astype(float))
            self.index[name] = slice(offset, offset + n)
            return sym

        def constrain(expr, lo, hi):
            g.append(expr)
            n = int(expr.numel())
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))

        x_cur = ca.MX(ca.DM(problem.x0))
        P_cur = ca.MX(n_x * n_p, 1)
        t_start = ca.MX(0.0)
        cost = 0.0
        self.layout = [(m.name, m.intervals) for m in problem.modes]
        dt_syms, u_syms, switches = [], [], []
        for i, spec in enumerate(problem.modes):
            name, N = spec.name, spec.intervals
            dt = var(f"dt{i}", 1, spec.dt_bounds[0], spec.dt_bounds[1])
            U = var(f"u{i}", n_u * N, np.tile(spec.u_lower, N), np.tile(spec.u_upper, N))
            dt_syms.append(dt)
            u_syms.append(U)
            interval = self._interval_function(name, S, D, robust)
            for k in range(N):
                u_k = U[k * n_u:(k + 1) * n_u]
                cost = cost + ca.sum1(ca.DM(spec.input_weights) * u_k ** 2)
                x_end, P_end, cons = interval(x_cur, P_cur, u_k, p, t_start + k * dt, dt)
                if cons.numel():
                    constrain(cons, 0.0, np.inf)
                X = var(f"x{i}_{k + 1}", n_x, -np.inf, np.inf)
                P = var(f"P{i}_{k + 1}", n_x * n_p, -np.inf, np.inf)
                constrain(x_end - X, 0.0, 0.0)
                constrain(P_end - P, 0.0, 0.0)
                x_cur, P_cur = X, P
            t_start = t_start + N * dt
            if i + 1 < len(problem.modes):
                # the post-reset node; its constraints need the next mode's first input
                Xp = var(f"x{i + 1}_0", n_x, -np.inf, np.inf)
                Pp = var(f"P{i + 1}_0", n_x * n_p, -np.inf, np.inf)
                switches.append((self._switch_function(name, problem.modes[i + 1].name),
                                 x_cur, P_cur, U[(N - 1) * n_u:], t_start, Xp, Pp, i))
                x_cur, P_cur = Xp, Pp
        for switch, xm, Pm, u_minus, t_sw, Xp, Pp, i in switches:
            gval, x_plus, P_plus = switch(xm, Pm, u_minus, u_syms[i + 1][:n_u], p, t_sw)
            constrain(gval, 0.0, 0.0)
            constrain(x_plus - Xp, 0.0, 0.0)
            constrain(P_plus - Pp, 0.0, 0.0)
        target = ca.DM(problem.terminal_target)
        cost = cost + ca.sum1(ca.DM(problem.terminal_weights) * (x_cur - target) ** 2)
        self.w = ca.vertcat(*w)
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.g = ca.vertcat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.cost = cost
        self.n_w, self.n_g = int(self.w.numel()), int(self.g.numel())
        nlp = {"x": self.w, "f": cost, "g": self.g}
        self.graph_time_s = time.perf_counter() - start
        start = time.perf_counter()
        opts = {"ipopt": dict(IPOPT_OPTIONS), "print_time": False, "expand": expand}
        self.solver = ca.nlpsol("paper", "ipopt", nlp, opts)
        warm = dict(IPOPT_OPTIONS)
        warm.update(WARM_START_OPTIONS)
        self.warm_solver = ca.nlpsol("paper_warm", "ipopt", nlp,
                                     {"ipopt": warm, "print_time": False, "expand": expand})
        self.setup_time_s = time.perf_counter() - start
        self._violation = ca.Function("viol", [self.w], [self.g])

    # -- building blocks ---------------------------------------------------------------
    def _interval_function(self, mode: str, S: int, D, robust: bool) -> "ca.Function":
        """(x, vec Π, u, p, t₀, δt) → (x_end, vec Π_end, path constraints at the S+1 points)."""
        cm, problem = self.cm, self.problem
        n_x, n_u, n_p = cm.n_x, cm.n_u, cm.n_p
        x = ca.SX.sym("x", n_x)
        Pv = ca.SX.sym("P", n_x * n_p)
        u = ca.SX.sym("u", n_u)
        p = ca.SX.sym("p", n_p)
        t0 = ca.SX.sym("t0")
        dt = ca.SX.sym("dt")
        h = dt / S
        xs_, us_, ps_, ts_ = cm.x, cm.u, cm.p, cm.t
        fexpr = cm.f[mode](xs_, us_, ps_, ts_)
        fjac = ca.Function("fj", [xs_, us_, ps_, ts_],
                           [fexpr, ca.jacobian(fexpr, xs_), ca.jacobian(fexpr, ps_)])
        names = [c.name for c in problem.constraints if c.mode == mode]
        rob = [c.robust for c in problem.constraints if c.mode == mode]
        all_names = list(cm.model.mode(mode).constraint_names)
        rows = [all_names.index(n) for n in names]
        if rows:
            cexpr = cm.c[mode](xs_, us_, ps_, ts_)[rows]
            cjac = ca.Function("cj", [xs_, us_, ps_, ts_],
                               [cexpr, ca.jacobian(cexpr, xs_), ca.jacobian(cexpr, ps_)])
        P = ca.reshape(Pv, n_x, n_p)
        X, t = x, t0
        cons = []

        def point(Xs, Ps, ts):
            if not rows:
                return
            c, cx, cp = cjac(Xs, u, p, ts)
            if robust:
                pc = ca.mtimes(cx, Ps) + cp
                rho2 = ca.sum2((pc @ ca.diag(D)) ** 2)
                rho = ca.sqrt(rho2 + RHO_EPS ** 2) - RHO_EPS
                mask = ca.DM([1.0 if r else 0.0 for r in rob])
                cons.append(c - mask * rho)
            else:
                cons.append(c)

        point(X, P, t)
        for _ in range(S):
            k1, fx, fp = fjac(X, u, p, t)
            L1 = ca.mtimes(fx, P) + fp
            k2, fx, fp = fjac(X + 0.5 * h * k1, u, p, t + 0.5 * h)
            L2 = ca.mtimes(fx, P + 0.5 * h * L1) + fp
            k3, fx, fp = fjac(X + 0.5 * h * k2, u, p, t + 0.5 * h)
            L3 = ca.mtimes(fx, P + 0.5 * h * L2) + fp
            k4, fx, fp = fjac(X + h * k3, u, p, t + h)
            L4 = ca.mtimes(fx, P + h * L3) + fp
            X = X + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = P + h / 6.0 * (L1 + 2 * L2 + 2 * L3 + L4)
            t = t + h
            point(X, P, t)
        # constraint-major order (as sqp_robust.tubes): rows × points
        C = ca.horzcat(*cons).T if cons else ca.SX(0, 1)
        C = ca.vec(C) if cons else C
        return ca.Function(f"interval_{mode}", [x, Pv, u, p, t0, dt],
                           [X, ca.vec(P), C]).expand()

    def _switch_function(self, source: str, target: str) -> "ca.Function":
        """(x⁻, vec Π⁻, u⁻, u⁺, p, t) → (g, x⁺, vec Π⁺) with Π⁺ of eq. 13."""
        cm = self.cm
        n_x, n_p = cm.n_x, cm.n_p
        x, u, p, t = cm.x, cm.u, cm.p, cm.t
        u_plus = ca.SX.sym("u_plus", cm.n_u)
        Pv = ca.SX.sym("P", n_x * n_p)
        P = ca.reshape(Pv, n_x, n_p)
        g = cm.guard[(source, target)](x, u, p, t)
        T = cm.reset[(source, target)](x, u, p, t)
        fa = cm.f[source](x, u, p, t)
        fp = cm.f[target](T, u_plus, p, t)
        g_x, g_p, g_t = ca.jacobian(g, x), ca.jacobian(g, p), ca.jacobian(g, t)
        T_x, T_p, T_t = ca.jacobian(T, x), ca.jacobian(T, p), ca.jacobian(T, t)
        num = g_p + ca.mtimes(g_x, P)
        den = g_t + ca.mtimes(g_x, fa)
        v = fp - ca.mtimes(T_x, fa) - T_t
        P_plus = ca.mtimes(v, num) / den + ca.mtimes(T_x, P) + T_p
        return ca.Function(f"switch_{source}_{target}", [x, Pv, u, u_plus, p, t],
                           [g, T, ca.vec(P_plus)]).expand()

    # -- initial guess and solution ----------------------------------------------------
    def pack(self, z: np.ndarray) -> np.ndarray:
        """A full primal point from our decision vector z: x and Π by simulating z."""
        problem = self.problem
        model = problem.compiled_model()
        layout = sqp_mod.layout_of(problem)
        traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z,
                             sensitivity=SensitivitySpec.parameters(model.n_x, model.n_p))
        inputs, dts = layout.unpack(z)
        w = np.zeros(self.n_w)
        for i, mt in enumerate(traj.modes):
            w[self.index[f"dt{i}"]] = dts[i]
            w[self.index[f"u{i}"]] = inputs[i].reshape(-1)
            nodes = mt.nodes
            thetas = np.concatenate([mt.theta[:, 0], mt.theta[-1:, -1]], axis=0)
            for k in range(0 if i else 1, mt.t.shape[0] + 1):
                w[self.index[f"x{i}_{k}"]] = nodes[k]
                w[self.index[f"P{i}_{k}"]] = thetas[k].reshape(-1, order="F")
        return w

    def decision(self, w: np.ndarray) -> np.ndarray:
        """Our decision vector z = (inputs, δt) from a primal point."""
        parts = [w[self.index[f"u{i}"]] for i in range(len(self.problem.modes))]
        dts = [float(w[self.index[f"dt{i}"]][0]) for i in range(len(self.problem.modes))]
        return np.concatenate(parts + [np.array(dts)])

    def solve(self, w0, lam_g0=None, lam_x0=None) -> IpoptRun:
        args = dict(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        solver = self.solver
        if lam_g0 is not None:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
            solver = self.warm_solver
        start = time.perf_counter()
        sol = solver(**args)
        wall = time.perf_counter() - start
        stats = solver.stats()
        w = np.asarray(sol["x"]).reshape(-1)
        gval = np.asarray(self._violation(w)).reshape(-1)
        viol = float(max(np.max(np.maximum(self.lbg - gval, 0.0), initial=0.0),
                         np.max(np.maximum(gval - self.ubg, 0.0), initial=0.0),
                         np.max(np.maximum(self.lbw - w, 0.0), initial=0.0),
                         np.max(np.maximum(w - self.ubw, 0.0), initial=0.0)))
        return IpoptRun(stats["return_status"], bool(stats["success"]), self.decision(w),
                        float(sol["f"]), int(stats["iter_count"]), wall,
                        float(stats.get("t_wall_total", wall)), viol, w,
                        np.asarray(sol["lam_g"]).reshape(-1), np.asarray(sol["lam_x"]).reshape(-1))


# ---------------------------------------------------------------------------------------
# common evaluation of a plan (our single-shooting evaluator) and its Monte Carlo replay

def common_evaluation(problem: Problem, mode: str, z: np.ndarray):
    """Our evaluator on the plan z: (cost, max violation, SolveResult-like JSON)."""
    evaluator = sqp_mod._Evaluator(problem, mode)
    ev = evaluator(np.asarray(z, float), linearise=False)
    result = sqp_mod.SolveResult("solved", "evaluated", problem, mode, np.asarray(z, float),
                                 ev.cost, 0, 0.0, ev.max_violation(), ev.traj, ev.path, [])
    return ev.cost, ev.max_violation(), result.to_json()


def mc_failures(problem: Problem, result_json: dict, samples: int, seed: int) -> dict:
    mc = monte_carlo(problem, result_json, samples=samples, sampling="ellipsoid", seed=seed,
                     progress=False)
    return {"failed": mc["failed"], "failures": mc["failures"], "coverage": mc["coverage"],
            "samples": samples, "seed": seed}


# ---------------------------------------------------------------------------------------
# per-iteration profile of our SQP (monkeypatching, the core is untouched)

class SQPProfiler:
    """Time the parts of :func:`sqp_robust.sqp.solve` by wrapping the functions it calls.

    * ``simulate`` — simulate_plan of the linearisation (x, Π and their z-derivatives);
    * ``tubes`` — evaluate_path_constraints of the linearisation (c, ρ, ∂c/∂z, ∂ρ/∂z);
    * ``qp_assembly`` — ElasticQP.solve minus OSQP's own run time (scatter into the fixed
      pattern, bounds, OSQP update/setup, warm start);
    * ``osqp`` — OSQP's run time (``info.run_time``, including polishing and the fallback);
    * ``line_search`` — every evaluation with ``linearise=False`` (simulation + constraints);
    * ``other`` — the rest of the wall time (Gauss–Newton Hessian, scaling, merit, bookkeeping).
    """

    def __init__(self):
        self.times = {"simulate": 0.0, "tubes": 0.0, "qp_assembly": 0.0, "osqp": 0.0,
                      "line_search": 0.0}
        self.calls = {"linearisations": 0, "line_search_evaluations": 0, "qp_solves": 0}
        self._in_line_search = False

    def __enter__(self):
        self._orig = (sqp_mod.simulate_plan, sqp_mod.evaluate_path_constraints,
                      sqp_qp.ElasticQP.solve, sqp_mod._Evaluator.__call__)
        sim, tubes, qp_solve, ev_call = self._orig
        prof = self

        def timed(fn, key):
            def wrapper(*a, **k):
                if prof._in_line_search:
                    return fn(*a, **k)
                t0 = time.perf_counter()
                try:
                    return fn(*a, **k)
                finally:
                    prof.times[key] += time.perf_counter() - t0
            return wrapper

        def qp_wrapper(self_qp, *a, **k):
            t0 = time.perf_counter()
            sol = qp_solve(self_qp, *a, **k)
            total = time.perf_counter() - t0
            prof.times["osqp"] += sol.time_s
            prof.times["qp_assembly"] += max(total - sol.time_s, 0.0)
            prof.calls["qp_solves"] += 1
            return sol

        def ev_wrapper(self_ev, z, linearise):
            if linearise:
                prof.calls["linearisations"] += 1
                return ev_call(self_ev, z, linearise)
            prof.calls["line_search_evaluations"] += 1
            t0 = time.perf_counter()
            prof._in_line_search = True
            try:
                return ev_call(self_ev, z, linearise)
            finally:
                prof._in_line_search = False
                prof.times["line_search"] += time.perf_counter() - t0

        sqp_mod.simulate_plan = timed(sim, "simulate")
        sqp_mod.evaluate_path_constraints = timed(tubes, "tubes")
        sqp_qp.ElasticQP.solve = qp_wrapper
        sqp_mod._Evaluator.__call__ = ev_wrapper
        return self

    def __exit__(self, *exc):
        (sqp_mod.simulate_plan, sqp_mod.evaluate_path_constraints, sqp_qp.ElasticQP.solve,
         sqp_mod._Evaluator.__call__) = self._orig
        return False


def profile_ours(problem: Problem, mode: str) -> dict:
    with SQPProfiler() as prof:
        start = time.perf_counter()
        res = sqp_mod.solve(problem, mode)
        wall = time.perf_counter() - start
    parts = dict(prof.times)
    parts["other"] = max(res.solve_time_s - sum(parts.values()), 0.0)
    it = max(res.iterations, 1)
    return {"status": res.status, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
            "wall_s": wall, "total_s": parts, "per_iteration_ms": {k: 1e3 * v / it
                                                                   for k, v in parts.items()},
            "fraction": {k: v / res.solve_time_s for k, v in parts.items()},
            "calls": prof.calls}


# ---------------------------------------------------------------------------------------
# driver

def _summary(times):
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "all_s": times}


def run_problem(name: str, repeats: int, samples: int, seed: int, expand: bool) -> dict:
    problem = load_problem(name)
    model = importlib.import_module(f"sqp_robust.models.{problem.model}").build_model()
    _log(f"[{name}] building the CasADi model and the paper's NLPs")
    t0 = time.perf_counter()
    cmodel = CasadiModel(model)
    model_time = time.perf_counter() - t0
    nlps = {"nominal": PaperNLP(problem, cmodel, robust=False, expand=expand),
            "robust": PaperNLP(problem, cmodel, robust=True, expand=expand)}
    guess = sqp_mod.initial_guess(problem)
    w_guess = nlps["nominal"].pack(guess)
    ours = {"nominal": [], "robust": []}
    ipopt = {"nominal": [], "robust": []}
    for rep in range(repeats):
        r = sqp_mod.solve(problem, "nominal")
        ours["nominal"].append(r)
        _log(f"[{name}] rep {rep + 1}/{repeats} ours nominal: {r.status}, {r.iterations} it, "
             f"{r.solve_time_s:.3f} s, cost {r.cost:.5g}")
        base = nlps["nominal"].solve(w_guess)
        ipopt["nominal"].append(base)
        _log(f"[{name}] rep {rep + 1}/{repeats} ipopt nominal: {base.status}, {base.iterations} "
             f"it, {base.wall_s:.3f} s, cost {base.cost:.5g}")
        r = sqp_mod.solve(problem, "robust")
        ours["robust"].append(r)
        _log(f"[{name}] rep {rep + 1}/{repeats} ours robust: {r.status}, {r.iterations} it, "
             f"{r.solve_time_s:.3f} s, cost {r.cost:.5g}")
        rob = nlps["robust"].solve(base.w, base.lam_g, base.lam_x)
        ipopt["robust"].append(rob)
        _log(f"[{name}] rep {rep + 1}/{repeats} ipopt robust (warm from its baseline): "
             f"{rob.status}, {rob.iterations} it, {rob.wall_s:.3f} s, cost {rob.cost:.5g}")
    out = {"problem": name, "repeats": repeats, "samples": samples, "seed": seed,
           "casadi_model_build_s": model_time, "plans": {}}
    for mode in ("nominal", "robust"):
        nlp = nlps[mode]
        r_ours, r_ip = ours[mode][-1], ipopt[mode][-1]
        _log(f"[{name}] {mode}: Monte Carlo replays ({samples} ellipsoid samples, seed {seed})")
        cost_c, viol_c, json_ours = common_evaluation(problem, mode, r_ours.z)
        mc_ours = mc_failures(problem, r_ours.to_json(), samples, seed)
        cost_ic, viol_ic, json_ip = common_evaluation(problem, mode, r_ip.z)
        mc_ip = mc_failures(problem, json_ip, samples, seed)
        t_ours = _summary([r.solve_time_s for r in ours[mode]])
        t_ip = _summary([r.wall_s for r in ipopt[mode]])
        dts_ours = sqp_mod.layout_of(problem).unpack(r_ours.z)[1]
        dts_ip = sqp_mod.layout_of(problem).unpack(r_ip.z)[1]
        out["plans"][mode] = {
            "ours": {"status": r_ours.status, "iterations": r_ours.iterations,
                     "iterations_all": [r.iterations for r in ours[mode]],
                     "time": t_ours, "cost": r_ours.cost,
                     "max_violation": r_ours.max_violation,
                     "max_violation_common": viol_c, "cost_common": cost_c,
                     "dt": dts_ours.tolist(), "montecarlo": mc_ours,
                     "qp_time_s": sum(h["qp_time_s"] for h in r_ours.history),
                     "decision_variables": int(r_ours.z.size)},
            "ipopt": {"status": r_ip.status, "success": r_ip.success,
                      "iterations": r_ip.iterations,
                      "iterations_all": [r.iterations for r in ipopt[mode]],
                      "time": t_ip, "ipopt_t_wall_total_s": [r.ipopt_wall_s for r in ipopt[mode]],
                      "cost": r_ip.cost, "max_violation": r_ip.max_violation,
                      "max_violation_common": viol_ic, "cost_common": cost_ic,
                      "dt": dts_ip.tolist(), "montecarlo": mc_ip,
                      "warm_start": "ipopt baseline (primal + multipliers)" if mode == "robust"
                      else "problem initial guess (x, Π simulated)",
                      "decision_variables": nlp.n_w, "constraints": nlp.n_g,
                      "graph_build_s": nlp.graph_time_s, "setup_s": nlp.setup_time_s},
            "speedup_median": t_ip["median_s"] / t_ours["median_s"],
            "cost_rel_diff": (r_ip.cost - r_ours.cost) / abs(r_ours.cost),
        }
    _log(f"[{name}] profiling our SQP")
    out["profile"] = {mode: profile_ours(problem, mode) for mode in ("nominal", "robust")}
    return out


def markdown(report: dict) -> str:
    lines = ["# Ours (forward Π + OSQP SQP) vs the paper's formulation (Ipopt, Π as variables)",
             "",
             f"casadi {report['casadi_version']}, python {report['python']}, "
             f"{report['machine']}; solver wall times, median over the repetitions.", "",
             "| problem | plan | method | status | median [s] | min–max [s] | iter | cost | "
             "viol (own) | viol (common) | MC failed | failures |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            for method in ("ours", "ipopt"):
                r = plan[method]
                mc = r["montecarlo"]
                fails = ", ".join(f"{k} {v}" for k, v in mc["failures"].items() if v) or "—"
                lines.append(
                    f"| {prob['problem']} | {mode} | {method} | {r['status']} | "
                    f"{r['time']['median_s']:.3f} | {r['time']['min_s']:.3f}–"
                    f"{r['time']['max_s']:.3f} | {r['iterations']} | {r['cost']:.4f} | "
                    f"{r['max_violation']:.1e} | {r['max_violation_common']:.1e} | "
                    f"{mc['failed']}/{mc['samples']} | {fails} |")
    lines += ["", "| problem | plan | Ipopt / ours (median time) | cost (Ipopt − ours) / ours | "
              "NLP size Ipopt (vars × cons) | ours (vars) |", "|---|---|---:|---:|---|---:|"]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            ip = plan["ipopt"]
            lines.append(f"| {prob['problem']} | {mode} | {plan['speedup_median']:.1f}× | "
                         f"{100 * plan['cost_rel_diff']:+.2f} % | {ip['decision_variables']} × "
                         f"{ip['constraints']} | {plan['ours']['decision_variables']} |")
    lines += ["", "Per-iteration profile of our SQP (ms per iteration; share of solve time):", "",
              "| problem | plan | iter | simulate x, Π, ∂/∂z | constraints + tubes | "
              "QP assembly | OSQP | line search | other | total [s] |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = ("simulate", "tubes", "qp_assembly", "osqp", "line_search", "other")
    for prob in report["problems"]:
        for mode, pr in prob["profile"].items():
            cells = " | ".join(f"{pr['per_iteration_ms'][k]:.1f} ({100 * pr['fraction'][k]:.0f} %)"
                               for k in keys)
            lines.append(f"| {prob['problem']} | {mode} | {pr['iterations']} | {cells} | "
                         f"{pr['solve_time_s']:.3f} |")
    lines += ["", "Setup not in the times above (Ipopt: CasADi graph + nlpsol with expand):", ""]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            ip = plan["ipopt"]
            lines.append(f"- {prob['problem']} {mode}: graph {ip['graph_build_s']:.2f} s, "
                         f"nlpsol set-up {ip['setup_s']:.2f} s")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problems", nargs="+", default=["slip_hopper", "planar_quadruped"])
    parser.add_argument("--repeats", type=int, default=None,
                        help="solves per method and plan (default: 5 SLIP, 3 quadruped)")
    parser.add_argument("--samples", type=int, default=None,
                        help="Monte Carlo samples (default: 100 SLIP, 625 quadruped)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-expand", action="store_true",
                        help="keep the CasADi NLP as MX (default: expand to SX)")
    parser.add_argument("--out", default="out/compare_ipopt.json")
    args = parser.parse_args(argv)
    if ca is None:
        print("compare_ipopt: casadi is not installed; pip install -e '.[bench]'",
              file=sys.stderr)
        return 2
    report = {"casadi_version": ca.__version__, "python": platform.python_version(),
              "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
              "ipopt_options": IPOPT_OPTIONS, "ipopt_warm_start_options": WARM_START_OPTIONS,
              "rho_epsilon": RHO_EPS, "problems": []}
    for name in args.problems:
        repeats = args.repeats or DEFAULT_REPEATS.get(name, 3)
        samples = args.samples or DEFAULT_SAMPLES.get(name, 100)
        report["problems"].append(run_problem(name, repeats, samples, args.seed,
                                              not args.no_expand))
    text = markdown(report)
    print(text)
    report["markdown"] = text
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, dumps_json(report))
    _log(f"compare_ipopt: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
