"""The pieces of the surface cases, in-process: the two-file commit, deferred signals, the scheduler's
address, a warm start within bounds, the resampled guess of ``--set modes[i].intervals``."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from sqp_robust.analysis.sweep import SweepError, resample_guess, set_field
from sqp_robust.cli.sweep import parse_numbers
from sqp_robust.cli.errors import Terminated
from sqp_robust.cli.signals import Interrupts, signals
from sqp_robust.common.file_group import write_files_together
from sqp_robust.common.scheduler import SchedulerError, scheduler_address
from sqp_robust.problem.description import ProblemError
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.solver.globalisation import InitOutOfBounds, check_init_within_bounds

OLD = b"old\n"


def pair(tmp_path):
    files = [tmp_path / "sweep.json", tmp_path / "sweep.png"]
    for f in files:
        f.write_bytes(OLD)
    return files


def contents(files):
    return [f.read_bytes() for f in files]


def test_both_files_are_replaced_and_nothing_is_left(tmp_path):
    files = pair(tmp_path)
    write_files_together([(str(files[0]), b"table"), (str(files[1]), b"figure")])
    assert contents(files) == [b"table", b"figure"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.json", "sweep.png"]


@pytest.mark.parametrize("failing", [1, 2])
def test_a_failed_rename_replaces_neither(tmp_path, monkeypatch, failing):
    files = pair(tmp_path)
    replace, calls = os.replace, []

    def flaky(src, dst, *args, **kwargs):
        calls.append(dst)
        if len(calls) == failing:
            raise OSError(28, "No space left on device")
        return replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(OSError):
        write_files_together([(str(files[0]), b"table"), (str(files[1]), b"figure")])
    monkeypatch.undo()
    assert contents(files) == [OLD, OLD]          # the first one restored from its backup
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.json", "sweep.png"]


def test_a_failed_stage_replaces_neither_and_a_new_file_is_not_created(tmp_path):
    files = pair(tmp_path)
    files[1].chmod(0o444)                          # refused when staged
    with pytest.raises(ValueError, match="read-only"):
        write_files_together([(str(tmp_path / "new.json"), b"x"), (str(files[0]), b"table"),
                              (str(files[1]), b"figure")])
    assert contents(files) == [OLD, OLD] and not (tmp_path / "new.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.json", "sweep.png"]


def test_a_signal_inside_the_commit_waits_for_its_end(tmp_path):
    """SIGTERM between the two renames: both are done, then it is raised (Terminated)."""
    files = pair(tmp_path)
    replace = os.replace

    def replace_then_term(src, dst, *args, **kwargs):
        replace(src, dst, *args, **kwargs)
        if str(dst).endswith("sweep.json"):
            os.kill(os.getpid(), signal.SIGTERM)

    with signals() as interrupts:
        os.replace = replace_then_term
        try:
            with pytest.raises(Terminated):
                write_files_together([(str(files[0]), b"table"), (str(files[1]), b"figure")],
                                     critical=interrupts.deferred)
        finally:
            os.replace = replace
    assert contents(files) == [b"table", b"figure"]


def test_deferred_is_transparent_without_a_signal():
    interrupts = Interrupts()
    with interrupts.deferred():
        assert not interrupts.armed
    assert interrupts.armed and interrupts.late is None


@pytest.mark.parametrize("text, message", [
    ("", "empty address"), ("localhost", "has no port"), ("not a url", "is not an address"),
    ("foo://host:1", "unknown protocol 'foo'"), ("tcp://host:0", "port must be"),
    ("tcp://host:99999", "port must be"), ("tcp://host:http", "port must be"),
    ("inproc://x", "inproc"), ("tcp://:8786", "has no port")])
def test_malformed_scheduler_addresses(text, message):
    with pytest.raises(SchedulerError, match=message):
        scheduler_address(text)


def test_wellformed_scheduler_addresses():
    assert scheduler_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    assert scheduler_address("tls://[::1]:8786") == "tls://[::1]:8786"


def test_a_warm_start_is_checked_against_the_problems_bounds():
    problem = load_problem("slip_hopper")
    from sqp_robust.problem.layout import initial_guess, plan_layout

    z = initial_guess(problem)
    check_init_within_bounds(problem, z)                    # the problem's own guess fits
    layout = plan_layout(problem)
    for index, value, field in ((layout.dt_index(0), 0.07, "init.modes[0].dt"),
                                (layout.dt_index(1), np.nan, "init.modes[1].dt"),
                                (layout.input_index(1, 0).start, 1e6, "init.modes[1].u"),
                                (layout.input_index(0, 3).start, -np.inf, "init.modes[0].u")):
        bad = z.copy()
        bad[index] = value
        with pytest.raises(InitOutOfBounds) as info:
            check_init_within_bounds(problem, bad)
        assert info.value.field == field and isinstance(info.value, ProblemError)
    hi = problem.modes[0].dt_bounds[1]
    within = z.copy()
    within[layout.dt_index(0)] = hi * (1 + 1e-4)            # the QP's tolerance: accepted
    check_init_within_bounds(problem, within)


def test_resampling_the_guess_keeps_the_inputs_and_the_mode_duration():
    mode = {"intervals": 3, "initial_guess": {"u": [[1.0], [2.0], [3.0]], "dt": 0.03}}
    resample_guess(mode, 3, 6)
    assert mode["initial_guess"]["u"] == [[1.0], [1.0], [2.0], [2.0], [3.0], [3.0]]
    assert mode["initial_guess"]["dt"] * 6 == pytest.approx(0.09)
    resample_guess(mode, 6, 2)               # midpoints 1/4 and 3/4 of the mode
    assert mode["initial_guess"]["u"] == [[1.0], [3.0]]
    assert mode["initial_guess"]["dt"] * 2 == pytest.approx(0.09)


def test_set_intervals_gives_a_valid_problem_of_that_size():
    data = load_problem("slip_hopper").to_json()
    guess = data["modes"][0]["initial_guess"]
    guessed, duration = [row[0] for row in guess["u"]], len(guess["u"]) * guess["dt"]
    set_field(data, "modes[0].intervals", 16)
    spec = problem_from_dict(data).modes[0]
    assert spec.intervals == 16 and spec.guess_u.shape == (16, 1)
    assert 16 * spec.guess_dt == pytest.approx(duration)
    assert set(spec.guess_u[:, 0]) <= set(guessed)


def test_a_value_given_twice_is_refused():
    with pytest.raises(SweepError, match="given twice"):
        parse_numbers("1,2,1", "--scale")
