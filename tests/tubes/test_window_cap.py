"""A liftoff window wider than the plan integrates (issue 33, the jumping leg): capped and
flagged instead of NaN rows (tubes/window_cap.py), and a non-finite row named
(tubes/nonfinite.py) instead of the QP's bare ``non_finite_data``.

The plan is the nominal solve's of examples/jumping_leg.json on main 3437f91
(tests/data/jumping_leg_nominal_plan.json): ġ = −530 N/s at the liftoff but
‖g_θ D‖ = 1.6 kN, so ρ_τ = 2.97 s for a 0.42 s push; on main the window's ante rows and the
guard-crossing row are NaN there (64 RK4 sub-steps of up to 0.09 s, the plan's 0.0104 s).
"""

import json
from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.tubes import event_windows, guard_crossing
from sqp_robust.tubes.continuous import switch_time_tube
from sqp_robust.tubes.nonfinite import NonFiniteRowError
from sqp_robust.tubes.window_cap import window_cap

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow            # the model's code generation and robust evaluations


@pytest.fixture(scope="module")
def leg():
    from sqp_robust.compiled.usermodel import load_model_file

    model = load_model_file(ROOT / "examples" / "jumping_leg.py")
    problem = sr.load_problem(str(ROOT / "examples" / "jumping_leg.json"), model=model)
    z = np.array(json.loads((ROOT / "tests" / "data" / "jumping_leg_nominal_plan.json"
                             ).read_text())["z"])
    return problem, sr.PlanningNLP(problem, "robust"), z


def _rows(values, kind):
    return {c.name: c for c in values.constraints if c.kind == kind}


def test_wide_window_rows_are_finite_capped_and_violated(leg):
    problem, nlp, z = leg
    values = nlp.evaluate(z, nlp.feedback_gains(z), linearise=True)
    assert np.all(np.isfinite(values.tightened)) and np.all(np.isfinite(values.tightened_z))
    traj = values.trajectory
    _, rho_tau, _, _ = switch_time_tube(nlp.model, traj, 0, nlp.uncertainty)
    cap = window_cap(traj, 0)
    assert rho_tau > 2.9 and cap < 0.1 * rho_tau          # the case: a capped window
    tau = traj.modes[0].t[-1, -1]
    phi = np.asarray(problem.tube_options.window_fractions)
    np.testing.assert_allclose(_rows(values, "ante")["slip_pos"].t, tau + phi * cap, rtol=1e-12)
    np.testing.assert_allclose(_rows(values, "post")["foot_height"].t, tau - phi * cap,
                               rtol=1e-12)
    crossed = _rows(values, "crossing")["guard_crossed"]
    kappa = guard_crossing.WINDOW_FACTOR
    np.testing.assert_allclose(crossed.value, [kappa * (cap - rho_tau)], rtol=1e-12)
    assert crossed.value[0] < -5.0 and crossed.radius[0] == 0.0     # violated: not solved
    # the transversality row is finite and violated too (ρ_ġ ≫ −ġ)
    rate = _rows(values, "transversality")["guard_rate"]
    assert rate.value[0] - rate.radius[0] < -1e5


def test_window_deficit_derivative_against_central_differences(leg):
    """∂/∂z of the deficit κ(ρ_cap − ρ_τ) (−κ ∂ρ_τ/∂z, eq. 15's second order) against central
    differences of ρ_τ along random directions (the step's ρ_cap held: it is constant in z
    but for δt, which the directions leave alone)."""
    problem, nlp, z = leg
    values = nlp.evaluate(z, nlp.feedback_gains(z), linearise=True)
    row_z = _rows(values, "crossing")["guard_crossed"].value_z[0]
    n_in = nlp.layout.n_inputs
    rng = np.random.default_rng(3)

    def rho_at(zz):
        traj = sr.simulate_plan(nlp.model, nlp.layout, problem.x0, problem.p_nominal, zz,
                                sensitivity=nlp.sensitivity)
        return switch_time_tube(nlp.model, traj, 0, nlp.uncertainty)[1]

    for _ in range(2):
        d = np.zeros_like(z)
        d[:n_in] = rng.standard_normal(n_in)
        h = 1e-5
        fd = -guard_crossing.WINDOW_FACTOR * (rho_at(z + h * d) - rho_at(z - h * d)) / (2 * h)
        np.testing.assert_allclose(row_z @ d, fd, rtol=1e-4, atol=1e-6 * abs(fd))


def test_uncapped_non_finite_row_is_named(leg, monkeypatch):
    """With the cap switched off the rows stay NaN: the evaluation raises one line naming
    the row, the mode, the times, the switch's ġ, ρ_τ and window, and the sub-steps."""
    _, nlp, z = leg
    monkeypatch.setattr(event_windows, "window_cap", lambda traj, j: np.inf)
    monkeypatch.setattr(guard_crossing, "window_cap", lambda traj, j: np.inf)
    with pytest.raises(NonFiniteRowError) as info:
        nlp.evaluate(z, nlp.feedback_gains(z), linearise=True)
    text = str(info.value)
    assert "\n" not in text
    for part in ("ante row 'slip_pos' of mode 'push'", "push → flight switch",
                 "ρ_τ = 2.97 s", "ġ = -530", "64 RK4 sub-steps", "not robust"):
        assert part in text, (part, text)
