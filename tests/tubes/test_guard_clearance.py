"""The guard's valleys kept clear by their tube (issue 33, examples/biped_step): a swing foot
whose height dips towards 0 at mid-stance and rises again is a switch nobody planned for the
part of the set that sinks lower; the contact-robust tube imposes the guard's constraint with
its tube there, and only there."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess
from sqp_robust.solver.nlp import PlanningNLP, row_context
from sqp_robust.tubes.guard_clearance import guard_valley

from fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _problem(name: str, model: str):
    return sr.load_problem(str(EXAMPLES / f"{name}.json"),
                           model=load_model_file(str(EXAMPLES / f"{model}.py")))


@pytest.fixture(scope="module")
def biped():
    return _problem("biped_step", "biped_step")


def test_a_valley_is_between_the_departure_and_the_approach():
    # falls to a dip, rises, falls to its switch: the points after the first fall up to the
    # last rise's top are the valley (the first point and the approach are not)
    g = np.array([0.02, 0.01, 0.001, 0.01, 0.03, 0.04, 0.02, 0.0])
    assert guard_valley(g).tolist() == [False, True, True, True, True, False, False, False]
    # a foot rising after liftoff, then falling to touchdown: no valley
    assert not guard_valley(np.array([0.0, 0.05, 0.08, 0.08, 0.05, 0.0])).any()
    # monotone approach (with repeated interval-boundary points): no valley
    assert not guard_valley(np.array([0.3, 0.2, 0.2, 0.1, 0.0])).any()
    # wiggles below the relative tolerance are not a valley
    flat = 0.1 + 1e-12 * np.array([0.0, -1.0, 1.0, 0.0])
    assert not guard_valley(np.append(flat, 0.0)).any()


def test_the_guard_constraint_is_tightened_at_its_valley_only(biped):
    ctx = row_context(biped, "robust")
    assert ctx.clearance == frozenset({(0, "swing_height")})
    assert row_context(biped, "nominal").clearance == frozenset()
    # the first-order tube has no window: the guard's constraint gets no tube at all
    first = PlanningNLP(biped.first_order(), "robust")
    (g,) = [c for c in first.evaluate(initial_guess(biped)).constraints
            if (c.mode_index, c.name, c.kind) == (0, "swing_height", "constraint")]
    assert np.all(g.radius == 0.0)
    # non-robust (as the docs wrote guards before): no clearance rows, as on main
    loose = _problem("biped_step", "biped_step")
    loose = dataclasses.replace(loose, constraints=tuple(
        dataclasses.replace(c, tightened=False) if c.name == "swing_height" else c
        for c in loose.constraints))
    assert row_context(loose, "robust").clearance == frozenset()
    nlp = PlanningNLP(biped, "robust")
    (block,) = [b for b in nlp.structure.blocks if b.key == (0, "swing_height", "constraint")]
    assert block.tightened
    values = nlp.evaluate(initial_guess(biped))
    (g,) = [c for c in values.constraints
            if (c.mode_index, c.name, c.kind) == (0, "swing_height", "constraint")]
    valley = guard_valley(g.value)
    assert valley.any() and not valley.all()
    assert np.all(g.radius[~valley] == 0.0) and np.all(g.radius[valley] > 0.0)
    # the approach to the planned touchdown is left to the event-timing window
    assert not valley[-1]


def test_the_clearance_rows_derivatives_against_central_differences(biped):
    nlp = PlanningNLP(biped, "robust")
    z0 = initial_guess(biped)
    key = (0, "swing_height", "constraint")
    row = nlp.structure.offsets[[b.key for b in nlp.structure.blocks].index(key)]
    size = [b for b in nlp.structure.blocks if b.key == key][0].size
    values = nlp.evaluate(z0, linearise=True)
    rows = slice(row, row + size)
    mask = guard_valley([c for c in values.constraints
                         if (c.mode_index, c.name, c.kind) == key][0].value)
    # the valley's extent is held fixed by the small steps of the differences
    fd = central_differences(lambda z: nlp.evaluate(z).tightened[rows], z0, 1e-6)
    exact = values.tightened_z[rows]
    scale = np.abs(fd[mask]).max()
    assert np.abs(exact[mask] - fd[mask]).max() <= 1e-5 * scale


def test_the_guard_at_the_samples_is_the_plan_re_simulated_there(biped):
    """s = 0: the planned simulation's own values; s ≠ 0: an independent error-controlled
    integration (DOP853) of single support at that parameter, at the plan's point times."""
    from scipy.integrate import solve_ivp

    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.tubes.guard_clearance import clearance_samples

    z = initial_guess(biped)
    offsets = np.array([[0.0, 0.0], [0.7, -0.7]])
    values = clearance_samples(biped, z, offsets, {(0, "swing_height")})[(0, "swing_height")]
    nlp = PlanningNLP(biped, "nominal")
    (g,) = [c for c in nlp.evaluate(z).constraints
            if (c.mode_index, c.name, c.kind) == (0, "swing_height", "constraint")]
    assert np.allclose(values[0], g.value, rtol=0, atol=1e-12)
    model = biped.compiled_model()
    layout = plan_layout(biped)
    inputs, dts = layout.unpack(z)
    p = biped.p_nominal + offsets[1] * biped.delta_max
    mode = model.mode("single_support")
    x, t, out = np.array(biped.x0, float), 0.0, []
    for u in inputs[0]:
        def f(tt, xx, u=u):
            return mode.dynamics(model.stack(xx[None], u[None], p[None], np.array([tt])),
                                 0)[0].value[0]
        ts = t + dts[0] * np.arange(layout.substeps + 1) / layout.substeps
        sol = solve_ivp(f, (t, ts[-1]), x, method="DOP853", t_eval=ts, rtol=1e-11,
                        atol=1e-12)
        out += [float(mode.constraints(model.stack(sol.y[:, k][None], u[None], p[None],
                                                   np.array([ts[k]])), 0).value[0, 0])
                for k in range(len(ts))]
        x, t = sol.y[:, -1], ts[-1]
    # RK4 sub-steps of the plan against DOP853: agree to the plan's integration error
    assert np.abs(values[1] - np.array(out)).max() < 1e-5


