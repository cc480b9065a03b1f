"""With Δ = 0 the robust and the nominal formulation are one problem.

The continuous-time checks (rows at check points between the RK4 sub-step points) belong to
both formulations: the nominal one imposes them untightened, c ≥ 0.  With a zero uncertainty
set every radius, every event-timing window and the second-order back-off vanish, so the
contact-robust plan is the nominal plan.
"""

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.solver import evaluate_plan


def _without_uncertainty(name: str) -> sr.Problem:
    data = sr.load_problem(name).to_json()
    data["parameters"]["delta_max"] = [0.0] * len(data["parameters"]["delta_max"])
    return sr.load_problem(data)


@pytest.mark.parametrize("name", ["slip_hopper", "planar_quadruped"])
def test_robust_with_zero_uncertainty_is_the_nominal_plan(name):
    problem = _without_uncertainty(name)
    assert problem.tube_options.between_points and problem.tube_options.event_timing
    nominal, robust = sr.solve(problem, "nominal"), sr.solve(problem, "robust")
    assert nominal.status == robust.status == "solved"
    assert robust.cost == pytest.approx(nominal.cost, rel=1e-9, abs=0.0)
    assert np.max(np.abs(np.asarray(robust.z) - np.asarray(nominal.z))) < 1e-5
    assert not [e for e in robust.refinement if e.get("applied")]   # β = 0: nothing imposed
    assert "back-off imposed" not in robust.message


def test_the_nominal_plan_holds_its_constraints_between_its_points(solved):
    """The nominal plan of the paper's tube (rows at the sub-step points only) dips below
    zero between its points; the nominal plan of the default tube does not."""
    def lowest_between(result):
        values = evaluate_plan("slip_hopper", "nominal", result.z)
        between = [c for c in values.constraints if c.kind == "between"]
        assert between
        return min(float(c.value.min()) for c in between)

    assert lowest_between(solved("slip_hopper", "nominal", first_order=True)) < -1e-3
    assert lowest_between(solved("slip_hopper", "nominal")) > -1e-6
