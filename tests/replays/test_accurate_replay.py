"""The accurate replay (sqp_robust.replays.engine, integrator "accurate") and the Monte Carlo
statistics and chunking of sqp_robust.analysis.montecarlo."""

import json
import pickle

import numpy as np
import pytest
import sympy as sp
from scipy.stats import binom

from sqp_robust.replays import dopri5 as dopri5
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.replays.engine import replay
from sqp_robust.model import ExplicitDynamics, Mode, Transition, make_model
from sqp_robust.analysis.chunks import ChunkSummary, chunk_tasks, run_chunk
from sqp_robust.analysis.model_ref import ModelRef
from sqp_robust.analysis.montecarlo import MonteCarloResult, monte_carlo
from sqp_robust.analysis.statistics import certification_samples, clopper_pearson, upper_bound
from sqp_robust.problem.loading import load_problem
from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.model.usermodel import compile_model

ACCURATE = IntegratorOptions()
PLAN = IntegratorOptions("plan")


# ---------------------------------------------------------------------------------------
# a constructed violation strictly between two plan points

def _coast_model():
    """ẏ = v, v̇ = u − 9.81 p; constraint height = y ≥ 0; guard y − 1 (never reached)."""
    y, v, u, p = sp.symbols("y v u p")
    rhs = ExplicitDynamics(sp.Matrix([v, u - 9.81 * p]))
    return compile_model(make_model(
        "coast", states=[y, v], inputs=[u], parameters=[p], nominal_parameters=[1.0],
        modes=[Mode("coast", rhs, (("height", y),)), Mode("after", rhs, (("height", y),))],
        transitions=[Transition("coast", "after", guard=1.0 - y)]))


def _dip_plan(y_min=-1e-6, dt=0.045):
    """y(t) = y0 + v0 t + a t²/2 with its minimum y_min at t* = 0.2 s, between grid points."""
    v0, a = -1.0, 4.99995
    y0 = y_min + v0 ** 2 / (2 * a)
    u = np.full((10, 1), a + 9.81)
    plan = ReplayPlan(("coast",), (10,), (dt,), (u,), [y0, v0], substeps=4,
                      checks=(("coast", "height", "ground"),))
    t_star = -v0 / a
    return plan, t_star, t_star - np.sqrt(max(-2 * y_min / a, 0.0))


def test_a_dip_between_plan_points_is_missed_by_the_plan_grid_and_caught_by_the_accurate_replay():
    model = _coast_model()
    plan, t_star, t_cross = _dip_plan()
    grid = plan.grid
    k = np.searchsorted(grid, t_star)
    assert grid[k - 1] < t_cross < t_star < grid[k]         # strictly between two plan points
    on_grid = replay(model, plan, [[1.0]], options=PLAN)
    assert not on_grid.failed[0]                              # the plan's own replay misses it
    assert on_grid.modes[0].constraints[0].min() > 0
    accurate = replay(model, plan, [[1.0]], options=ACCURATE)
    assert accurate.failure[0] == "ground"
    assert abs(accurate.failure_time[0] - t_cross) < 1e-9    # at its first crossing
    assert accurate.failure_constraint[0] == "height" and accurate.failure_mode[0] == 0
    assert abs(accurate.failure_value[0]) < 1e-9
    # the same dip with fewer monitor points, and no dip at all (y_min > 0): no false alarm
    few = replay(model, plan, [[1.0]], options=IntegratorOptions(monitor_points=2))
    assert few.failure[0] == "ground" and abs(few.failure_time[0] - t_cross) < 1e-9
    clear, _, _ = _dip_plan(y_min=1e-6)
    assert not replay(model, clear, [[1.0]], options=ACCURATE).failed[0]


