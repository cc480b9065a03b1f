"""The progress log says why its iteration numbers restart: one header line per stage."""

import io

import sqp_robust as sr
from sqp_robust.solver.progress import IterationLog, progress_line
from sqp_robust.solver.records import IterationRecord


def _slip_from_a_poor_guess():
    data = sr.load_problem("slip_hopper").to_json()
    data["modes"][1]["initial_guess"]["u"] = [100.0]
    return sr.load_problem(data)


def test_every_restart_of_the_iteration_count_follows_a_stage_header():
    out = io.StringIO()
    result = sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
                      callback=progress_line("slip", out))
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
    result = sr.solve("slip_hopper", "robust", callback=IterationLog(out))
    text = out.getvalue()
    assert "— second-order back-off (β imposed at iteration" in text
    at = [e["iteration"] for e in result.refinement if e.get("applied")]
    assert at and f"second-order back-off imposed at iteration {at[0]}" in result.message
    assert text.count(" cost ") == 1              # the count goes on: no second table header


def test_a_plain_function_callback_still_sees_iteration_records_only():
    seen = []
    sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
             callback=seen.append)
    assert seen and all(isinstance(r, IterationRecord) for r in seen)


def test_back_off_updates_are_one_line_each_and_do_not_restart_the_table():
    import dataclasses
    from pathlib import Path

    from sqp_robust.problem.description import TubeOptions

    variant = Path(__file__).parents[1] / "data" / "variants" / "slip_N30_guess.json"
    problem = sr.load_problem(str(variant))
    problem = dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())
    out = io.StringIO()
    result = sr.solve(problem, "robust", callback=IterationLog(out))
    text = out.getvalue()
    imposed = [e["iteration"] for e in result.refinement if e.get("applied")]
    assert len(imposed) > 2                          # this walk updates β many times
    assert text.count("— second-order back-off (") == 1
    assert text.count("— second-order back-off updated (") == len(imposed) - 1
    assert text.count(" cost ") == 1                 # the iteration count never restarted
    assert (f"imposed at iteration {imposed[0]}, updated at {len(imposed) - 1} later "
            f"iterations (the last {imposed[-1]})") in result.message


def test_the_table_header_is_printed_again_when_a_stage_restarts_the_count():
    out = io.StringIO()
    sr.solve(_slip_from_a_poor_guess(), "robust", strategy="continuation",
             callback=IterationLog(out))
    text = out.getvalue()
    assert text.count("— continuation: ") == 2     # the nominal plan, then s = 1
    assert text.count(" cost ") == 2               # one table header per SQP run
