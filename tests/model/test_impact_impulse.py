"""The impact impulse Λ of a plastic impact and the constraints on it.

Λ comes from the impact KKT system [[M, −Jᵀ], [J, 0]] (q̇⁺, Λ) = (M q̇⁻, 0) of the target
mode's contacts; its first and second derivatives in y⁻ = (x⁻, u⁻, p, t) are implicit.  They
are checked here against central differences, Λ against the momentum balance it must satisfy
(an independent formulation: the impulse that makes the feet stop, from the change of the
body's momentum), and the transition constraints against their closed form.
"""

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

from sqp_robust.model import (LagrangianDynamics, Mode, ModelError, PlasticImpact, Transition,
                              constraints, make_model)
from sqp_robust.model.compiled import load_model
from sqp_robust.models import planar_quadruped as pq
from tests.model.test_lagrangian import N_Q, check_derivatives, random_points

MODEL = load_model("planar_quadruped")
TRANSITIONS = [(t.source, t.target) for t in MODEL.transitions]


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impulse_and_impact_constraint_derivatives(transition):
    tr = MODEL.transition(*transition)
    y = random_points(11)
    check_derivatives(tr.impulse, y)
    check_derivatives(tr.constraints, y)


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impulse_is_the_momentum_change(transition):
    """M (q̇⁺ − q̇⁻) = J_cᵀ Λ; with massless legs the body's momentum changes by ΣΛ:
    m Δẋ = Σ Λ_x, m Δż = Σ Λ_z (the impulse of the ground on the feet)."""
    tr = MODEL.transition(*transition)
    target = MODEL.mode(tr.target)
    y = random_points(12)
    lam = tr.impulse(y).value
    dqd = tr.reset(y).value[..., N_Q:] - y[..., N_Q:2 * N_Q]
    M = target.mass_matrix(y, 0).value
    J = target.contact_jacobian(y, 0).value
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", M, dqd),
                               np.einsum("...ji,...j->...i", J, lam), atol=1e-12)
    m = y[..., MODEL.p_slice][..., 0]
    np.testing.assert_allclose(m * dqd[..., 0], lam[..., 0::2].sum(axis=-1), atol=1e-12)
    np.testing.assert_allclose(m * dqd[..., 1], lam[..., 1::2].sum(axis=-1), atol=1e-12)
    assert tr.impulse_names == tuple(f"{c}_L{a}" for c in target.contacts for a in "xz")


@pytest.mark.parametrize("transition", TRANSITIONS)
def test_impact_cone_rows_in_closed_form(transition):
    tr = MODEL.transition(*transition)
    y = random_points(13)
    lam = tr.impulse(y).value
    c = tr.constraints(y).value
    for k, foot in enumerate(MODEL.mode(tr.target).contacts):
        lx, lz = lam[..., 2 * k], lam[..., 2 * k + 1]
        for name, expected in ((f"{foot}_impulse_z", lz),
                               (f"{foot}_impact_slip_pos", pq.FRICTION * lz + lx),
                               (f"{foot}_impact_slip_neg", pq.FRICTION * lz - lx)):
            np.testing.assert_allclose(c[..., tr.constraint_names.index(name)], expected,
                                       rtol=1e-13, atol=1e-13)


def test_falling_foot_gets_an_upward_impulse():
    """At rest pose, falling straight down at 1 m/s: Λ_z > 0 and no tangential impulse is
    needed beyond what the leg geometry asks (the front foot lands below its hip's left)."""
    tr = MODEL.transition("flight", "front_stance")
    x = np.array(pq.Q0 + (0.0, -1.0) + (0.0,) * (N_Q - 2))
    y = MODEL.stack(x, np.zeros(MODEL.n_u), MODEL.nominal_parameters, 0.0)
    lx, lz = tr.impulse(y).value
    assert lz > 0


def _tiny_model(**transition):
    q = sp.Matrix(sp.symbols("x z"))
    qd = sp.Matrix(sp.symbols("xdot zdot"))
    m = sp.Symbol("m")
    M, Q = sp.diag(m, m), sp.Matrix([0, -9.81 * m])
    modes = [Mode("air", LagrangianDynamics(M, Q)),
             Mode("ground", LagrangianDynamics(M, Q, ("foot",)))]
    return make_model("tiny", states=list(q) + list(qd), inputs=[], parameters=[m],
                      nominal_parameters=[1.0], coordinates=list(q), velocities=list(qd),
                      contact_points={"foot": q}, modes=modes,
                      transitions=[Transition("air", "ground", guard=q[1], **transition)])