def test_margins_are_the_closed_form_minimum_between_plan_points():
    """y(t) = y0 + v0 t + (u − 9.81 p) t²/2: its minimum over the horizon is
    y0 − v0²/(2 a(p)) at t* = −v0/a(p), between plan points; the replay's margin is that
    minimum (negative where the sample fails: it is followed past its failure).  (This model
    has no compiled kernels, so the NumPy loop runs; tests/model/test_kernels.py compares the
    compiled loop's margins with it.)"""
    model = _coast_model()
    plan, _, _ = _dip_plan(y_min=-1e-6)
    p = np.array([[0.99995], [1.0], [1.00002], [1.0001]])
    rep = replay(model, plan, p, record=False, options=ACCURATE, margins=True)
    y0, (v0,) = plan.x0[0], plan.x0[1:]
    a = plan.inputs[0][0, 0] - 9.81 * p[:, 0]
    np.testing.assert_allclose(rep.margins[:, 0], y0 - v0 ** 2 / (2 * a), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rep.margin_times[:, 0], -v0 / a, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(rep.failed, rep.margins[:, 0] < 0)
    assert rep.failed.tolist() == [False, True, True, True]
    assert np.all(rep.contact_margin == np.inf)                 # one planned mode: no contact


@pytest.mark.parametrize("horizon", [0.45, 0.55])
def test_contact_margin_is_the_time_left_after_the_contact_or_still_needed(horizon):
    """y = 0.5 + t reaches the guard 1 − y = 0 at τ = 0.5 s: the contact margin is
    T_end − τ when it touches down within the horizon, −(τ − T_end) when it misses."""
    model = _coast_model()
    n = 10
    plan = ReplayPlan(("coast", "after"), (n, n), (0.25 / n, (horizon - 0.25) / n),
                      (np.full((n, 1), 9.81), np.full((n, 1), 9.81)), [0.5, 1.0], substeps=4,
                      checks=(("coast", "height", "ground"),))
    rep = replay(model, plan, [[1.0]], record=False, options=ACCURATE, margins=True)
    assert rep.failed[0] == (horizon < 0.5)
    assert abs(rep.contact_margin[0] - (horizon - 0.5)) < 1e-9
    assert abs(rep.margins[0, 0] - 0.5) < 1e-12                  # y is smallest at t = 0


def test_dopri5_is_fifth_order_and_its_dense_output_fourth():
    field = lambda x, t: np.stack([x[:, 1], -x[:, 0]], axis=1)  # noqa: E731 (harmonic)
    x0 = np.array([[1.0, 0.0]] * 2)
    h = np.array([0.2, 0.1])
    x1, err, K = dopri5.step(field, x0, np.zeros(2), h, field(x0, 0))
    local = np.abs(x1[:, 0] - np.cos(h))
    assert 40 < local[0] / local[1] < 90                     # ~2⁶: local error O(h⁶)
    mid = dopri5.dense_state(x0, dopri5.dense_coefficients(K, h), np.full(2, 0.5))
    dense = np.abs(mid[:, 0] - np.cos(h / 2))
    assert 15 < dense[0] / dense[1] < 70                     # O(h⁵) local
    assert np.all(np.abs(err).max(axis=1) > local / 100)


# ---------------------------------------------------------------------------------------
# statistics

def test_clopper_pearson_against_known_values():
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and abs(hi - (1 - 0.025 ** 0.1)) < 1e-12          # 0.30850
    lo, hi = clopper_pearson(10, 10)
    assert hi == 1.0 and abs(lo - 0.025 ** 0.1) < 1e-12
    lo, hi = clopper_pearson(5, 10)
    assert abs(lo - 0.187086) < 1e-6 and abs(hi - 0.812914) < 1e-6     # tables
    lo, hi = clopper_pearson(12, 625)          # the defining binomial tail equations
    assert lo < 12 / 625 < hi
    assert abs(binom.sf(11, 625, lo) - 0.025) < 1e-9 and abs(binom.cdf(12, 625, hi) - 0.025) < 1e-9
    assert certification_samples(1e-3) == 2995 and certification_samples(1e-4) == 29956
    n = certification_samples(0.01)
    assert upper_bound(0, n) <= 0.01 < upper_bound(0, n - 1)


# ---------------------------------------------------------------------------------------
# chunks, every failure kept, the JSON

def _slip_nominal_result():
    import sqp_robust as sr

    return sr.solve(load_problem("slip_hopper"), "nominal").to_json()


@pytest.fixture(scope="module")
def slip_nominal():
    return _slip_nominal_result()


def _without_timings(d: dict) -> dict:
    d = dict(d)
    d.pop("time_s")
    return d


def test_monte_carlo_is_the_same_for_any_chunking_and_keeps_every_failure(slip_nominal):
    runs = [monte_carlo("slip_hopper", slip_nominal, samples=1000, seed=1, progress=False,
                        chunk_size=size) for size in (1000, 333)]
    a, b = (json.dumps(_without_timings(r.to_json()), sort_keys=True) for r in runs)
    assert a == b
    mc = runs[1].to_json()
    assert mc["failed"] > 900 and mc["integrator"]["integrator"] == "accurate"
    table = mc["failure_samples"]
    assert len(table["index"]) == mc["failed"] == sum(mc["failures"].values())
    assert table["index"] == sorted(table["index"]) and len(set(table["index"])) == mc["failed"]
    assert set(table["mode"]) == {"stance"} and set(table["constraint"]) == {"z", "F_z"}
    assert len(mc["trials"]) == mc["traces"] == 100
    assert mc["self_check"]["agree"] and mc["self_check"]["samples"] == 200 + (1000 - mc["failed"])
    lo, hi = mc["failure_probability"]["ci95"]
    assert lo < mc["failure_rate"] < hi
    back = MonteCarloResult.from_json(json.loads(json.dumps(mc)))
    assert json.dumps(back.to_json(), sort_keys=True) == json.dumps(mc, sort_keys=True)


def test_run_chunk_is_picklable_and_merging_is_associative(slip_nominal):
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(slip_nominal, problem)
    P = sample_parameters(problem.p_nominal, problem.delta_max, 90, "box", seed=2)
    tasks = chunk_tasks(ModelRef.of(model), plan, P, None, ACCURATE, traces=5, chunk_size=30)
    shipped = pickle.loads(pickle.dumps(tasks))
    assert shipped[0].model.compiled is None and shipped[1].offset == 30
    parts = [run_chunk(t) for t in shipped]
    left = parts[0].merge(parts[1]).merge(parts[2])
    right = parts[0].merge(parts[1].merge(parts[2]))
    whole = run_chunk(chunk_tasks(ModelRef.of(model), plan, P, None, ACCURATE, 5, {}, 90)[0])
    for s in (left, right):
        assert isinstance(s, ChunkSummary) and s.counts == whole.counts
        np.testing.assert_array_equal(s.failures.index, whole.failures.index)
        np.testing.assert_array_equal(s.failures.time, whole.failures.time)
        assert len(s.traces) == 5


def test_certify_picks_the_sample_count_and_reports_it():
    import sqp_robust as sr

    res = sr.solve(load_problem("slip_hopper"), "robust").to_json()
    mc = monte_carlo("slip_hopper", res, certify=0.02, progress=False, self_check=False)
    assert mc.samples == certification_samples(0.02) == 149
    assert mc.certify == {"target": 0.02, "confidence": 0.95, "samples": 149,
                          "upper_bound": upper_bound(mc.failed, 149),
                          "shown": mc.failed == 0}


def test_the_midpoint_tube_is_the_first_order_tube_of_the_true_system_between_points(
        slip_nominal):
    """Values and radii at the sub-step midpoints against central differences (in p) of the
    accurate replay recorded there (eqs. 6–7: ρ = ‖Π_c D‖₂), away from the switch."""
    from sqp_robust.analysis.coverage import coverage_counts, midpoint_tube

    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    plan = ReplayPlan.from_result(slip_nominal, problem)
    between = midpoint_tube(problem, plan)
    tight = IntegratorOptions(rtol=1e-11, atol=1e-12)
    p_n, h = problem.p_nominal, 1e-5
    P = np.concatenate([p_n[None], p_n + h * np.eye(2), p_n - h * np.eye(2)])
    rep = replay(model, plan, P, options=tight, midpoints=True)
    stance = rep.midpoints[1]
    far = np.abs(stance.t - plan.mode_starts[1]) > 2 * plan.dts[1]
    assert stance.in_mode[:, far].all()
    for j, name in enumerate(stance.constraint_names):
        value, radius = (a.reshape(stance.t.shape) for a in between["stance"][name])
        c = stance.constraints[..., j]
        np.testing.assert_allclose(value[far], c[0][far], rtol=1e-4, atol=1e-6)   # RK4 error
        pi_c = np.stack([(c[1 + k] - c[3 + k]) / (2 * h) for k in range(2)], axis=-1)
        rho_fd = np.linalg.norm(pi_c * problem.delta_max, axis=-1)
        np.testing.assert_allclose(radius[far], rho_fd[far], rtol=1e-3, atol=1e-6)
    inside, total = coverage_counts(rep, between, records=rep.midpoints)
    assert total > 0 and inside == total        # the nominal replay is inside its tube


# ---------------------------------------------------------------------------------------
# the guard arming rule

def _toss_model():
    """A ball tossed from below a ledge: guard y − 0.1 is < 0 on entry, > 0, then crosses."""
    y, v, u, p = sp.symbols("y v u p")
    rhs = ExplicitDynamics(sp.Matrix([v, u - 9.81 * p]))
    return compile_model(make_model(
        "toss", states=[y, v], inputs=[u], parameters=[p], nominal_parameters=[1.0],
        modes=[Mode("up", rhs, (("height", y),)), Mode("down", rhs, (("height", y),))],
        transitions=[Transition("up", "down", guard=y - 0.1)]))


@pytest.mark.parametrize("options", [ACCURATE, PLAN], ids=["accurate", "plan"])
def test_a_guard_negative_on_entry_fires_only_after_it_has_been_positive(options):
    model = _toss_model()
    zero = np.zeros((10, 1))
    plan = ReplayPlan(("up", "down"), (10, 10), (0.04, 0.02), (zero, zero), [0.05, 2.0],
                      substeps=4)
    p = np.array([[1.0], [1.1]])
    rep = replay(model, plan, p, options=options)
    g = 9.81 * p[:, 0]
    # y(t) = 0.05 + 2t − g t²/2 = 0.1: the later root is the crossing from above
    t_fall = (2 + np.sqrt(4 - 2 * g * 0.05)) / g
    np.testing.assert_allclose(rep.switch_times[:, 0], t_fall, atol=1e-9)
    assert not rep.failed.any() and np.all(rep.final_mode == 1)


def test_first_crossing_finds_a_dip_before_a_sampled_crossing():
    """f = ((θ − 0.31)² − 1e-4)(0.8 − θ): a dip below zero on (0.30, 0.32), narrower than
    the monitor spacing 0.125, before the sampled crossing at 0.8; the first crossing is 0.30."""
    from sqp_robust.replays.events import first_crossing as _first_crossing

    def f(theta):
        return ((theta - 0.31) ** 2 - 1e-4) * (0.8 - theta)

    thetas = np.linspace(0.0, 1.0, 9)
    values = f(thetas)[None]
    assert (values[0, :7] > 0).all()                       # no sampled value in the dip
    theta = _first_crossing(values, thetas, np.zeros(1, dtype=int), lambda v: v < 0,
                            lambda rows, th: f(th), np.full(1, 1e-13))
    assert abs(theta[0] - 0.30) < 1e-10
    rising = _first_crossing(f(thetas)[None] + 1.0, thetas, np.zeros(1, dtype=int),
                             lambda v: v < 0, lambda rows, th: f(th) + 1.0, np.full(1, 1e-13))
    assert np.isinf(rising[0])
