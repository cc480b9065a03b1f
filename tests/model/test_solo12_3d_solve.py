"""The 3-D touchdown (examples/solo12_3d_touchdown.json: Solo-12, flight → FL → FL+FR) solved
nominally end to end from its hold guess, and the plan replayed on the true hybrid system
(the accurate DOPRI5 replay with event location: an independent integration) at the nominal
parameters.  Several minutes on a loaded 2-core machine: slow."""

from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.slow
def test_the_3d_touchdown_solves_nominally_and_its_plan_replays():
    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.replays import IntegratorOptions, ReplayPlan, replay
    from sqp_robust.solver.api import solve

    model = load_model_file(EXAMPLES / "solo12_3d.py")
    problem = load_problem(EXAMPLES / "solo12_3d_touchdown.json", model=model)
    # 17 iterations: feasible (3.6e-8) at cost 10.78; the step criterion is not met there
    # (docs/notes/2026-12-25-solo12-3d-solve.md)
    result = solve(problem.with_solver(max_iterations=17), "nominal")
    assert result.max_violation <= 1e-6
    assert result.cost < 0.6 * 19.99          # the hold guess's cost: 19.99
    planned = [m.t[0, 0] for m in result.trajectory.modes[1:]]
    out = replay(model, ReplayPlan.from_result(result, problem), problem.p_nominal[None],
                 options=IntegratorOptions())
    # a nominal plan sits on its rows: at p̄ the replay may cross one by a hair (measured:
    # FL's normal impulse at FR's touchdown, −4e-6 N s), never by more
    assert out.failure[0] is None or abs(out.failure_value[0]) < 1e-4
    # RK4 on the plan's grid against DOPRI5 (measured: 4e-6 s and 4.2e-4 s)
    np.testing.assert_allclose(out.switch_times[0], planned, atol=1e-3)
    # the planned RK4 end state against the accurate replay's (measured: 0.033)
    scale = np.maximum(1.0, np.abs(result.trajectory.final_x))
    assert np.max(np.abs(out.final_x[0] - result.trajectory.final_x) / scale) < 5e-2
