"""``solver.stop: "kkt"`` (issue 33): the QP's KKT measure, its identity with the Lagrangian's
gradient, the stop on synthetic steps, and a solve that ends by it."""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.problem import load_problem
from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver.sqp import SQPSolver
from sqp_robust.solver.termination import KKT_TOLERANCE, kkt_converged, kkt_measure
from tests.solver.test_multi_secant import first_order_slip_step


class _Direction:
    """The parts of a Direction that kkt_measure reads."""

    def __init__(self, d, H, g, restoration=False):
        self.d, self.hessian, self.gradient = np.asarray(d, float), H, np.asarray(g, float)
        self.restoration = restoration


def test_the_measure_is_the_models_dual_infeasibility_and_complementarity():
    """max(½dᵀHd, |gᵀd + dᵀHd|) on a hand-made step."""
    H = np.diag([2.0, 4.0])
    d, g = np.array([1e-3, -2e-3]), np.array([0.5, 0.1])
    curvature = 2.0 * 1e-6 + 4.0 * 4e-6
    assert kkt_measure(_Direction(d, H, g)) == pytest.approx(
        max(0.5 * curvature, abs(0.5e-3 - 0.2e-3 + curvature)), rel=1e-12)


@pytest.mark.parametrize("stop, scale, restoration, expected", [
    ("kkt", 1e-6, False, True),       # measure ~1e-12: converged
    ("kkt", 1e-2, False, False),      # measure ~1e-4: not
    ("kkt", 1e-6, True, False),       # a restoration step's model is not the cost's
    ("step", 1e-6, False, False),     # the default never stops on the measure
])
def test_the_stop_on_synthetic_steps(stop, scale, restoration, expected):
    H = np.eye(3)
    d = scale * np.array([1.0, -1.0, 0.5])
    g = -H @ d                                       # an unconstrained QP's step
    options = SolverOptions(stop=stop)
    assert kkt_converged(_Direction(d, H, g, restoration), options) is expected
    assert (kkt_measure(_Direction(d, H, g)) <= KKT_TOLERANCE) is (scale < 1e-3)


def test_the_qp_step_satisfies_the_kkt_identity_behind_the_measure():
    """At a QP step of the first-order SLIP near its plan, g − A_eqᵀλ_eq − A_inᵀλ_in + H d
    vanishes on the variables off their step bounds (the QP's stationarity): so ∇L at the
    iterate with the QP's multipliers is −H d there, and ½dᵀHd its H⁻¹-norm."""
    *_, step = first_order_slip_step(perturbation=1e-4)
    assert step.qp.ok and step.qp.dual_in.max() > 0
    residual = (step.gradient - step.A_eq.T @ step.qp.dual_eq - step.A_in.T @ step.qp.dual_in
                + step.hessian @ step.d)
    free = (step.d > step.d_lower + 1e-9) & (step.d < step.d_upper - 1e-9)
    assert free.sum() >= 0.25 * free.size              # something to check
    scale = np.abs(step.gradient).max() + np.abs(step.hessian @ step.d).max()
    assert np.abs(residual[free]).max() <= 1e-6 * scale


def test_a_solve_stopped_by_it_ends_next_to_the_step_tests_plan():
    """The contact-robust SLIP with ``stop: "kkt"``: solved, in no more iterations than the
    step test, its cost equal to 1e-7 (relative) and its plan within 1e-3 (scaled by the
    variables' ranges) of the step test's."""
    problem = load_problem("slip_hopper")
    step_plan = sr.solve(problem, "robust")
    kkt_plan = sr.solve(problem.with_solver(stop="kkt"), "robust")
    assert step_plan.status == kkt_plan.status == "solved"
    assert kkt_plan.iterations <= step_plan.iterations
    assert kkt_plan.cost == pytest.approx(step_plan.cost, rel=1e-7)
    solver = SQPSolver(problem, "robust")
    span = np.maximum(1.0, np.minimum(solver.upper - solver.lower, 1e3))
    assert np.abs((kkt_plan.z - step_plan.z) / span).max() < 1e-3


def test_an_unknown_stop_is_refused_naming_the_field():
    data = load_problem("slip_hopper").to_json()
    data["solver"] = {"stop": "soon"}
    with pytest.raises(ValueError, match="solver.stop"):
        load_problem(data)


def test_the_stop_round_trips_through_a_problem_file():
    data = load_problem("slip_hopper").with_solver(stop="kkt").to_json()
    assert load_problem(data).solver.stop == "kkt"
