"""What scripts of 0.1 rely on keeps working, with a warning where it is deprecated; the JSON
contract (schema_version, renamed keys under both names) and the typed round trip of a result."""

import importlib
import json
import warnings

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust._moved import MOVED
from sqp_robust.problem.layout import plan_layout
from sqp_robust.results.solve_result import ALSO_WRITTEN, ALSO_WRITTEN_MODE, SolveResult


@pytest.mark.parametrize("old", sorted(MOVED))
def test_every_old_module_name_resolves_with_a_warning(old):
    name = f"sqp_robust.{old}"
    importlib.sys.modules.pop(name, None)
    with pytest.warns(DeprecationWarning, match=f"{name} is deprecated since sqp-robust 0.2"):
        module = importlib.import_module(name)
    public = [n for t in module.__targets__ for n in dir(importlib.import_module(t))
              if not n.startswith("_")]
    assert public and all(getattr(module, n) is not None for n in public[:20])


def test_an_old_module_gives_the_same_objects():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from sqp_robust.hybrid_sim import ReplayPlan, replay
        from sqp_robust.sqp import solve
    assert replay is sr.replay and ReplayPlan is sr.ReplayPlan and solve is sr.solve


def test_a_name_that_never_existed_is_an_attribute_error():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import sqp_robust.nlp as old
    with pytest.raises(AttributeError, match="moved to"):
        old.no_such_name          # noqa: B018


def test_switch_times_is_the_deprecated_name_of_mode_boundaries():
    layout = plan_layout(sr.load_problem("slip_hopper"))
    dts = np.array([0.01, 0.05])
    with pytest.warns(DeprecationWarning, match="mode_boundaries"):
        old = layout.switch_times(dts)
    np.testing.assert_array_equal(old, layout.mode_boundaries(dts))
    assert old.tolist() == [0.0, 0.15, 0.9]


@pytest.fixture(scope="module")
def slip_robust(solved):
    return solved("slip_hopper", "robust")


def test_the_result_json_carries_its_schema_and_both_names(slip_robust):
    data = json.loads(json.dumps(slip_robust.to_json(), allow_nan=False))
    assert data["schema_version"] == "0.2"
    for new, old in ALSO_WRITTEN.items():
        assert data[old] == data[new]
    for mode in data["modes"]:
        for new, old in ALSO_WRITTEN_MODE.items():
            assert mode[old] == mode[new]
    assert all(c["mode_index"] in (0, 1) for c in data["constraints"] + data["check_points"])


def test_a_result_reads_back_as_it_was_without_re_simulating(slip_robust, monkeypatch):
    import sqp_robust.simulation.planned as planned

    def forbidden(*args, **kwargs):
        raise AssertionError("from_json simulated the plan")

    monkeypatch.setattr(planned, "simulate_plan", forbidden)
    back = SolveResult.from_json(json.loads(json.dumps(slip_robust.to_json())))
    np.testing.assert_array_equal(back.z, slip_robust.z)
    assert back.cost == slip_robust.cost and back.formulation == "robust"
    kinds = sorted({c.kind for c in back.constraints})
    assert kinds == sorted({c.kind for c in slip_robust.constraints})
    for a, b in zip(back.constraints, slip_robust.constraints):
        assert (a.mode_index, a.name, a.kind) == (b.mode_index, b.name, b.kind)
        np.testing.assert_array_equal(a.value, b.value)
    for a, b in zip(back.trajectory.modes, slip_robust.trajectory.modes):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.theta, b.theta)
    assert back.trajectory.modes[0].x_z is None            # what a file records, no tangents
    if slip_robust.backoff is not None:         # β of every row block the plan has
        rows = {(c.mode_index, c.name, c.kind) for c in slip_robust.constraints}
        assert set(back.backoff) == rows & set(slip_robust.backoff)
        for key in back.backoff:
            np.testing.assert_array_equal(back.backoff[key], slip_robust.backoff[key])
    assert back.to_json() == slip_robust.to_json() | {"history": back.to_json()["history"]}


def test_an_old_result_file_reads_under_its_old_names(slip_robust):
    data = slip_robust.to_json()
    for new in ALSO_WRITTEN:
        data.pop(new)
    for mode in data["modes"]:
        for new in ALSO_WRITTEN_MODE:
            mode.pop(new)
    back = SolveResult.from_json(data)
    assert back.formulation == "robust"
    np.testing.assert_array_equal(back.trajectory.modes[1].theta,
                                  slip_robust.trajectory.modes[1].theta)


def test_the_model_file_is_a_field_of_the_result(slip_robust):
    from dataclasses import replace

    tagged = replace(slip_robust, model_file="/x/model.py", model_code_sha1="abc")
    data = tagged.to_json()
    assert data["model_file"] == "/x/model.py" and data["model_code_sha1"] == "abc"
    back = SolveResult.from_json(data)
    assert (back.model_file, back.model_code_sha1) == ("/x/model.py", "abc")
    assert "model_file" not in slip_robust.to_json()


def test_the_sensitivity_report_keeps_p_nominal():
    report = sr.sensitivity_report("bouncing_ball", [[0.8, 0.95, -0.02]]).to_json()
    assert report["schema_version"] == "0.2"
    assert report["p_nominal"] == report["parameters"]["nominal"]