def test_user_model_impact_constraints_are_validated():
    lx, lz = sp.symbols("foot_Lx foot_Lz")
    model = _tiny_model(reset=PlasticImpact(), constraints=constraints(cone=0.3 * lz - lx))
    assert model.transition_impulse_symbols(model.transitions[0]) == (lx, lz)
    with pytest.raises(ModelError, match="foot_Lx, foot_Lz"):
        _tiny_model(reset=PlasticImpact(), constraints=constraints(cone=sp.Symbol("foot_Fz")))
    with pytest.raises(ModelError, match="PlasticImpact"):
        _tiny_model(reset="identity", constraints=constraints(cone=lz))


def test_user_model_impulse_compiled():
    """A point mass landing with velocity (v_x, v_z): Λ = −m (v_x, v_z) (it stops), and the
    model's own cone row 0.3 Λ_z − Λ_x, with its derivatives."""
    from sqp_robust.model.usermodel import compile_model

    lx, lz = sp.symbols("foot_Lx foot_Lz")
    compiled = compile_model(_tiny_model(reset=PlasticImpact(),
                                         constraints=constraints(cone=0.3 * lz - lx)))
    tr = compiled.transition("air", "ground")
    assert tr.constraint_names == ("cone",) and tr.impulse_names == ("foot_Lx", "foot_Lz")
    y = compiled.stack(np.array([0.1, 0.0, 0.4, -2.0]), np.zeros(0), np.array([1.5]), 0.0)
    np.testing.assert_allclose(tr.impulse(y).value, [-0.6, 3.0], atol=1e-12)
    np.testing.assert_allclose(tr.constraints(y).value, [0.3 * 3.0 + 0.6], atol=1e-12)
    check_derivatives(tr.constraints, y[None] + 0.01 * np.arange(y.size))


IMPACT_ONLY = {"norm": "ellipsoid", "between_points": 0, "event_timing": False,
               "second_order": False, "impact_cone": True}


def _quadruped_with(tube):
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.problem.schema import problem_from_dict

    data = load_problem("planar_quadruped").to_json()
    data["tube"] = tube
    return problem_from_dict(data)


@pytest.mark.parametrize("formulation", ["robust", "zero_order"])
def test_impact_rows_match_finite_differences(formulation):
    """The NLP's impact rows c − ρ_c at both planned touchdowns: exact z-Jacobians (value,
    and for ``robust`` the radius through Π⁻, f⁻ and ∂τ/∂θ) against central differences."""
    from fdcheck import central_differences
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.solver.nlp import PlanningNLP

    problem = _quadruped_with(IMPACT_ONLY)
    nlp = PlanningNLP(problem, formulation)
    impact = np.concatenate([np.full(b.size, b.kind == "impact") for b in nlp.structure.blocks])
    assert impact.sum() == 9           # 3 rows at the front touchdown, 6 at the rear
    z = initial_guess(problem) + np.random.default_rng(3).normal(0, 0.02, nlp.layout.n_z)
    z[-3:] = initial_guess(problem)[-3:]
    ev = nlp.evaluate(z, linearise=True)
    frozen = ev.radii if formulation == "zero_order" else None
    rows = [c for c in ev.constraints if c.kind == "impact"]
    assert all(c.radius[0] > 0 for c in rows)
    numeric = central_differences(
        lambda zz: nlp.evaluate(zz, frozen_radii=frozen).tightened[impact], z, 1e-6)
    analytic = ev.tightened_z[impact]
    scale = max(1.0, np.abs(analytic).max())
    assert np.abs(analytic - numeric).max() < 1e-5 * scale, np.abs(analytic - numeric).max()


