"""Nothing a user owns is destroyed — output paths, special files, streams, signals,
limits.

``test_hostile_path_case`` runs every case of ``tests/hostile_cases.py`` through a real process
(exit code, one stderr line with the expected text, every pre-existing file byte-identical, no
traceback).  The other tests check the pieces in-process: the write path of
``sqp_robust.common.io``, the truthful interrupt report, the size limits and ``--force``.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import sys
from pathlib import Path

import pytest

import hostile_cases
import sqp_robust
from sqp_robust import cli
from sqp_robust.common import io as sio, limits
from sqp_robust.problem.loading import builtin_problems, load_problem
from hostile_cases import PRECIOUS
from cli_runner import run


@pytest.fixture(scope="module")
def context():
    ctx = hostile_cases.Context(sys.executable)
    yield ctx
    for path in ctx.root.rglob("*"):            # locked directories of permission cases
        if path.is_dir() and not path.is_symlink():
            path.chmod(0o755)
    shutil.rmtree(ctx.root, ignore_errors=True)


@pytest.mark.parametrize("name", list(hostile_cases.CASES))
def test_hostile_path_case(name, context, tmp_path):
    _, code, expected = hostile_cases.CASES[name]
    outcome = hostile_cases.run_case(name, context, tmp_path)
    if outcome.code is None and outcome.notes[:1] and outcome.notes[0].startswith("skipped"):
        pytest.skip(outcome.notes[0])
    stderr = outcome.stderr
    assert "Traceback" not in stderr, stderr
    assert outcome.code == code, (outcome.code, stderr)
    assert not outcome.damage, outcome.damage
    lines = stderr.strip().splitlines()
    if code == cli.EXIT_BAD_INPUT:          # one error line (after progress lines, if any)
        assert [line for line in lines if " error: " in line] == lines[-1:], stderr
        assert lines[-1].startswith("sqp-robust") and expected in lines[-1], lines[-1]
    elif expected:
        assert expected in lines[-1], stderr
    assert not [p.name for p in tmp_path.rglob(".*.tmp")], "a temporary file was left"


# ---------------------------------------------------------------------------------------
# the write path (sqp_robust.common.io)

def test_check_output_path_refuses_what_it_must(tmp_path):
    keep = tmp_path / "keep.json"
    keep.write_bytes(PRECIOUS)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    (tmp_path / "link.json").symlink_to("keep.json")
    cases = {f"{keep}/": "ends with '/'", str(tmp_path): "is a directory",
             str(fifo): "is a FIFO", str(tmp_path / "link.json"): "is a symbolic link",
             str(tmp_path / ("x" * 256)): "is 256 bytes long", "": "empty file name",
             str(tmp_path / "no" / "r.json"): "does not exist",
             str(keep / "x.json"): "not a directory"}
    for path, message in cases.items():
        with pytest.raises(sio.OutputPathError, match=None) as info:
            sio.check_output_path(path)
        assert message in str(info.value), (path, str(info.value))
    with pytest.raises(sio.OutputPathError, match="is also the input PROBLEM"):
        sio.check_output_path(tmp_path / "link.json", [("PROBLEM", keep)], follow_symlinks=True)
    assert sio.check_output_path(tmp_path / "link.json", follow_symlinks=True) == str(keep)
    assert keep.read_bytes() == PRECIOUS


def test_package_files_are_refused_and_the_package_is_found():
    directories = sio.package_directories()
    package = Path(sqp_robust.__file__).resolve().parent
    assert package in directories
    for name in builtin_problems():
        with pytest.raises(sio.OutputPathError, match="inside the installed sqp_robust package"):
            sio.check_output_path(package / "problems" / f"{name}.json")
    generated = Path(sqp_robust.__file__).resolve().parents[1] / "models"
    if generated in directories:
        with pytest.raises(sio.OutputPathError):
            sio.check_output_path(generated / "new.json")


def test_temporary_name_fits_the_name_limit(tmp_path, monkeypatch):
    name = "r" * (sio.name_limit(tmp_path) - 5) + ".json"
    seen = []
    real = sio.os.replace

    def spy(src, dst):
        seen.append(os.path.basename(src))
        real(src, dst)

    monkeypatch.setattr(sio.os, "replace", spy)
    sio.write_text_atomic(tmp_path / name, "{}\n")
    assert (tmp_path / name).read_text() == "{}\n"
    assert len(os.fsencode(seen[0])) <= sio.name_limit(tmp_path)
    assert sorted(os.listdir(tmp_path)) == [name]


def test_mode_kept_and_umask_honoured(tmp_path):
    old = tmp_path / "old.json"
    old.write_bytes(PRECIOUS)
    old.chmod(0o640)
    sio.write_text_atomic(old, "{}\n")
    assert stat.S_IMODE(old.stat().st_mode) == 0o640
    previous = os.umask(0o027)
    try:
        sio.write_text_atomic(tmp_path / "new.json", "{}\n")
    finally:
        os.umask(previous)
    assert stat.S_IMODE((tmp_path / "new.json").stat().st_mode) == 0o640


def test_a_special_file_put_there_meanwhile_is_not_replaced(tmp_path):
    """write_bytes_atomic checks the destination again (the check before the work can be
    minutes old)."""
    out = tmp_path / "r.json"
    os.mkfifo(out)
    with pytest.raises(sio.OutputPathError, match="FIFO"):
        sio.write_text_atomic(out, "{}\n")
    assert stat.S_ISFIFO(os.lstat(out).st_mode)
    assert os.listdir(tmp_path) == ["r.json"]


def test_unreadable_input_is_one_line(tmp_path, monkeypatch):
    real = sio.os.stat

    def denied(path, *args, **kwargs):
        if str(path).endswith("p.json"):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(sio.os, "stat", denied)
    code, _, err = run(["solve", tmp_path / "p.json"])
    assert code == 2 and err.count("\n") == 1 and "Permission denied" in err, err


def test_json_depth_without_recursion():
    deep = []
    for _ in range(100000):
        deep = [deep]
    assert sio.json_depth({"a": [1, {"b": []}]}) == 4
    assert sio.json_depth(deep) == sio.MAX_JSON_DEPTH + 1        # stops past the limit


# ---------------------------------------------------------------------------------------
# signals and streams (in-process)

def test_success_message_only_after_the_rename(monkeypatch, tmp_path):
    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sio.os, "replace", full)
    code, _, err = run(["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out",
                        tmp_path / "r.json"])
    assert code == 2 and err.count("\n") == 1 and "solved" not in err, err


def test_dash_is_stdout_in_process(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(["solve", "slip_hopper", "--formulation", "nominal", "--out", "-"])
    assert code == 0 and json.loads(stdout)["status"] == "solved", err
    assert not (tmp_path / "-").exists()


def test_signal_handlers_are_restored():
    import signal

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    run(["list"])
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


# ---------------------------------------------------------------------------------------
# limits

def test_every_builtin_problem_is_within_the_solve_limit():
    for name in builtin_problems():
        problem = load_problem(name)
        for formulation in ("nominal", "robust", "zero_order"):
            work, _ = limits.solve_work(problem, formulation)
            assert work < limits.MAX_SOLVE_WORK / 5, (name, formulation, work)
            limits.check_solve_size(problem, formulation)


def test_solve_work_counts_the_sensitivity_directions():
    problem = load_problem("slip_hopper")
    nominal, _ = limits.solve_work(problem, "nominal")
    robust, text = limits.solve_work(problem, "robust")
    assert robust == 3 * nominal == 5 * 30 * 2 * 3 * 32    # points·n_x·(1 + n_p)·n_z
    assert "3 sensitivity directions" in text


def test_force_skips_the_solve_limit(monkeypatch, tmp_path):
    import sqp_robust.solver.api as sqp

    data = load_problem("slip_hopper").to_json()
    data["substeps"] = 1000
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    code, _, err = run(["solve", path])
    assert code == 2 and "the plan is large" in err and "--force" in err
    reached = []

    def stop(*args, **kwargs):
        reached.append(True)
        raise KeyboardInterrupt

    monkeypatch.setattr(sqp, "solve", stop)
    code, _, err = run(["solve", path, "--force"])
    assert reached and code == 130, err


def test_plot_limits_and_force(monkeypatch, tmp_path, context):
    from sqp_robust import plotting

    result = json.loads(context.result().read_text())
    first = result["constraints"][0]
    result["constraints"] = [dict(first, name=f"c{i}") for i in range(limits.MAX_PLOT_PANELS)]
    path = tmp_path / "r.json"
    path.write_text(json.dumps(result))
    assert limits.plot_size([result], []) == (limits.MAX_PLOT_PANELS + 1,
                                              3 * 40 * len(first["value"]) + 30)
    code, _, err = run(["plot", path, "-o", tmp_path / "f.png"])
    assert code == 2 and "41 panels (limit 40" in err, err
    monkeypatch.setattr(plotting, "render", lambda *a, **k: b"\x89PNG fake")
    code, _, err = run(["plot", path, "-o", tmp_path / "f.png", "--force"])
    assert code == 0 and (tmp_path / "f.png").read_bytes() == b"\x89PNG fake", err
