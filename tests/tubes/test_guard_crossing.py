"""The guard-crossing rows (tubes/guard_crossing.py): every system of the first-order set has
crossed each planned guard at τ + 2ρ_τ on the extended ante branch (eqs. 10, 15, 18–20).

Checked against independent computations: the branch's guard value against an
error-controlled integration of the ante mode (scipy's DOP853, not the row's RK4 steps), its
tube against central differences in p of the plan re-simulated at other parameters (no Θ),
its z-derivatives against central differences of the row; κ = 2 as the least conservative
check time on a quadratic guard; and the clutched hopper (examples/clutched_leg_hopper), whose
liftoff the first-order rows let 501/1000 systems miss, solved with no missed switch."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sqp_robust as sr
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.tubes.continuous import switch_time_tube
from sqp_robust.tubes.guard_crossing import (WINDOW_FACTOR, crossing_samples,
                                             guard_crossing_tube)

from fdcheck import central_differences

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def clutched():
    return sr.load_problem(str(EXAMPLES / "clutched_leg_hopper.json"),
                           model=load_model_file(str(EXAMPLES / "clutched_leg_hopper.py")))


def _plan(problem):
    """A plan with a loaded actuator at liftoff (u > 0 in stance 1): ρ_τ > 0, ġ ≠ 0."""
    z = initial_guess(problem).copy()
    z[:10] = 400.0 + 20.0 * np.arange(10)
    return z


def _trajectory(problem, z, tangents=False):
    model = problem.compiled_model()
    sensitivity, uncertainty = uncertainty_of(problem, model)
    traj = simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal, z,
                         sensitivity=sensitivity, tangents=tangents)
    return model, traj, uncertainty


def test_the_branch_guard_against_an_error_controlled_integration(clutched):
    z = _plan(clutched)
    model, traj, uncertainty = _trajectory(clutched, z)
    g, rho, _, _, T = guard_crossing_tube(model, traj, 0, uncertainty)
    mt = traj.modes[0]
    tau, u = mt.t[-1, -1], mt.inputs[-1]
    assert T == pytest.approx(tau + WINDOW_FACTOR * switch_time_tube(model, traj, 0,
                                                                     uncertainty)[1])
    assert T - tau > 1e-3

    def f(t, x):
        y = model.stack(x, u, clutched.p_nominal, t)
        return model.mode("stance1").dynamics(y, 0)[0].value

    sol = solve_ivp(f, (tau, T), mt.x[-1, -1], method="DOP853", rtol=1e-11, atol=1e-11)
    z_end, _, a_end = sol.y[:, -1]
    k = clutched.p_nominal[1]
    truth = k * (1.0 - z_end) + a_end                     # the liftoff guard F
    assert g == pytest.approx(truth, rel=1e-6, abs=1e-6 * (1.0 + abs(truth)))
    assert rho > 0


def test_the_tube_against_the_plan_resimulated_at_other_parameters(clutched):
    """ρ_g = ‖g_θ D‖ at T against central differences in s of c(s) = −g at the same T on
    each sample's own branch (crossing_samples: no Θ)."""
    z = _plan(clutched)
    model, traj, uncertainty = _trajectory(clutched, z)
    _, rho, _, _, _ = guard_crossing_tube(model, traj, 0, uncertainty)
    h = 1e-5
    offsets = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
    c = crossing_samples(clutched, z, offsets)[:, 0]
    gradient = np.array([c[0] - c[1], c[2] - c[3]]) / (2 * h)
    assert rho == pytest.approx(np.linalg.norm(gradient), rel=1e-5)


@pytest.mark.parametrize("j", [0, 1])
def test_the_rows_z_derivatives_against_central_differences(clutched, j):
    z = _plan(clutched)
    model, traj, uncertainty = _trajectory(clutched, z, tangents=True)
    _, _, g_z, rho_z, _ = guard_crossing_tube(model, traj, j, uncertainty, "full")

    def at(v):
        m, t, u = _trajectory(clutched, v)
        return np.array(guard_crossing_tube(m, t, j, u)[:2])

    fd = central_differences(at, z, 1e-6)
    scale = 1.0 + np.abs(fd).max(axis=1)
    np.testing.assert_array_less(np.abs(g_z - fd[0]) / scale[0], 1e-5)
    np.testing.assert_array_less(np.abs(rho_z - fd[1]) / scale[1], 1e-5)


def test_the_check_time_is_the_least_conservative_one_on_a_quadratic_guard():
    """g(τ + t) = δ + ġt + ½at²: every δ ≤ ρ crosses iff ġ² ≥ 2aρ; the row at t = κρ/|ġ|
    (δ = ρ) is that condition exactly at κ = 2 and stricter at any other κ."""
    rate, rho = -1.0, 1.0

    def row_holds(a, kappa):
        t = kappa * rho / abs(rate)
        return rho + rate * t + 0.5 * a * t * t <= 0.0

    exact = rate ** 2 / (2.0 * rho)                       # the largest curvature that crosses
    for a in np.linspace(0.01, 2.0, 200):
        assert row_holds(a, WINDOW_FACTOR) == (a <= exact + 1e-12)
        for kappa in (1.5, 3.0):
            assert not row_holds(a, kappa) or row_holds(a, WINDOW_FACTOR)
    assert not row_holds(exact * 0.99, 1.5) and not row_holds(exact * 0.99, 3.0)


def test_the_contact_robust_nlp_has_one_crossing_row_per_switch(clutched):
    blocks = [b for b in PlanningNLP(clutched, "robust").structure.blocks
              if b.kind == "crossing"]
    assert [(b.mode_index, b.name) for b in blocks] == [(0, "guard_crossed"),
                                                       (1, "guard_crossed")]
    assert not [b for b in PlanningNLP(clutched.first_order(), "robust").structure.blocks
                if b.kind == "crossing"]


@pytest.mark.slow
def test_the_clutched_hopper_is_solved_and_makes_every_switch(clutched):
    """Before the crossing rows: 77 iterations and 501/1000 missed liftoffs (the plan was
    then reported failed).  Now: solved, the crossing row of the liftoff binds, and the
    accurate replay of 1000 samples makes every switch."""
    result = sr.solve(clutched, "robust")
    assert result.status == "solved", result.message
    assert result.iterations <= 30
    (row,) = [c for c in result.constraints if c.kind == "crossing" and c.mode_index == 0]
    beta = result.backoff[(0, "guard_crossed", "crossing")][0]
    assert row.value[0] - row.radius[0] - beta == pytest.approx(0.0, abs=1e-5)   # binds
    mc = sr.monte_carlo(clutched, result, samples=1000, progress=False, max_traces=0).to_json()
    assert sum(mc["failures"].values()) == 0, mc["failures"]
