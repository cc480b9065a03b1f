"""A result read back from its JSON is the result: every field of SolveResult round-trips."""

from dataclasses import fields, replace

import numpy as np
import pytest

from sqp_robust.problem import ProblemError
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.tubes.scenarios import Scenario


def _refined(solved):
    """The contact-robust SLIP plan as a scenario-refined plan would carry it."""
    robust = solved("slip_hopper", "robust")
    scenario = Scenario(np.array([1.08, 93.0]), "stance", "F_z", 0.25)
    rounds = ({"round": 0, "verdict": "falsified", "worst_margin": -0.5, "replays": 10},)
    return replace(robust, scenarios=(scenario,), scenario_rounds=rounds,
                   model_file=None)


def test_every_field_round_trips_through_json(solved):
    result = _refined(solved)
    data = result.to_json()
    back = SolveResult.from_json(data)
    assert back.to_json() == data                  # written again, the same JSON
    for f in fields(SolveResult):
        mine, theirs = getattr(result, f.name), getattr(back, f.name)
        if f.name == "problem":
            assert theirs.to_json() == mine.to_json()
        elif f.name == "trajectory":                # what the file records: x at every point
            for a, b in zip(mine.modes, theirs.modes):
                np.testing.assert_allclose(a.x, b.x, rtol=0, atol=0)
        elif f.name == "history":                   # records as their JSON
            assert [dict(h) for h in theirs] == [h.to_json() for h in mine]
        elif f.name == "constraints":
            assert [(c.mode, c.name, c.kind) for c in theirs] == \
                [(c.mode, c.name, c.kind) for c in mine]
            for a, b in zip(mine, theirs):
                np.testing.assert_allclose(a.value, b.value, rtol=0, atol=0)
                np.testing.assert_allclose(a.radius, b.radius, rtol=0, atol=0)
        elif f.name == "scenarios":
            assert [s.to_json() for s in theirs] == [s.to_json() for s in mine]
        elif f.name in ("backoff", "backoff_upper"):
            assert set(theirs) == set(mine)
            for key in mine:
                np.testing.assert_array_equal(theirs[key], mine[key])
        elif isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(theirs, mine)
        else:
            assert theirs == mine, f.name


@pytest.mark.parametrize("entry, field", [
    ({"theta": [1.0], "mode": "stance", "constraint": "F_z"}, "scenarios[0].theta"),
    ({"theta": [1.0, "x"], "mode": "stance", "constraint": "F_z"}, "scenarios[0]"),
    ({"theta": [1.0, 90.0], "mode": "stance", "constraint": "Fz"}, "scenarios[0].constraint"),
    ({"mode": "stance", "constraint": "F_z"}, "scenarios[0]"),
    ({"theta": [1.0, 90.0], "mode": "stance", "constraint": "F_z", "offset": float("nan")},
     "scenarios[0].offset"),
])
def test_a_malformed_scenario_is_refused_naming_its_field(solved, entry, field):
    data = _refined(solved).to_json()
    data["scenarios"] = [entry]
    with pytest.raises(ProblemError) as err:
        SolveResult.from_json(data)
    assert err.value.field == field
