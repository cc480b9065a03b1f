"""The progress log says why its iteration numbers restart: one header line per stage; the
callback list (``callbacks=[...]``) gives every callable every record, the 0.2 ``callback=``
still works with a warning."""

import io

import pytest

import sqp_robust as sr
from sqp_robust.solver.progress import IterationLog, progress_line
from sqp_robust.solver.records import IterationRecord, StageRecord


def _slip_from_a_poor_guess():
    data = sr.load_problem("slip_hopper").to_json()
    data["modes"][1]["initial_guess"]["u"] = [100.0]
    return sr.load_problem(data)


def test_every_restart_of_the_iteration_count_follows_a_stage_header():
    out = io.StringIO()
    result = sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
                      callbacks=[progress_line("slip", out)])
    lines = out.getvalue().splitlines()
    headers = [i for i, line in enumerate(lines) if " — " in line]
    assert "continuation: the nominal plan first (strategy continuation)" in lines[0]
    assert any("continuation: uncertainty scale s = 1 (warm-started from the nominal plan)"
               in lines[i] for i in headers)
    iterations = [(i, int(line.split(" it ")[1].split(":")[0])) for i, line in
                  enumerate(lines) if " it " in line]
    for (i, n), (j, m) in zip(iterations, iterations[1:]):
        if m <= n:                                  # the count restarted: a header between
            assert any(i < h < j for h in headers), lines[i:j + 1]
    assert len(iterations) == result.iterations
    assert "[continuation: nominal" in result.message


def test_the_back_off_imposed_inside_the_iteration_is_announced_and_summarised():
    out = io.StringIO()
    result = sr.solve("slip_hopper", "robust", callbacks=[IterationLog(out)])
    text = out.getvalue()
    assert "— second-order back-off (β imposed at iteration" in text
    at = [e["iteration"] for e in result.backoff_rounds if e.get("applied")]
    assert at and f"second-order back-off imposed at iteration {at[0]}" in result.message
    assert text.count(" cost ") == 1              # the count goes on: no second table header


def test_every_callable_of_the_list_sees_every_record_in_order():
    seen, also = [], []
    result = sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
                      callbacks=[seen.append, also.append])
    assert seen == also
    kinds = [type(r) for r in seen]
    assert set(kinds) == {IterationRecord, StageRecord} and kinds[0] is StageRecord
    assert seen[0].name == "continuation: the nominal plan first"
    assert kinds.count(IterationRecord) == result.iterations


def test_a_plain_function_callback_of_0_2_warns_and_still_sees_iteration_records_only():
    seen = []
    with pytest.warns(DeprecationWarning, match="callback= is deprecated"):
        sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
                 callback=seen.append)
    assert seen and all(isinstance(r, IterationRecord) for r in seen)


def test_a_0_2_callback_with_a_stage_method_warns_and_still_hears_the_stages():
    class Old:
        def __init__(self):
            self.stages, self.records = [], []

        def __call__(self, record):
            self.records.append(record)

        def stage(self, record):
            self.stages.append(record.name)

    old = Old()
    with pytest.warns(DeprecationWarning, match="callback= is deprecated"):
        sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation", callback=old)
    assert old.stages[0] == "continuation: the nominal plan first"
    assert old.records and all(isinstance(r, IterationRecord) for r in old.records)


def test_a_callback_that_is_not_callable_is_refused():
    with pytest.raises(TypeError, match="not callable"):
        sr.solve("slip_hopper", "nominal", callbacks=[42])


def test_back_off_updates_are_one_line_each_and_do_not_restart_the_table():
    import dataclasses
    from pathlib import Path

    from sqp_robust.problem.description import TubeOptions

    variant = Path(__file__).parents[1] / "data" / "variants" / "slip_N30_guess.json"
    problem = sr.load_problem(str(variant))
    problem = dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())
    out = io.StringIO()
    result = sr.solve(problem, "robust", callbacks=[IterationLog(out)])
    text = out.getvalue()
    imposed = [e["iteration"] for e in result.backoff_rounds if e.get("applied")]
    assert len(imposed) > 2                          # this walk updates β many times
    assert text.count("— second-order back-off (") == 1
    assert text.count("— second-order back-off updated (") == len(imposed) - 1
    assert text.count(" cost ") == 1                 # the iteration count never restarted
    assert (f"imposed at iteration {imposed[0]}, updated at {len(imposed) - 1} later "
            f"iterations (the last {imposed[-1]})") in result.message


def test_the_table_header_is_printed_again_when_a_stage_restarts_the_count():
    out = io.StringIO()
    sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
             callbacks=[IterationLog(out)])
    text = out.getvalue()
    assert text.count("— continuation: ") == 2     # the nominal plan, then s = 1
    assert text.count(" cost ") == 2               # one table header per SQP run
