"""Planar quadruped (PROBLEMS.md §3): the built-in problem, its initial guess, and both solves.

The two solves take about 3 s (nominal) and 7 s (robust) on one core, so they run in the
default (fast) suite; each is done once per module (fixtures).  The Monte Carlo replay check
needs :mod:`sqp_robust.analysis.montecarlo` and is skipped without it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sqp_robust.problem.loading import load_problem

PROBLEM = "planar_quadruped"
SLIP_CONSTRAINTS = ("front_slip_pos", "front_slip_neg", "rear_slip_pos", "rear_slip_neg")
FORCE_CONSTRAINTS = ("front_Fz", "rear_Fz")
N_POINTS = 10 * (4 + 1)          # intervals × (substeps + 1) sub-step points per mode


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM).first_order()     # the paper's tube (Table II)


@pytest.fixture(scope="module")
def nominal(solved):
    return solved(PROBLEM, "nominal", first_order=True)


@pytest.fixture(scope="module")
def robust(solved):
    return solved(PROBLEM, "robust", first_order=True)


def _robust_flags(problem):
    return {(c.mode, c.name): c.robust for c in problem.constraints}


def _durations(result):
    _, dts = result.inputs_and_dts()
    return [m.intervals * dt for m, dt in zip(result.problem.modes, dts)]


def test_problem_matches_spec(problem):
    model = problem.compiled_model()
    assert problem.mode_names == ("flight", "front_stance", "double_stance")
    assert [m.intervals for m in problem.modes] == [10, 10, 10]
    assert problem.substeps == 4
    np.testing.assert_allclose(problem.p_nominal, [5.0, 0.1, 15.0, 0.2])
    np.testing.assert_allclose(problem.delta_max, [0.2, 0.02, 2.0, 0.02])
    rest = [-3 * math.pi / 4, -math.pi / 4] * 2
    np.testing.assert_allclose(problem.x0, [0, 0.25, 0, *rest, 0.5, 0, -1.0, 0, 0, 0, 0])
    # feet 0.212 m below the hips, 0.038 m above the ground at the initial pose
    c = model.mode("flight").constraints(model.stack(problem.x0, np.zeros(4), problem.p_nominal,
                                                     0.0))
    heights = dict(zip(model.mode("flight").constraint_names, c.value))
    assert heights["front_height"] == pytest.approx(0.25 - 0.3 / math.sqrt(2), abs=1e-12)
    assert heights["rear_height"] == pytest.approx(0.25 - 0.3 / math.sqrt(2), abs=1e-12)
    # every non-guard constraint of a foot in contact is robust; the guard foot's height is not
    flags = _robust_flags(problem)
    assert flags[("flight", "front_height")] is False
    assert flags[("front_stance", "rear_height")] is False
    assert flags[("flight", "rear_height")] is True
    assert all(v for (m, n), v in flags.items() if n.endswith(("_Fz", "_pos", "_neg")))


def test_initial_guess_is_zero_input_touchdown(problem):
    """δt of flight and front stance put the guard foot on the ground under zero input."""
    from sqp_robust.problem.guess import touchdown_times

    t_front, t_rear = touchdown_times(problem.compiled_model(), problem.mode_names,
                                      problem.x0, problem.p_nominal)
    assert t_front == pytest.approx(0.0704172, abs=1e-6)
    assert t_rear == pytest.approx(0.1113141, abs=1e-6)
    flight, front, double = problem.modes
    assert flight.guess_dt == pytest.approx(t_front / 10, abs=1e-7)
    assert front.guess_dt == pytest.approx((t_rear - t_front) / 10, abs=1e-7)
    assert double.guess_dt == 0.04
    assert all(np.all(m.guess_u == 0) for m in problem.modes)


def test_nominal_converges_with_saturated_friction(nominal):
    assert nominal.status == "solved", nominal.message
    assert nominal.iterations <= 20
    assert nominal.cost == pytest.approx(1.104, abs=2e-3)
    flight, front, double = _durations(nominal)
    assert flight == pytest.approx(0.072, abs=2e-3)
    assert front == pytest.approx(0.037, abs=2e-3)
    assert double == pytest.approx(0.42, abs=0.02)
    assert nominal.max_violation <= 1e-6
    by_name = {}
    for c in nominal.constraints:
        assert c.value.size == N_POINTS
        assert c.value.min() >= -1e-6, (c.mode, c.name)
        by_name.setdefault(c.name, []).append(float(c.value.min()))
    # the baseline saturates the friction cones (front in both stance modes, rear in double
    # stance), not F_z ≥ 0
    assert min(by_name["front_slip_pos"]) <= 1e-6
    assert min(by_name["rear_slip_pos"] + by_name["rear_slip_neg"]) <= 1e-6
    assert min(by_name["front_Fz"] + by_name["rear_Fz"]) > 1.0
    # so it sits inside the tubes: the robust margin c − ρ is clearly negative somewhere
    margins = [float((c.value - c.radius).min()) for c in nominal.constraints
               if c.name in SLIP_CONSTRAINTS]
    assert min(margins) < -0.1


def test_robust_keeps_tube_margins(problem, nominal, robust):
    assert robust.status == "solved", robust.message
    assert robust.iterations <= 25
    assert robust.cost == pytest.approx(1.576, abs=3e-3)
    assert robust.cost > nominal.cost
    flight, front, double = _durations(robust)
    assert flight == pytest.approx(0.072, abs=2e-3)
    assert front == pytest.approx(0.037, abs=2e-3)
    assert double == pytest.approx(0.43, abs=0.02)
    flags = _robust_flags(problem)
    active = 0
    for c in robust.constraints:
        assert c.value.size == N_POINTS
        assert np.all(np.isfinite(c.radius)) and np.all(c.radius >= 0)
        if flags[(c.mode, c.name)]:
            margin = c.value - c.radius
            assert margin.min() >= -1e-6, (c.mode, c.name, margin.min())
            active += int(margin.min() <= 1e-6)
        else:
            assert c.value.min() >= -1e-6, (c.mode, c.name)
    # the tubes are binding: several slip constraints sit exactly at c = ρ
    assert active >= 3


def test_result_json_contract(robust):
    data = robust.to_json()
    assert data["status"] == "solved" and data["robust"] is True
    assert [m["name"] for m in data["modes"]] == ["flight", "front_stance", "double_stance"]
    for m in data["modes"]:
        assert len(m["t"]) == 11 and len(m["x"]) == 11 and len(m["u"]) == 10
    for c in data["constraints"]:
        assert len(c["t"]) == len(c["value"]) == len(c["radius"]) == len(c["margin"]) == N_POINTS


def test_monte_carlo_replay(problem, nominal, robust):
    """625 ellipsoid samples (seed 0): the baseline fails in most replays, the robust rarely."""
    montecarlo = pytest.importorskip("sqp_robust.analysis.montecarlo")
    if not hasattr(montecarlo, "monte_carlo"):
        pytest.skip("sqp_robust.analysis.montecarlo has no monte_carlo()")
    base = montecarlo.monte_carlo(problem, nominal.to_json(), samples=625, sampling="ellipsoid",
                                  seed=0, progress=False)
    rob = montecarlo.monte_carlo(problem, robust.to_json(), samples=625, sampling="ellipsoid",
                                 seed=0, progress=False)
    assert base["failed"] >= 0.9 * 625
    slips = base["failures"].get("front_slip", 0) + base["failures"].get("rear_slip", 0)
    assert slips >= 0.9 * base["failed"]
    assert rob["failed"] <= 0.05 * 625


def _accurate_and_fine(problem, result, samples: int, seed: int, take=None):
    """Failed-sample masks of the accurate replay and of an independent fixed-step check
    (the plan-grid RK4 replay of the same input schedule refined to h ≤ 1e-4)."""
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.replays.engine import replay
    from sqp_robust.analysis.sampling import sample_parameters

    model = problem.compiled_model()
    plan = ReplayPlan.from_result(result.to_json(), problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", seed)
    P = P if take is None else P[take]
    fine_plan = plan.refined(1e-4)
    assert max(fine_plan.dts) <= 1e-4
    accurate = replay(model, plan, P, record=False, options=IntegratorOptions())
    fine = replay(model, fine_plan, P, record=False, options=IntegratorOptions("plan"))
    return accurate, fine


def test_accurate_replay_agrees_with_a_fine_fixed_step_check_reduced(problem, robust):
    """Reduced size for `make test`: the first 24 of the 625 seed-0 samples (sample 17 slips),
    every outcome compared."""
    accurate, fine = _accurate_and_fine(problem, robust, 625, 0, take=slice(0, 24))
    assert accurate.failed.any()
    assert abs(int(accurate.failed.sum()) - int(fine.failed.sum())) <= 1
    assert np.sum(accurate.failure != fine.failure) <= 1


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accurate_replay_agrees_with_a_fine_fixed_step_check(problem, robust, seed):
    """625 ellipsoid samples: accurate and fine (h ≤ 1e-4) counts within ±1 sample."""
    accurate, fine = _accurate_and_fine(problem, robust, 625, seed)
    assert abs(int(accurate.failed.sum()) - int(fine.failed.sum())) <= 1