def test_the_clearance_backoff_is_the_stencils_curvature_at_the_valley(biped):
    from sqp_robust.solver.backoff import backoff_of_hessians, hessian_stencil, stencil_hessians
    from sqp_robust.tubes.guard_clearance import clearance_backoff, clearance_samples

    z = initial_guess(biped)
    stencil = hessian_stencil(2, 0.5)
    keys = {(0, "swing_height")}
    values = clearance_samples(biped, z, stencil, keys)[(0, "swing_height")]
    beta = clearance_backoff(biped, z, stencil, keys, lambda v: backoff_of_hessians(
        stencil_hessians(v, 2, 0.5)))[(0, "swing_height", "constraint")]
    valley = guard_valley(values[0])
    assert np.all(beta[~valley] == 0.0)
    assert np.allclose(beta[valley],
                       backoff_of_hessians(stencil_hessians(values, 2, 0.5))[valley])
    assert beta[valley].max() > 0.0


@pytest.mark.slow
def test_the_biped_step_is_solved_without_a_switch_nobody_planned(biped):
    """On main before this row the contact-robust solve ended ``infeasible`` after 5 iterations
    with β of a leg force at 1909 N (3.2 body weights): the stencil's samples that scuffed
    the ground at mid-stance, 0.3 s before the planned touchdown, made the "curvature".  Now:
    solved, β below a body weight, and no sample of the accurate replay fails."""
    result = sr.solve(biped, "robust")
    assert result.status == "solved" and result.iterations <= 30
    weight = biped.p_nominal[0] * 9.81
    assert max(float(np.max(b)) for b in result.backoff.values()) < weight
    mc = sr.monte_carlo(biped, result, samples=300, seed=0, progress=False,
                        self_check=False, max_traces=0).to_json()
    assert mc["failed"] == 0
