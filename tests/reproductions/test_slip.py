"""SLIP hopper (PROBLEMS.md §2): the robust SQP reproducing Table I, and its derivatives."""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.problem.layout import initial_guess


@pytest.fixture(scope="module")
def problem():
    return sr.load_problem("slip_hopper").first_order()     # the paper's tube (Table I)


@pytest.fixture(scope="module")
def plans(solved):
    return {mode: solved("slip_hopper", mode, first_order=True) for mode in ("nominal", "robust")}


@pytest.mark.parametrize("mode", ["nominal", "robust", "zero_order"])
def test_nlp_jacobians_match_finite_differences(problem, mode):
    """∂J/∂z (residuals), guards and the tightened constraints c − ρ (with ∂ρ/∂z); for
    zero_order, c − ρ̄ with ρ̄ frozen at the linearisation point, as its QP models it."""
    nlp = PlanningNLP(problem, mode)
    z = initial_guess(problem) + np.random.default_rng(1).normal(0, 0.01, nlp.layout.n_z)
    z[-2:] = [0.014, 0.045]
    ev = nlp.evaluate(z, linearise=True)
    frozen = ev.radii if mode == "zero_order" else None

    def stacked(zz):
        e = nlp.evaluate(zz, frozen_radii=frozen)
        return np.concatenate([e.residual, e.guards, e.tightened])

    fd = np.stack([(stacked(z + h) - stacked(z - h)) / (2e-6)
                   for h in np.eye(z.size) * 1e-6], axis=1)
    analytic = np.vstack([ev.residual_z, ev.guards_z, ev.tightened_z])
    np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-5)
    if mode == "zero_order":      # the frozen radii differ from the true ones away from z
        moved = nlp.evaluate(z + 0.01 * np.sign(fd[-1]))
        assert not np.allclose(moved.tightened, stacked(z + 0.01 * np.sign(fd[-1]))[-moved.tightened.size:])


def test_baseline_plan_saturates_and_fails_most_replays(problem, plans):
    res = plans["nominal"]
    assert res.status == "solved"
    values = {c.name: c.value for c in res.constraints}
    assert abs(values["z"].min()) < 1e-3 and abs(values["F_z"].min()) < 1e-3
    assert res.cost == pytest.approx(21.19, abs=0.05)        # reference implementation: 21.19
    mc = sr.monte_carlo(problem, res.to_json(), samples=100, seed=0, progress=False)
    assert mc["failed"] >= 50
    assert mc["failures"]["body_ground_contact"] > 0 and mc["failures"]["foot_liftoff"] > 0


def test_robust_plan_keeps_tube_margins_and_survives_replays(problem, plans):
    res = plans["robust"]
    assert res.status == "solved"
    for c in res.constraints:
        assert np.all(c.value - c.radius >= -1e-6), c.name
    assert res.cost == pytest.approx(31.69, abs=0.05)        # reference implementation: 31.69
    inputs, dts = res.inputs_and_dts()
    assert dts[1] == pytest.approx(0.05)                     # stance at its upper bound
    for seed in (0, 1, 2):
        mc = sr.monte_carlo(problem, res.to_json(), samples=100, seed=seed, progress=False)
        assert mc["failed"] <= 3, (seed, mc["failures"])
        assert mc["coverage"] > 0.9


def test_box_tubes_against_box_sampling(problem):
    boxed = sr.problem.problem_from_dict({**problem.to_json(), "tube": "box"})
    res = sr.solve(boxed, "robust")
    assert res.status == "solved"
    ellipsoid_cost = 31.69
    assert res.cost > ellipsoid_cost                         # the box contains the ellipsoid
    mc = sr.monte_carlo(boxed, res.to_json(), samples=100, sampling="box", seed=0,
                        progress=False)
    assert mc["failed"] <= 3, mc["failures"]
