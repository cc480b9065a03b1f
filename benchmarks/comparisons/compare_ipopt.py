"""Benchmark: our SQP against the paper's own formulation (Ipopt, Π as decision variables).

The paper (§V, footnote 2) solves the robust problem by direct transcription: states, inputs,
per-mode time steps *and the sensitivity matrices Π* at every node are decision variables of
one NLP solved by Ipopt, and it notes that the size of Π slows the solver down.  sqp-robust
instead propagates Π by forward simulation and solves one small OSQP QP per iteration.  This
script builds the paper's formulation from the project's own SymPy models, on exactly our
discretisation, and runs both solvers side by side::

    python -m benchmarks.comparisons.compare_ipopt            # both problems → out/compare_ipopt.json
    python -m benchmarks.comparisons.compare_ipopt --problems slip_hopper --repeats 3

It needs CasADi (``pip install -e '.[bench]'``, which ``make bench`` does); CasADi ships Ipopt
with MUMPS.  Nothing in the core package depends on it.

The Ipopt formulation (multiple shooting on our grid; see benchmarks/README.md)
-------------------------------------------------------------------------------

* Decision variables: for every mode i its time step δt_i, its inputs u_{i,k} (k < N_i), and
  at every node k = 0…N_i the state x_{i,k} and the sensitivity Π_{i,k} (n_x × n_p).  The
  first node of the first mode is fixed to (x₀, 0); the first node of every later mode is the
  post-reset node.
* Dynamics: x_{i,k+1} = F(x_{i,k}, u_{i,k}, p, t, δt_i) and Π_{i,k+1} = F_Π(x_{i,k}, Π_{i,k}, …),
  where F is ``substeps`` RK4 steps (the step map of ``sqp_robust.simulation.planned``) and F_Π is RK4 on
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
  J_c and J̇_c q̇ come from the contact point positions by CasADi AD.
* p is the nominal parameter vector, a constant of the NLP: f, f_x Π + f_p (as n_p forward
  directional derivatives) and c, c_x Π + c_p are derived in p symbolically, then evaluated at
  p_n, which folds every parameter-only subexpression (M(p)⁻¹) into numbers.
* Cost: Σ input_weights·u² + Σ terminal_weights·(x_end − target)², as ours.
* Ipopt: exact Hessian of the Lagrangian by CasADi AD, MUMPS, tol = constr_viol_tol = 1e-6.
  Nominal: from the problem's initial guess (inputs, δt), with x and Π initialised by
  simulating that guess.  Robust: warm-started from the Ipopt baseline solution (primal and
  multipliers, ``warm_start_init_point``); the other starts (baseline primal only, the
  initial guess) are timed once too.  Our SQP solves both from the initial guess.
* CasADi graph (``--structure``): ``nlp`` inlines everything into one SX graph (fastest to
  evaluate; used for the SLIP); for the quadruped its symbolic exact Hessian does not fit in
  22 GB, so there the NLP is MX calling small SX leaves (one RK4 stage of x and Π, one
  constraint point), which CasADi differentiates (``leaf``).

What is measured
----------------

Solves alternate in one process (ours nominal, Ipopt nominal, ours robust, Ipopt robust, then
again), ``--repeats`` times.  Reported per problem and plan: median wall time of the solver
call (building the CasADi graph and Ipopt's set-up are reported apart), iterations, final cost,
max constraint violation (the solver's own, and the common measure: our single-shooting
evaluator run on the plan's inputs and δt — guards and c − ρ at every sub-step point), and the
Monte Carlo failures of each plan replayed by ``sqp_robust.analysis.montecarlo`` on the same samples.
Then a per-iteration profile of our SQP (simulation + sensitivities, constraint/tube
evaluation, QP assembly, OSQP, line search) by wrapping those functions.  A Markdown report is
printed and the JSON written atomically to ``out/compare_ipopt.json``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

try:
    import casadi as ca
except ImportError:  # pragma: no cover - exercised by `make test` without the extra
    ca = None

from benchmarks.performance import jit
from sqp_robust.solver.api import solve
from sqp_robust import kernels
from sqp_robust.common.io import dumps_json, write_text_atomic
from sqp_robust.model import (IDENTITY, ExplicitDynamics, HybridModel, LagrangianDynamics,
                              PlasticImpact)
from sqp_robust.analysis.montecarlo import monte_carlo
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.description import Problem
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.nlp import evaluate_plan
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan

RHO_EPS = 1e-6
DEFAULT_SAMPLES = {"slip_hopper": 100, "planar_quadruped": 625}
DEFAULT_REPEATS = {"slip_hopper": 5, "planar_quadruped": 3}
# "nlp" (one SX graph) is fastest but its symbolic exact Hessian needs > 22 GB for the
# quadruped; "interval" was no faster than "leaf" there (2.1 vs 2.0 s per Hessian) and took
# 70 s to set up
DEFAULT_STRUCTURE = {"slip_hopper": "nlp", "planar_quadruped": "leaf"}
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

    STRUCTURES = ("nlp", "interval", "leaf")

    def __init__(self, problem: Problem, cmodel: CasadiModel, robust: bool,
                 structure: str = "nlp"):
        if structure not in self.STRUCTURES:
            raise ValueError(f"structure must be one of {self.STRUCTURES}, got {structure!r}")
        self.problem, self.cm, self.robust = problem, cmodel, robust
        self.structure = structure
        n_x, n_u, n_p = cmodel.n_x, cmodel.n_u, cmodel.n_p
        S = problem.substeps
        D = ca.DM(problem.delta_max)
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
        u_syms, switches = [], []
        for i, spec in enumerate(problem.modes):
            name, N = spec.name, spec.intervals
            dt = var(f"dt{i}", 1, spec.dt_bounds[0], spec.dt_bounds[1])
            U = var(f"u{i}", n_u * N, np.tile(spec.u_lower, N), np.tile(spec.u_upper, N))
            u_syms.append(U)
            interval = self._interval_function(name, S, D, robust)
            for k in range(N):
                u_k = U[k * n_u:(k + 1) * n_u]
                cost = cost + ca.sum1(ca.DM(spec.input_weights) * u_k ** 2)
                x_end, P_end, cons = interval(x_cur, P_cur, u_k, t_start + k * dt, dt)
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
            gval, x_plus, P_plus = switch(xm, Pm, u_minus, u_syms[i + 1][:n_u], t_sw)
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
        self._nlp = nlp
        self._solvers = {}
        self.setup_time_s = {}
        self._violation = ca.Function("viol", [self.w], [self.g])

    # -- building blocks ---------------------------------------------------------------
    def _leaf_functions(self, mode: str, D, robust: bool):
        """SX leaf functions of one mode at p = p_n.

        ``stage(x, vec Π, u, t) → (f, vec(f_x Π + f_p))``: one RK4 stage of the state and of
        the variational system; ``point(x, vec Π, u, t) → c`` or ``c − ρ̃``: the selected path
        constraints at one point.  f, f_x, f_p (and c, c_x, c_p) are derived symbolically in p
        and then evaluated at the numeric p_n, which folds every parameter-only subexpression
        (M(p)⁻¹ of the quadruped) into numbers.
        """
        cm, problem = self.cm, self.problem
        n_x, n_p = cm.n_x, cm.n_p
        x, u, p, t = cm.x, cm.u, cm.p, cm.t
        p_n = ca.DM(problem.p_nominal)
        Pv = ca.SX.sym("P", n_x * n_p)
        P = ca.reshape(Pv, n_x, n_p)
        # f_x Π + f_p as n_p forward directional derivatives (cheaper than f_x, then a product)
        seeds = ca.vertcat(P, ca.DM.eye(n_p))
        f = cm.f[mode](x, u, p, t)
        full = ca.Function("fj", [x, Pv, u, p, t], [f, ca.jtimes(f, ca.vertcat(x, p), seeds)])
        k, L = full(x, Pv, u, p_n, t)
        stage = ca.Function(f"stage_{mode}", [x, Pv, u, t], [k, ca.vec(L)])
        names = [c.name for c in problem.constraints if c.mode == mode]
        if not names:
            return stage, None
        rob = ca.DM([1.0 if c.tightened else 0.0 for c in problem.constraints if c.mode == mode])
        all_names = list(cm.model.mode(mode).constraint_names)
        c = cm.c[mode](x, u, p, t)[[all_names.index(n) for n in names]]
        full = ca.Function("cj", [x, Pv, u, p, t], [c, ca.jtimes(c, ca.vertcat(x, p), seeds)])
        c, pc = full(x, Pv, u, p_n, t)                        # pc = Π_c = c_x Π + c_p (eq. 6)
        if robust:
            rho2 = ca.sum2((ca.mtimes(pc, ca.diag(D))) ** 2)
            c = c - rob * (ca.sqrt(rho2 + RHO_EPS ** 2) - RHO_EPS)
        return stage, ca.Function(f"point_{mode}", [x, Pv, u, t], [c])

    def _interval_function(self, mode: str, S: int, D, robust: bool) -> "ca.Function":
        """(x, vec Π, u, t₀, δt) → (x_end, vec Π_end, path constraints at the S+1 points).

        ``S`` RK4 steps of the state and of the variational system Π̇ = f_x Π + f_p (exactly
        the derivative of the RK4 step map, as in ``sqp_robust.simulation.planned``).  Structure
        ``nlp``: everything inlined into one SX NLP (fastest to evaluate; its symbolic exact
        Hessian is only affordable for small models); ``interval``: one SX function per
        interval, called from an MX NLP; ``leaf``: an MX function calling the SX leaves, so
        that CasADi only ever differentiates the small leaves.
        """
        stage, point = self._leaf_functions(mode, D, robust)
        n_x, n_u, n_p = self.cm.n_x, self.cm.n_u, self.cm.n_p
        Sym = ca.MX if self.structure == "leaf" else ca.SX
        x, Pv, u = Sym.sym("x", n_x), Sym.sym("P", n_x * n_p), Sym.sym("u", n_u)
        t0, dt = Sym.sym("t0"), Sym.sym("dt")
        h = dt / S
        X, P, t = x, Pv, t0
        cons = [] if point is None else [point(X, P, u, t)]
        for _ in range(S):
            k1, L1 = stage(X, P, u, t)
            k2, L2 = stage(X + 0.5 * h * k1, P + 0.5 * h * L1, u, t + 0.5 * h)
            k3, L3 = stage(X + 0.5 * h * k2, P + 0.5 * h * L2, u, t + 0.5 * h)
            k4, L4 = stage(X + h * k3, P + h * L3, u, t + h)
            X = X + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = P + h / 6.0 * (L1 + 2 * L2 + 2 * L3 + L4)
            t = t + h
            if point is not None:
                cons.append(point(X, P, u, t))
        # constraint-major order, as sqp_robust.tubes.path: rows × points
        C = ca.vec(ca.horzcat(*cons).T) if cons else Sym(0, 1)
        return ca.Function(f"interval_{mode}", [x, Pv, u, t0, dt], [X, P, C])

    def _switch_function(self, source: str, target: str) -> "ca.Function":
        """(x⁻, vec Π⁻, u⁻, u⁺, t) → (g, x⁺, vec Π⁺) with Π⁺ of eq. 13, at p = p_n."""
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
        full = ca.Function("sw", [x, Pv, u, u_plus, p, t], [g, T, ca.vec(P_plus)])
        outs = full(x, Pv, u, u_plus, ca.DM(self.problem.p_nominal), t)
        return ca.Function(f"switch_{source}_{target}", [x, Pv, u, u_plus, t], list(outs))

    # -- initial guess and solution ----------------------------------------------------
    def pack(self, z: np.ndarray) -> np.ndarray:
        """A full primal point from our decision vector z: x and Π by simulating z."""
        problem = self.problem
        model = problem.compiled_model()
        layout = plan_layout(problem)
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

    def solver(self, warm: bool):
        """The Ipopt instance (created on first use; its set-up time is kept apart)."""
        key = "warm" if warm else "cold"
        if key not in self._solvers:
            options = dict(IPOPT_OPTIONS)
            if warm:
                options.update(WARM_START_OPTIONS)
            start = time.perf_counter()
            self._solvers[key] = ca.nlpsol(f"paper_{key}", "ipopt", self._nlp,
                                           {"ipopt": options, "print_time": False,
                                            "expand": self.structure == "nlp"})
            self.setup_time_s[key] = time.perf_counter() - start
        return self._solvers[key]

    def solve(self, w0, lam_g0=None, lam_x0=None) -> IpoptRun:
        """Ipopt from the primal point w0 (and, for a warm start, multipliers)."""
        args = dict(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        warm = lam_g0 is not None
        if warm:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
        solver = self.solver(warm)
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
    """Our NLP evaluated on the plan z: (cost, max violation, the plan's result JSON)."""
    result = evaluate_plan(problem, mode, np.asarray(z, float))
    return result.cost, result.max_violation, result.to_json()


def mc_failures(problem: Problem, result_json: dict, samples: int, seed: int) -> dict:
    mc = monte_carlo(problem, result_json, samples=samples, sampling="ellipsoid", seed=seed,
                     progress=False)
    return {"failed": mc["failed"], "failures": mc["failures"], "coverage": mc["coverage"],
            "samples": samples, "seed": seed}


# ---------------------------------------------------------------------------------------
# per-iteration profile of our SQP (from the solver's own per-phase timings)

PHASES = ("simulation_time_s", "tubes_time_s", "gains_time_s", "qp_time_s",
          "line_search_time_s")


def profile_ours(problem: Problem, mode: str) -> dict:
    """Where one solve spends its time, from ``SolveResult.history`` (IterationRecord):
    simulation of each linearisation (x, Θ and their z-derivatives), constraints and tubes
    (c, ρ, ∂c/∂z, ∂ρ/∂z), feedback gains, OSQP (its own run time, polish and fallbacks
    included), the line search (every trial evaluation), and the rest (Gauss–Newton Hessian,
    scaling, QP assembly, bookkeeping)."""
    start = time.perf_counter()
    res = solve(problem, mode)
    wall = time.perf_counter() - start
    parts = {phase[:-len("_time_s")]: sum(getattr(h, phase) for h in res.history)
             for phase in PHASES}
    parts["other"] = max(res.solve_time_s - sum(parts.values()), 0.0)
    it = max(res.iterations, 1)
    return {"status": res.status, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
            "wall_s": wall, "total_s": parts, "per_iteration_ms": {k: 1e3 * v / it
                                                                   for k, v in parts.items()},
            "fraction": {k: v / res.solve_time_s for k, v in parts.items()}}


# ---------------------------------------------------------------------------------------
# compile (JIT) cost of the numba kernels, measured apart from the solves

JIT_PROBE = ("import json; from benchmarks.performance import jit; "
             "print(json.dumps(jit.jit_seconds({problems!r})))")


def jit_cost(problems) -> dict:
    """Seconds to import numba and jit (cold: an empty cache directory) or load (cached: the
    same directory again) the kernels for ``problems``, each in a fresh process; the timed
    solves run after an in-process warm-up, so they exclude it."""
    out = {"kernels": "numba" if kernels.available() else "numpy (reference)"}
    if not kernels.available():
        return out
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for key in ("cold", "cached"):
            start = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", JIT_PROBE.format(problems=list(problems))],
                                  cwd=Path(__file__).resolve().parents[2],
                                  env=env, capture_output=True, text=True, check=True)
            out[key] = json.loads(proc.stdout.strip().splitlines()[-1])
            out[key]["process_s"] = time.perf_counter() - start
            _log(f"JIT {key}: " + ", ".join(f"{k} {v:.2f} s" for k, v in out[key].items()))
    return out