def test_impact_rows_radius_is_the_first_order_change_at_the_perturbed_impact():
    """ρ_c against an independent re-simulation: the planned plan at p ± ε e_i, its impact
    found by the guard (the plan's mode lengths stay; the switch is where the guard is zero
    on the mode's extended branch) — to first order c(p + ε e_i) − c(p) = ε (Π_c)_i."""
    from sqp_robust.problem.layout import initial_guess
    from sqp_robust.tubes.impact_rows import impact_tubes
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.simulation.planned import simulate_plan

    problem = _quadruped_with({**IMPACT_ONLY, "norm": "box"})
    model = problem.compiled_model()
    layout = plan_layout(problem)
    sens, unc = uncertainty_of(problem, model)
    z = initial_guess(problem)
    dt0 = layout.n_inputs          # mode 0's time step, chosen so that its guard is zero

    def guard_at(dt):
        zz = z.copy()
        zz[dt0] = dt
        return simulate_plan(model, layout, problem.x0, problem.p_nominal, zz).switches[0].guard

    z[dt0] = brentq(guard_at, 0.5 * z[dt0], 1.5 * z[dt0], xtol=1e-15)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, z, sensitivity=sens)
    assert abs(traj.switches[0].guard) < 1e-12
    value, radius, _, _ = impact_tubes(model, traj, 0, unc, "none")
    # box norm: ρ = Σ_i |Π_c,i| δ_i; recover Σ_i |Δc_i| from re-simulations at p ± δ_i e_i
    total = np.zeros_like(value)
    for i in range(model.n_p):
        dp = np.zeros(model.n_p)
        dp[i] = 1e-4 * problem.delta_max[i]
        c = [_impact_value_resimulated(model, layout, problem, z, problem.p_nominal + s * dp)
             for s in (1.0, -1.0)]
        total += np.abs(c[0] - c[1]) / 2 * (problem.delta_max[i] / dp[i])
    np.testing.assert_allclose(radius, total, rtol=1e-4, atol=1e-8)


def _impact_value_resimulated(model, layout, problem, z, p):
    """c of the first impact at parameters p: mode 0 simulated at p, then integrated on
    (RK4, small steps, the last input) to the guard's zero, and the constraints there."""
    from sqp_robust.simulation.planned import simulate_plan

    traj = simulate_plan(model, layout, problem.x0, p, z)
    mt = traj.modes[0]
    x, t, u = mt.x[-1, -1], mt.t[-1, -1], mt.inputs[-1]
    tr = model.transitions[0]
    mode = model.mode(tr.source)

    def f(X, T):
        return mode.dynamics(model.stack(X, u, p, T))[0].value

    def flow(h):
        n, xx = 64, x.copy()
        for k in range(n):
            T, dh = t + k * h / n, h / n
            k1 = f(xx, T)
            k2 = f(xx + dh / 2 * k1, T + dh / 2)
            k3 = f(xx + dh / 2 * k2, T + dh / 2)
            k4 = f(xx + dh * k3, T + dh)
            xx = xx + dh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return xx

    def g(h):
        return tr.guard(model.stack(flow(h), u, p, t + h)).value

    h = 0.0 if g(0.0) == 0 else brentq(g, -2e-3, 2e-3, xtol=1e-15)
    return tr.constraints(model.stack(flow(h), u, p, t + h)).value


def _plan_with_zero_guards(problem):
    """The initial guess with each mode's time step chosen so that its guard is zero at the
    planned switch (the planned impact is where the replay at nominal parameters finds it)."""
    from sqp_robust.problem.layout import initial_guess, plan_layout
    from sqp_robust.simulation.planned import simulate_plan

    model, layout = problem.compiled_model(), plan_layout(problem)
    z = initial_guess(problem)
    for j in range(layout.n_modes - 1):
        column = layout.n_inputs + j

        def guard_at(dt):
            zz = z.copy()
            zz[column] = dt
            return simulate_plan(model, layout, problem.x0, problem.p_nominal,
                                 zz).switches[j].guard

        z[column] = brentq(guard_at, 0.3 * z[column], 3.0 * z[column], xtol=1e-15)
    return z


