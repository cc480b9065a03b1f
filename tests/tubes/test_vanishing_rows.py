"""Constraints that vanish at their mode's start by construction: the
clutched spring-leg hopper's ground force F = k(ℓ₀ − z) + a is 0 at touchdown for every
mass and stiffness (the leg at rest length, the actuator unloaded by the reset).  Found by
the zero-at-switch check, treated by the rows (no tube at the switch instant nor on the
early-switch branch) instead of refused, and said in the result."""

import warnings
from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess
from sqp_robust.solver.nlp import PlanningNLP, row_context
from sqp_robust.solver.sanity import vanishing_at_entry

from fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _problem(name: str, model: str):
    return sr.load_problem(str(EXAMPLES / f"{name}.json"),
                           model=load_model_file(str(EXAMPLES / f"{model}.py")))


@pytest.fixture(scope="module")
def clutched():
    return _problem("clutched_leg_hopper", "clutched_leg_hopper")


def test_the_zero_at_switch_check_finds_the_force_that_ramps_from_zero(clutched):
    found = vanishing_at_entry(clutched)
    assert [(f.switch, f.mode, f.constraint, f.at_start) for f in found] == [
        (1, "stance2", "F", True)]
    assert "identically 0 on the guard surface of transition flight->stance2" in \
        found[0].describe()
    # the spring-leg hopper's F = u at touchdown: not identically 0 (the input may push)
    assert vanishing_at_entry(_problem("spring_leg_hopper", "spring_leg_hopper")) == ()


def test_rows_of_a_vanishing_constraint(clutched):
    """Robust formulation: F has no post-window rows and no tube at stance 2's first point
    (0 there once the flight ends on its guard), its tube everywhere else; nominal: nothing
    treated."""
    ctx = row_context(clutched, "robust")
    assert ctx.vanishing == frozenset({(2, "F")})
    post = ctx.windows[1][1]
    assert "F" not in post and "stroke" in post
    assert row_context(clutched, "nominal").vanishing == frozenset()
    nlp = PlanningNLP(clutched, "robust")
    values = nlp.evaluate(initial_guess(clutched))
    (F,) = [c for c in values.constraints if (c.mode_index, c.name, c.kind) == (2, "F",
                                                                                  "constraint")]
    assert F.radius[0] == 0.0 and np.all(F.radius[1:] > 0.0)


def test_the_treated_rows_derivatives_against_central_differences(clutched):
    """∂(c − ρ)/∂z of every stacked row (the untightened first point of stance 2's F
    included) against central differences of the rows."""
    nlp = PlanningNLP(clutched, "robust")
    z = initial_guess(clutched)
    lin = nlp.evaluate(z, linearise=True)
    fd = central_differences(lambda v: nlp.evaluate(v).tightened, z, 1e-6)
    scale = 1.0 + np.abs(fd).max(axis=1, keepdims=True)
    assert np.max(np.abs(lin.tightened_z - fd) / scale) < 1e-4


