"""Every field of the analysis reports round-trips through its JSON: a Monte Carlo run and a
verify report read back are the run and the report (as tests/interface/test_result_json.py checks for
SolveResult)."""

import dataclasses
import json
import math

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.analysis.montecarlo import MonteCarloResult
from sqp_robust.analysis.verify_report import VerifyResult


def _same(a, b, where: str) -> None:
    """a == b, field by field for dataclasses, element by element for containers; NaN == NaN."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{k}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def slip(solved):
    return solved("slip_hopper", "nominal")


def test_every_field_of_a_monte_carlo_run_round_trips(slip):
    run = sr.monte_carlo(slip.problem, slip, samples=40, seed=3, progress=False,
                         max_traces=2)
    assert run.failed > 0 and run.summary.traces          # a table and traces to carry
    back = MonteCarloResult.from_json(json.loads(json.dumps(run.to_json())))
    for f in dataclasses.fields(MonteCarloResult):
        _same(getattr(run, f.name), getattr(back, f.name), f.name)
    assert back.to_json() == json.loads(json.dumps(run.to_json()))


def test_every_field_of_a_verify_report_round_trips(slip):
    report = sr.verify(slip.problem, slip, budget=60)
    back = VerifyResult.from_json(json.loads(json.dumps(report.to_json())))
    for f in dataclasses.fields(VerifyResult):
        _same(getattr(report, f.name), getattr(back, f.name), f.name)


def test_every_field_of_a_sensitivity_report_round_trips():
    from sqp_robust.analysis.prediction import SensitivityReport

    report = sr.sensitivity_report("bouncing_ball", [[0.8, 0.95, -0.02]])
    text = json.dumps(report.to_json())                     # plain JSON
    again = SensitivityReport.from_json(json.loads(text))
    for field in dataclasses.fields(SensitivityReport):
        assert getattr(again, field.name) == getattr(report, field.name), field.name
    assert again.to_json() == json.loads(text)
    assert report["perturbations"] is not None and report.data["kind"] == "sensitivity"
    with pytest.raises(ValueError, match="missing Pi"):
        SensitivityReport.from_json({k: v for k, v in report.to_json().items() if k != "Pi"})