@pytest.mark.parametrize("integrator", ["accurate", "plan"])
def test_replay_fails_an_impact_outside_its_cone(integrator):
    """A plan whose impact asks for the impulse the NLP's impact rows say: the replay at
    nominal parameters reports ``impact_slip`` at that switch with the row's value (the plan
    grid exactly, the accurate replay to its tolerance); without ``impact_cone`` it does not."""
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.solver.nlp import PlanningNLP

    problem = _quadruped_with(IMPACT_ONLY)
    z = _plan_with_zero_guards(problem)
    rows = {(c.mode_index, c.name): c.value[0]
            for c in PlanningNLP(problem, "robust").evaluate(z).constraints
            if c.kind == "impact"}
    violated = sorted((j, name) for (j, name), v in rows.items() if v < 0)
    assert violated, rows                 # the guess lands outside the cone somewhere
    from dataclasses import replace

    from sqp_robust.problem.layout import plan_layout

    plan = ReplayPlan.from_decision(problem, plan_layout(problem), z)
    assert len(plan.impacts) == 9
    plan = replace(plan, checks=())         # the guess slips in stance before: impacts alone
    rep = replay(problem.compiled_model(), plan, problem.p_nominal[None],
                 options=IntegratorOptions(integrator))
    j, _ = violated[0]
    first_row = min((v, n) for (jj, n), v in rows.items() if jj == j and v < 0)
    assert rep.failure[0] == "impact_slip"
    assert rep.failure_mode[0] == j and rep.failure_constraint[0] in {n for jj, n in violated
                                                                       if jj == j}
    tol = 1e-9 if integrator == "plan" else 1e-5
    assert abs(rep.failure_value[0] - rows[(j, rep.failure_constraint[0])]) < tol
    assert abs(rep.failure_time[0] - rep.switch_times[0, j]) == 0
    assert first_row[0] < 0
    rep0 = replay(problem.compiled_model(), replace(plan, impacts=()),
                  problem.p_nominal[None], options=IntegratorOptions(integrator))
    assert rep0.failure[0] is None


def test_impact_rows_second_order_backoff_from_the_true_impacts():
    """β of the impact rows (second_order): ½ max(0, −λ_min(Ĥ)) with Ĥ the stencil curvature
    of c at each stencil sample's own impact — against Ĥ from independent re-simulations
    (the planned RK4 grid, then 64 RK4 steps to the guard's zero) of the first touchdown."""
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.solver.backoff import (backoff_of_hessians, hessian_stencil,
                                           second_order_bounds, stencil_hessians)

    problem = _quadruped_with({**IMPACT_ONLY, "second_order": True})
    model, layout = problem.compiled_model(), plan_layout(problem)
    z = _plan_with_zero_guards(problem)
    lower, upper = second_order_bounds(problem, z)
    names = model.transitions[0].constraint_names
    got = np.array([lower[(0, c, "impact")][0] for c in names])
    got_upper = np.array([upper[(0, c, "impact")][0] for c in names])
    s = hessian_stencil(model.n_p, 0.5)
    values = np.array([_impact_value_resimulated(model, layout, problem, z,
                                                 problem.p_nominal + si * problem.delta_max)
                       for si in s])
    H = stencil_hessians(values, model.n_p, 0.5)
    np.testing.assert_allclose(got, backoff_of_hessians(H), rtol=1e-3, atol=1e-7)
    np.testing.assert_allclose(got_upper, backoff_of_hessians(-H), rtol=1e-3, atol=1e-7)
    assert got.max() > 1e-6 and {(1, c, "impact") for c in model.transitions[1].constraint_names
                                 } <= set(lower)


def test_the_first_order_tube_has_no_impact_rows_and_no_impact_checks():
    """The paper's first-order tube (``"tube": "ellipsoid"``, ``Problem.first_order()``) stays
    as it was: no impact rows, no impact checks in the replay; the contact-robust default tube
    has both (the nominal formulation its rows untightened, as the between points)."""
    from sqp_robust.problem.description import TubeOptions
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.solver.nlp import row_structure

    default = load_problem("planar_quadruped")
    assert default.tube_options.impact_cone and TubeOptions.contact_robust().impact_cone
    for problem, formulation, expected in ((default, "robust", 9), (default, "nominal", 9),
                                           (default.first_order(), "robust", 0),
                                           (_quadruped_with("ellipsoid"), "robust", 0)):
        blocks = row_structure(problem, formulation).blocks
        assert sum(b.kind == "impact" for b in blocks) == expected
    z = np.zeros(plan_layout(default).n_z) + 0.01
    assert not ReplayPlan.from_decision(default.first_order(), plan_layout(default), z).impacts
    assert len(ReplayPlan.from_decision(default, plan_layout(default), z).impacts) == 9
    assert TubeOptions().impact_cone and not TubeOptions.first_order().impact_cone
    assert default.first_order().tube_options.is_first_order
