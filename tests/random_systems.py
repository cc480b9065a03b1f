"""Random small hybrid systems for property-based tests (Hypothesis), shared by
tests/simulation/test_property.py and tests/tubes/test_continuous_tubes.py.

A two-mode system a → b with 2 states (x, v), 1 input u and 2 parameters (p1, p2), compiled the
way a user's model is (``make_model`` → ``codegen.generate_source`` → ``CompiledModel``), and a
plan whose switch sits on the guard.  ``PROFILE``: ``ci`` (15 derandomised examples) or, with
``SQP_ROBUST_HYPOTHESIS=thorough``, 200.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, assume, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model
from sqp_robust.problem.layout import PlanLayout
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.model.usermodel import compile_model

try:                                    # the tube API takes an uncertainty set (newer core)
    from sqp_robust.problem.uncertainty import UncertaintySet
    from sqp_robust.tubes.path import evaluate_input_tubes
except ImportError:                     # pragma: no cover - older core: (delta, norm)
    UncertaintySet = evaluate_input_tubes = None

settings.register_profile("ci", max_examples=15, deadline=None, derandomize=True,
                          database=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.filter_too_much])
settings.register_profile("thorough", max_examples=200, deadline=None, database=None,
                          print_blob=True, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.filter_too_much])
PROFILE = os.environ.get("SQP_ROBUST_HYPOTHESIS", "ci")

X, V = sp.symbols("x v")
U = sp.Symbol("u")
P1, P2 = sp.symbols("p1 p2")
T = sp.Symbol("t")

# acceleration terms: each enters with a coefficient in [-0.5, 0.5]
ACCEL_TERMS = (P1 * U, sp.sin(X), P2 * V, X ** 2, P1 * P2 * sp.cos(V), U * X, sp.sin(P2 * X),
               P1 * V ** 2 / 4, sp.cos(X + P1) * U, X * V * P2, T * P1, sp.sin(3 * T) * U)
# constraint terms: c = c0 + Σ coefficient · term
CONSTRAINT_TERMS = (X, V, U, P1 * X, P2 * U, sp.sin(V) * P1, X ** 2 * P2, U * V, sp.cos(X) * P1,
                    P1 * P2 * X * U, T * P2, U * T)


@st.composite
def systems(draw):
    """A random two-mode system and its plan: a plain tuple (hashable, so models are cached)."""
    coef = st.floats(-0.5, 0.5, allow_nan=False, allow_infinity=False)
    small = st.floats(-0.2, 0.2, allow_nan=False, allow_infinity=False)

    def terms(pool, low=1, high=3):
        idx = draw(st.lists(st.integers(0, len(pool) - 1), min_size=low, max_size=high,
                            unique=True))
        return tuple((i, draw(coef)) for i in sorted(idx))

    def constraint_set():
        return tuple((draw(st.floats(-1, 1)), terms(CONSTRAINT_TERMS, 1, 3)) for _ in range(2))

    spec = dict(
        gravity=draw(st.floats(3.0, 6.0)),              # mode a falls: v̇ ≈ −gravity + …
        accel_a=terms(ACCEL_TERMS), accel_b=terms(ACCEL_TERMS),
        bias_b=draw(st.floats(-3.0, 3.0)),
        drift=draw(small),                              # ẋ = v + drift·p1·sin(x)
        guard=(draw(small), draw(small), draw(st.floats(-0.05, 0.05)), draw(small)),
        reset=(draw(st.floats(0.5, 1.0)), draw(small), draw(small), draw(small), draw(small)),
        initial_state=draw(st.booleans()),              # Θ = ∂x/∂(p, x₀), not ∂x/∂p
        feedback=draw(st.one_of(st.none(), st.integers(0, 2 ** 16))),   # seed of random gains
        cons_a=constraint_set(), cons_b=constraint_set(),
        p=(draw(st.floats(0.8, 1.2)), draw(st.floats(0.8, 1.2))),
        x0=(draw(st.floats(0.3, 0.8)), draw(st.floats(-1.5, -0.5))),
        intervals=(draw(st.integers(2, 4)), draw(st.integers(2, 4))),
        substeps=draw(st.integers(1, 3)),
        dt_b=draw(st.floats(0.01, 0.04)),
        u_a=tuple(draw(st.floats(-1, 1)) for _ in range(4)),
        u_b=tuple(draw(st.floats(-1, 1)) for _ in range(4)),
    )
    return tuple(sorted(spec.items()))


def _expr(bias, terms, pool):
    return sp.Float(bias) + sum((sp.Float(c) * pool[i] for i, c in terms), sp.Integer(0))


@functools.lru_cache(maxsize=64)
def compiled(spec: tuple):
    """make_model → generate_source → in-memory module → CompiledModel."""
    s = dict(spec)
    xdot = V + sp.Float(s["drift"]) * P1 * sp.sin(X)
    fa = sp.Matrix([xdot, _expr(-s["gravity"], s["accel_a"], ACCEL_TERMS)])
    fb = sp.Matrix([xdot, _expr(s["bias_b"], s["accel_b"], ACCEL_TERMS)])
    c4, c5, c11, c12 = (sp.Float(c) for c in s["guard"])
    guard = X - c4 * P2 - c5 + c11 * U + c12 * T
    c6, c7, c9, c10, c13 = (sp.Float(c) for c in s["reset"])
    reset = sp.Matrix([X, -P1 * c6 * V + c7 * X + c9 * sp.sin(P2 * V) + c10 * U + c13 * T * P2])
    cons = {}
    for mode in ("a", "b"):
        cons[mode] = constraints(**{f"c{j}": _expr(b, t, CONSTRAINT_TERMS)
                                    for j, (b, t) in enumerate(s[f"cons_{mode}"])})
    model = make_model("random_system", states=[X, V], inputs=[U], parameters=[P1, P2],
                       nominal_parameters=list(s["p"]),
                       modes=[Mode("a", ExplicitDynamics(fa), cons["a"]),
                              Mode("b", ExplicitDynamics(fb), cons["b"])],
                       transitions=[Transition("a", "b", guard=guard, reset=reset)], time=T)
    return compile_model(model)


def _guard_at_end(model, spec, dt_a, p):
    s = dict(spec)
    N_a = s["intervals"][0]
    layout = PlanLayout(("a",), (N_a,), 1, s["substeps"])
    u_a = np.array(s["u_a"][:N_a]).reshape(N_a, 1)
    traj = simulate_plan(model, layout, np.array(s["x0"]), p, layout.pack([u_a], [dt_a]))
    y = model.stack(traj.final_x, u_a[-1], p, N_a * dt_a)
    return float(model.transition("a", "b").guard(y).value)


@functools.lru_cache(maxsize=64)
def plan(spec: tuple):
    """(model, layout, z, p): δt of mode a puts the planned switch on the guard at nominal p.

    None when the guard is not crossed within 3 s (the example is then discarded).
    """
    s = dict(spec)
    model = compiled(spec)
    p = np.array(s["p"])
    N_a, N_b = s["intervals"]
    lo, g_lo = 1e-4, _guard_at_end(model, spec, 1e-4, p)
    if not g_lo > 0:
        return None
    for hi in np.linspace(0.02, 3.0 / N_a, 60):
        g_hi = _guard_at_end(model, spec, hi, p)
        if not np.isfinite(g_hi):
            return None
        if g_hi < 0:
            break
        lo = hi
    else:
        return None
    dt_a = brentq(lambda d: _guard_at_end(model, spec, d, p), lo, hi, xtol=1e-15, rtol=1e-15,
                  maxiter=200)
    layout = PlanLayout(("a", "b"), (N_a, N_b), 1, s["substeps"])
    z = layout.pack([np.array(s["u_a"][:N_a]).reshape(N_a, 1),
                     np.array(s["u_b"][:N_b]).reshape(N_b, 1)], [dt_a, s["dt_b"]])
    return model, layout, z, p


def _require(condition):
    assert condition


def usable_plan(spec, assume=assume):
    """The plan, with a clearly transversal switch (|dg/dt| ≥ 0.3) and a finite trajectory.

    ``assume``: hypothesis' (discard the example) inside properties, an assertion outside.
    """
    planned = plan(spec)
    assume(planned is not None)
    model, layout, z, p = planned
    traj = simulate_plan(model, layout, np.array(dict(spec)["x0"]), p, z,
                         sensitivity=SensitivitySpec.parameters(2, 2))
    sw = traj.switches[0]
    y = model.stack(sw.x_minus, layout.unpack(z)[0][0][-1], p, traj.modes[0].t[-1, -1])
    g = model.transition("a", "b").guard(y, 1)
    f = model.mode("a").dynamics(y)[0].value
    rate = float(g.jac[:2] @ f + g.jac[model.t_index])
    assume(abs(rate) >= 0.3)
    assume(all(np.all(np.isfinite(m.x)) and np.abs(m.x).max() < 50 for m in traj.modes))
    assume(np.abs(traj.final_theta).max() < 1e3)
    return model, layout, z, p


def gains_of(spec, layout):
    """Random tracking gains K per sub-step (closed loop, u = u_ff + K(x_ref − x)), or None."""
    seed = dict(spec)["feedback"]
    if seed is None:
        return None
    rng = np.random.default_rng(seed)
    return [rng.uniform(-2.0, 2.0, (N, layout.substeps, 1, 2)) for N in layout.intervals]


def sensitivity_of(spec) -> SensitivitySpec:
    return (SensitivitySpec.with_initial_state if dict(spec)["initial_state"]
            else SensitivitySpec.parameters)(2, 2)


def close(analytic, numeric, rtol, atol, what):
    """|a − n| ≤ rtol·|n| + atol·(1 + max|n|), with a message naming the worst entry."""
    analytic, numeric = np.asarray(analytic), np.asarray(numeric)
    scale = atol * (1.0 + np.abs(numeric).max(initial=0.0))
    err = np.abs(analytic - numeric) - rtol * np.abs(numeric)
    worst = np.unravel_index(np.argmax(err), err.shape) if err.size else ()
    assert err.size == 0 or err.max() <= scale, (
        f"{what}: worst entry {worst}: analytic {analytic[worst]:.10g} vs FD "
        f"{numeric[worst]:.10g} (allowed {scale + rtol * abs(numeric[worst]):.3g})")

