"""The built-in quadruped in MuJoCo against the project's dynamics (skipped without
the ``mujoco`` package, the ``validate`` extra)."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sqp_robust.analysis import mujoco_replay as mr  # noqa: E402
from sqp_robust.models import planar_quadruped as pq  # noqa: E402
from tests.model.test_impact_impulse import (IMPACT_ONLY, _plan_with_zero_guards,  # noqa: E402
                                       _quadruped_with)


def test_flight_accelerations_match_the_model():
    """MuJoCo's q̈ (its knee coordinate κ = β − α mapped back) against the model's at random
    states, inputs and parameters: equal up to the legs' 1e-9 kg."""
    rng = np.random.default_rng(4)
    n = 30
    x = np.array(pq.Q0 + pq.QDOT0) + np.concatenate(
        [rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-1.0, 1.0, (n, 7))], axis=1)
    u = rng.uniform(-2.0, 2.0, (n, 4))
    p = np.array(pq.NOMINAL_PARAMETERS) * (1 + rng.uniform(-0.3, 0.3, (n, 4)))
    assert mr.flight_acceleration_error(x, u, p) < 1e-7


def test_state_round_trip_and_touchdown_time_and_impact_slip():
    """A plan with zero guards: MuJoCo's front touchdown within 1e-4 s of the project's
    accurate replay; the guess's impacts leave their impulse cone (the NLP's impact rows are
    negative, tests/model/test_impact_impulse.py), and MuJoCo with Coulomb impacts reports a slip."""
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.replays.plan import ReplayPlan

    x = np.array(pq.Q0 + pq.QDOT0) + 0.1
    mj, data = mr.load()
    mr.set_state(data, x)
    np.testing.assert_allclose(mr.state_of(data), x, atol=1e-14)
    problem = _quadruped_with(IMPACT_ONLY)
    plan = ReplayPlan.from_decision(problem, plan_layout(problem), _plan_with_zero_guards(problem))
    errors = mr.switch_times_error(plan)
    assert abs(errors[0]) < 1e-4
    rep = mr.replay_in_mujoco(plan, problem.p_nominal[None], check_every=50)
    assert rep.failure[0] is not None and rep.failure[0].endswith("slip"), rep.failure