def test_the_robust_solve_treats_it_and_says_so(clutched):
    """The robust solve no longer stops at the model check; it warns and its message says
    what the rows do (its replay: docs/notes/2026-12-24-convergence-robust.md)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = sr.solve(clutched.first_order(), "robust")
    assert result.trajectory is not None
    assert "stance2.F (at flight->stance2) vanish(es) at the mode's start" in result.message
    assert any("vanish(es) at the mode's start" in str(w.message) for w in caught)
    (F,) = [c for c in result.constraints if (c.mode_index, c.name, c.kind) == (2, "F",
                                                                                 "constraint")]
    assert F.radius[0] == 0.0 and F.value[0] == pytest.approx(0.0, abs=1e-6)
    assert np.all(F.value[1:] - F.radius[1:] >= -1e-6)


def _entry_rate_at(problem, z, p):
    """Ḟ at the planned touchdown time τ₂ of the *true* system at parameters p, no Θ: the plan
    simulated at p to the planned liftoff τ₁ (stance 1 on the plan's grid), then, with
    event location (DOP853), stance 1 under its last input on (or back) to its own liftoff
    F = 0, the flight to its own touchdown z = ℓ₀, the reset (z, ż, 0) and stance 2 under its
    first input on (or back) to τ₂ — the post-reset state at the fixed time τ₂ that Θ⁺
    (eq. 13, both saltations) linearises."""
    from scipy.integrate import solve_ivp

    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.simulation.planned import simulate_plan

    model = problem.compiled_model()
    traj = simulate_plan(model, plan_layout(problem), problem.x0, p, z)
    s1, flight, s2 = traj.modes
    tau1, tau2, u0 = s1.t[-1, -1], flight.t[-1, -1], s2.inputs[0]

    def rhs(mode, u):
        return lambda t, x: model.mode(mode).dynamics(model.stack(x, u, p, t), 0)[0].value

    def until(mode, u, t0, x, guard, forward):
        if abs(guard(t0, x)) < 1e-12:      # on the guard already (the nominal system)
            return t0, x
        sol = solve_ivp(rhs(mode, u), (t0, t0 + (1.0 if forward else -1.0)), x,
                        method="DOP853", rtol=1e-12, atol=1e-12, events=guard)
        return sol.t_events[0][0], sol.y_events[0][0]

    force = (lambda t, x: p[1] * (1.0 - x[0]) + x[2])
    x1 = s1.x[-1, -1]
    t1, x1 = until("stance1", s1.inputs[-1], tau1, x1, force, force(0, x1) > 0)
    t2, x2 = until("flight", flight.inputs[-1], t1, x1, lambda t, x: x[0] - 1.0, True)
    back = solve_ivp(rhs("stance2", u0), (t2, tau2), np.array([x2[0], x2[1], 0.0]),
                     method="DOP853", rtol=1e-12, atol=1e-12)
    y = model.stack(back.y[:, -1], u0, p, tau2)
    mode = model.mode("stance2")
    c = mode.constraints(y, 1)
    f, _ = mode.dynamics(y, 0)
    i = list(mode.constraint_names).index("F")
    return float(c.jac[i, model.t_index] + c.jac[i, model.x_slice] @ f.value)


def test_the_entry_rate_row_against_the_plan_resimulated_at_other_parameters(clutched):
    """Lever 4's rate row Ḟ − ρ_Ḟ ≥ 0 at stance 2's start: Ḟ and ρ_Ḟ = ‖Ḟ_θ D‖ against the
    rate of the plan re-simulated at perturbed parameters (central differences, no Θ); its
    z-derivatives are in the stacked rows' check above."""
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.tubes.entry_rate import entry_rate_tube

    from scipy.optimize import brentq

    model = clutched.compiled_model()
    layout = plan_layout(clutched)
    z = initial_guess(clutched).copy()
    z[:10] = 300.0                         # stance 1: a loaded actuator (ρ_τ of liftoff > 0)

    def on_guard(mode, value, bracket):    # the mode's time step that puts its end on its guard
        k = layout.dt_index(mode)

        def g(dt):
            z[k] = dt
            x = simulate_plan(model, layout, clutched.x0, clutched.p_nominal, z).modes[mode]
            return value(x.x[-1, -1])
        z[k] = brentq(g, *bracket, xtol=1e-15)

    on_guard(0, lambda x: clutched.p_nominal[1] * (1.0 - x[0]) + x[2], (0.003, 0.0165))
    on_guard(1, lambda x: x[0] - 1.0, (0.012, 0.05))                    # liftoff, touchdown
    sensitivity, uncertainty = uncertainty_of(clutched, model)
    traj = simulate_plan(model, plan_layout(clutched), clutched.x0, clutched.p_nominal, z,
                         sensitivity=sensitivity)
    rate, rho, _, _ = entry_rate_tube(model, traj, 2, "F", uncertainty)
    assert rate == pytest.approx(_entry_rate_at(clutched, z, clutched.p_nominal), rel=1e-6)
    columns = []
    for i, half_width in enumerate(clutched.delta_max):
        h = 1e-4 * max(1.0, abs(clutched.p_nominal[i]))
        up, down = clutched.p_nominal.copy(), clutched.p_nominal.copy()
        up[i] += h
        down[i] -= h
        columns.append(half_width * (_entry_rate_at(clutched, z, up)
                                     - _entry_rate_at(clutched, z, down)) / (2 * h))
    assert rate > 0 and rho > 0
    assert rho == pytest.approx(np.linalg.norm(columns), rel=1e-4)
    nlp = PlanningNLP(clutched, "robust")
    assert [(b.mode_index, b.name) for b in nlp.structure.blocks if b.kind == "entry_rate"] \
        == [(2, "F:rate")]
    assert not [b for b in PlanningNLP(clutched, "nominal").structure.blocks
                if b.kind == "entry_rate"]


def test_no_tube_over_the_first_sub_step(clutched):
    """The between points of stance 2's first sub-step carry no tube (nor β); the next do."""
    nlp = PlanningNLP(clutched, "robust")
    values = nlp.evaluate(initial_guess(clutched))
    (F,) = [c for c in values.constraints if (c.mode_index, c.name, c.kind) == (2, "F",
                                                                                  "between")]
    n = len(clutched.tube_options.between_fractions)
    assert np.all(F.radius[:n] == 0.0) and np.all(F.radius[n:] > 0.0)