# ---------------------------------------------------------------------------------------
# driver

def _summary(times):
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "all_s": times}


def _ipopt_entry(run: IpoptRun) -> dict:
    return {"status": run.status, "success": run.success, "iterations": run.iterations,
            "wall_s": run.wall_s, "cost": run.cost, "max_violation": run.max_violation}


def run_problem(name: str, repeats: int, samples: int, seed: int, structure: str,
                variants: bool = True) -> dict:
    problem = load_problem(name).first_order()     # the paper's formulation
    model = importlib.import_module(f"sqp_robust.models.{problem.model}").build_model()
    _log(f"[{name}] building the CasADi model and the paper's NLPs (structure {structure})")
    t0 = time.perf_counter()
    cmodel = CasadiModel(model)
    model_time = time.perf_counter() - t0
    nlps = {"nominal": PaperNLP(problem, cmodel, robust=False, structure=structure),
            "robust": PaperNLP(problem, cmodel, robust=True, structure=structure)}
    guess = initial_guess(problem)
    w_guess = nlps["nominal"].pack(guess)
    nlps["nominal"].solver(warm=False)          # set-up outside the timed solves
    nlps["robust"].solver(warm=True)
    ours = {"nominal": [], "robust": []}
    ipopt = {"nominal": [], "robust": []}
    for rep in range(repeats):
        tag = f"[{name}] rep {rep + 1}/{repeats}"
        r = solve(problem, "nominal")
        ours["nominal"].append(r)
        _log(f"{tag} ours nominal: {r.status}, {r.iterations} it, {r.solve_time_s:.3f} s, "
             f"cost {r.cost:.6g}")
        base = nlps["nominal"].solve(w_guess)
        ipopt["nominal"].append(base)
        _log(f"{tag} ipopt nominal: {base.status}, {base.iterations} it, {base.wall_s:.3f} s, "
             f"cost {base.cost:.6g}")
        r = solve(problem, "robust")
        ours["robust"].append(r)
        _log(f"{tag} ours robust: {r.status}, {r.iterations} it, {r.solve_time_s:.3f} s, "
             f"cost {r.cost:.6g}")
        rob = nlps["robust"].solve(base.w, base.lam_g, base.lam_x)
        ipopt["robust"].append(rob)
        _log(f"{tag} ipopt robust (warm from its baseline): {rob.status}, {rob.iterations} "
             f"it, {rob.wall_s:.3f} s, cost {rob.cost:.6g}")
    out = {"problem": name, "repeats": repeats, "samples": samples, "seed": seed,
           "ipopt_structure": structure, "casadi_model_build_s": model_time, "plans": {}}
    for mode in ("nominal", "robust"):
        nlp = nlps[mode]
        r_ours, r_ip = ours[mode][-1], ipopt[mode][-1]
        _log(f"[{name}] {mode}: Monte Carlo replays ({samples} ellipsoid samples, seed {seed})")
        cost_c, viol_c, _ = common_evaluation(problem, mode, r_ours.z)
        mc_ours = mc_failures(problem, r_ours.to_json(), samples, seed)
        cost_ic, viol_ic, json_ip = common_evaluation(problem, mode, r_ip.z)
        mc_ip = mc_failures(problem, json_ip, samples, seed)
        t_ours = _summary([r.solve_time_s for r in ours[mode]])
        t_ip = _summary([r.wall_s for r in ipopt[mode]])
        layout = plan_layout(problem)
        out["plans"][mode] = {
            "ours": {"status": r_ours.status, "iterations": r_ours.iterations,
                     "iterations_all": [r.iterations for r in ours[mode]],
                     "time": t_ours, "cost": r_ours.cost,
                     "max_violation": r_ours.max_violation,
                     "max_violation_common": viol_c, "cost_common": cost_c,
                     "dt": layout.unpack(r_ours.z)[1].tolist(), "montecarlo": mc_ours,
                     "qp_time_s": sum(h.qp_time_s for h in r_ours.history),
                     "start": "problem initial guess",
                     "decision_variables": int(r_ours.z.size)},
            "ipopt": {"status": r_ip.status, "success": r_ip.success,
                      "iterations": r_ip.iterations,
                      "iterations_all": [r.iterations for r in ipopt[mode]],
                      "time": t_ip, "ipopt_t_wall_total_s": [r.ipopt_wall_s for r in ipopt[mode]],
                      "cost": r_ip.cost, "max_violation": r_ip.max_violation,
                      "max_violation_common": viol_ic, "cost_common": cost_ic,
                      "dt": layout.unpack(r_ip.z)[1].tolist(), "montecarlo": mc_ip,
                      "start": "Ipopt baseline (primal + multipliers)" if mode == "robust"
                      else "problem initial guess (x, Π simulated from it)",
                      "decision_variables": nlp.n_w, "constraints": nlp.n_g,
                      "graph_build_s": nlp.graph_time_s, "setup_s": dict(nlp.setup_time_s)},
            "speedup_median": t_ip["median_s"] / t_ours["median_s"],
            "cost_rel_diff": (r_ip.cost - r_ours.cost) / abs(r_ours.cost),
            "z_max_abs_diff": float(np.max(np.abs(r_ip.z - r_ours.z))),
        }
    if variants:
        # the other starts, once each: does the protocol favour one side?
        _log(f"[{name}] robust start variants (once each)")
        base = ipopt["nominal"][-1]
        var = {}
        run = nlps["robust"].solve(base.w)
        var["ipopt_warm_primal_only"] = _ipopt_entry(run)
        run = nlps["robust"].solve(w_guess)
        var["ipopt_cold_initial_guess"] = _ipopt_entry(run)
        r = solve(problem, "robust", z0=ours["nominal"][-1].z)
        var["ours_warm_from_baseline"] = {"status": r.status, "iterations": r.iterations,
                                          "wall_s": r.solve_time_s, "cost": r.cost,
                                          "max_violation": r.max_violation}
        for key, entry in var.items():
            _log(f"[{name}] robust {key}: {entry['status']}, {entry['iterations']} it, "
                 f"{entry['wall_s']:.3f} s, cost {entry['cost']:.6g}")
        plan = out["plans"]["robust"]
        best_ip = min([plan["ipopt"]["time"]["median_s"]]
                      + [v["wall_s"] for k, v in var.items() if k.startswith("ipopt")
                         and v["success"]])
        plan["variants"] = var
        plan["speedup_vs_fastest_ipopt_start"] = best_ip / plan["ours"]["time"]["median_s"]
        plan["ipopt"]["setup_s"] = dict(nlps["robust"].setup_time_s)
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
              "max |Δz| (u, δt) | NLP size Ipopt (vars × cons) | ours (vars) |",
              "|---|---|---:|---:|---:|---|---:|"]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            ip = plan["ipopt"]
            lines.append(f"| {prob['problem']} | {mode} | {plan['speedup_median']:.1f}× | "
                         f"{100 * plan['cost_rel_diff']:+.4f} % | {plan['z_max_abs_diff']:.2g} | "
                         f"{ip['decision_variables']} × {ip['constraints']} | "
                         f"{plan['ours']['decision_variables']} |")
    rows = [(prob, prob["plans"]["robust"]) for prob in report["problems"]
            if "variants" in prob["plans"]["robust"]]
    if rows:
        lines += ["", "Robust solve from other starts (once each):", "",
                  "| problem | start | status | time [s] | iter | cost |",
                  "|---|---|---|---:|---:|---:|"]
        for prob, plan in rows:
            entries = [("ours, problem initial guess (table above)", plan["ours"]["status"],
                        plan["ours"]["time"]["median_s"], plan["ours"]["iterations"],
                        plan["ours"]["cost"]),
                       ("Ipopt, baseline primal + multipliers (table above)",
                        plan["ipopt"]["status"], plan["ipopt"]["time"]["median_s"],
                        plan["ipopt"]["iterations"], plan["ipopt"]["cost"])]
            labels = {"ipopt_warm_primal_only": "Ipopt, baseline primal only",
                      "ipopt_cold_initial_guess": "Ipopt, problem initial guess",
                      "ours_warm_from_baseline": "ours, our baseline"}
            for key, v in plan["variants"].items():
                entries.append((labels.get(key, key), v["status"], v["wall_s"], v["iterations"],
                                v["cost"]))
            for label, status, t, it, cost in entries:
                lines.append(f"| {prob['problem']} | {label} | {status} | {t:.3f} | {it} | "
                             f"{cost:.4f} |")
            lines.append(f"| {prob['problem']} | fastest Ipopt start / ours | | "
                         f"{plan['speedup_vs_fastest_ipopt_start']:.1f}× | | |")
    lines += ["", "Checks:", ""]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            a, b = plan["ours"]["montecarlo"], plan["ipopt"]["montecarlo"]
            close = abs(plan["cost_rel_diff"]) <= 0.05
            lines.append(f"- {prob['problem']} {mode}: cost within 5 %: "
                         f"{'yes' if close else 'NO'} ({100 * plan['cost_rel_diff']:+.4f} %); "
                         f"MC failures ours {a['failed']}/{a['samples']}, Ipopt "
                         f"{b['failed']}/{b['samples']} on the same samples")
        robust = prob["plans"]["robust"]
        if prob["problem"] == "planar_quadruped":
            ok = robust["speedup_median"] >= 10
            lines.append(f"- planar_quadruped robust: ours ≥ 10× faster than Ipopt (median): "
                         f"{'yes' if ok else 'NO'} ({robust['speedup_median']:.1f}×)")
    lines += ["", "Per-iteration profile of our SQP (ms per iteration; share of solve time; one "
              "extra solve per plan, from the solver's per-phase timings; the QP includes its "
              "tolerance-ladder re-solves and any second-order-correction QP):", "",
              "| problem | plan | iter | simulate x, Π, ∂/∂z | constraints + tubes | "
              "gains | QP (assembly + OSQP) | line search | other | total [s] |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = ("simulation", "tubes", "gains", "qp", "line_search", "other")
    for prob in report["problems"]:
        for mode, pr in prob["profile"].items():
            cells = " | ".join(f"{pr['per_iteration_ms'][k]:.1f} ({100 * pr['fraction'][k]:.0f} %)"
                               for k in keys)
            lines.append(f"| {prob['problem']} | {mode} | {pr['iterations']} | {cells} | "
                         f"{pr['solve_time_s']:.3f} |")
    jit = report.get("jit", {})
    lines += ["", f"Kernels: {jit.get('kernels', '?')}. Not in the times above — numba import "
              "and JIT, each in a fresh process (cold: empty cache; cached: loaded from it):", ""]
    for key in ("cold", "cached"):
        if key in jit:
            lines.append(f"- {key}: " + ", ".join(f"{k} {v:.2f} s" for k, v in jit[key].items()))
    lines += ["", "Not in the times above: building the CasADi graph and Ipopt's set-up "
              "(nlpsol, derivative generation):", ""]
    for prob in report["problems"]:
        for mode, plan in prob["plans"].items():
            ip = plan["ipopt"]
            setup = ", ".join(f"{k} {v:.2f} s" for k, v in ip["setup_s"].items())
            lines.append(f"- {prob['problem']} {mode} (structure {prob['ipopt_structure']}): "
                         f"graph {ip['graph_build_s']:.2f} s, nlpsol set-up {setup}")
    return "\n".join(lines) + "\n"


def _repeats(option, name: str) -> int:
    """``--repeats`` for problem ``name``: an int for all, or ``name=N,…``."""
    if option is None:
        return DEFAULT_REPEATS.get(name, 3)
    if "=" not in option:
        return int(option)
    given = dict(part.split("=", 1) for part in option.split(","))
    return int(given[name]) if name in given else DEFAULT_REPEATS.get(name, 3)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problems", nargs="+", default=["slip_hopper", "planar_quadruped"])
    parser.add_argument("--repeats", default=None,
                        help="solves per method and plan: N, or name=N,… per problem "
                             "(default: 5 SLIP, 3 quadruped)")
    parser.add_argument("--samples", type=int, default=None,
                        help="Monte Carlo samples (default: 100 SLIP, 625 quadruped)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--structure", choices=PaperNLP.STRUCTURES, default=None,
                        help="CasADi graph of the Ipopt NLP (default: nlp for the SLIP, leaf "
                             "for the quadruped, the fastest that fits in memory)")
    parser.add_argument("--no-variants", action="store_true",
                        help="skip the robust solves from other starts")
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
    report["load_average_start"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    report["jit"] = jit_cost(args.problems)
    report["jit"]["in_process_warm_up"] = jit.jit_seconds(args.problems)
    for name in args.problems:
        repeats = _repeats(args.repeats, name)
        samples = args.samples or DEFAULT_SAMPLES.get(name, 100)
        structure = args.structure or DEFAULT_STRUCTURE.get(name, "leaf")
        report["problems"].append(run_problem(name, repeats, samples, args.seed, structure,
                                              not args.no_variants))
    report["load_average_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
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
