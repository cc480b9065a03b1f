"""What the command line prints for a person: a summary instead of
JSON on a terminal (pipes keep the JSON), ``-q``, the list's descriptions, the Monte Carlo
failure labels on the summary line, the sensitivity report by parameter name and by switch
window."""

import json
import os
import pty
import subprocess
import sys

import numpy as np
import pytest

from sqp_robust.cli import output
from sqp_robust.cli.main import main

CLI = [sys.executable, "-m", "sqp_robust"]


def _run_on_a_terminal(*args, timeout=300):
    """The command with stdout on a pseudo-terminal (stderr a pipe): (stdout text, stderr)."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(CLI + list(args), stdout=follower, stderr=subprocess.PIPE,
                            text=True)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 65536)
        except OSError:          # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    _, err = proc.communicate(timeout=timeout)
    os.close(leader)
    return proc.returncode, b"".join(chunks).decode("utf-8", "replace"), err


def test_solve_on_a_terminal_prints_a_summary_and_how_to_get_the_json():
    code, out, err = _run_on_a_terminal("solve", "slip_hopper", "--formulation", "nominal", "-q")
    assert code == 0, err
    assert "{" not in out and '"status"' not in out
    assert "plan: flight 15 × " in out and "stance 15 × " in out
    assert "smallest constraint value: stance z " in out and " m, stance F_z " in out
    assert "is not printed on a terminal: --out FILE writes it, --out - prints it" in out
    assert err.strip().startswith("slip_hopper [nominal]: solved")


def test_solve_into_a_pipe_writes_the_json():
    proc = subprocess.run(CLI + ["solve", "slip_hopper", "--formulation", "nominal", "-q"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["status"] == "solved"


def test_out_dash_prints_the_json_even_on_a_terminal(monkeypatch, capsys):
    monkeypatch.setattr(output, "stdout_is_terminal", lambda: True)
    assert main(["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["cost"] > 0
    assert main(["solve", "slip_hopper", "--formulation", "nominal", "-q"]) == 0
    assert capsys.readouterr().out.startswith("plan: flight")


@pytest.mark.parametrize("to_file", [False, True], ids=["stdout", "out"])
def test_quiet_keeps_only_the_outcome_line(tmp_path, monkeypatch, capsys, to_file):
    """-q: no progress lines; the one-line outcome stays, with --out and without it."""
    monkeypatch.setattr(output, "stdout_is_terminal", lambda: False)
    out = ["--out", str(tmp_path / "r.json")] if to_file else []
    assert main(["solve", "slip_hopper", "--formulation", "nominal", "-q", *out]) == 0
    quiet = capsys.readouterr().err.splitlines()
    assert len(quiet) == 1 and quiet[0].startswith("slip_hopper [nominal]: solved — ")
    assert main(["solve", "slip_hopper", "--formulation", "nominal", *out]) == 0
    loud = capsys.readouterr().err.splitlines()
    assert len(loud) > 1 and loud[-1].startswith("slip_hopper [nominal]: solved — ")
    assert any(" it " in line for line in loud[:-1])


def test_list_describes_models_and_problems(capsys):
    from sqp_robust.problem.loading import PROBLEM_DIR

    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for path in PROBLEM_DIR.glob("*.json"):
        description = json.loads(path.read_text())["description"]
        (line,) = [ln for ln in lines if ln.split()[:2] == ["problem", path.stem]]
        assert line.endswith(description)


def test_montecarlo_summary_line_names_every_failure_label_with_its_count(tmp_path, capsys):
    result = tmp_path / "r.json"
    report = tmp_path / "mc.json"
    assert main(["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", str(result)]) == 0
    capsys.readouterr()
    assert main(["montecarlo", str(result), "--samples", "40", "-q", "--out", str(report)]) == 0
    line = capsys.readouterr().err.strip().splitlines()[-1]
    counts = {k: v for k, v in json.loads(report.read_text())["failures"].items() if v}
    assert len(counts) == 2                       # body_ground_contact and foot_liftoff
    ordered = sorted(counts.items(), key=lambda kv: -kv[1])
    labels = ", ".join(f"{k} {v}" for k, v in ordered)
    assert line.startswith(f"slip_hopper: {sum(counts.values())}/40 failed ({labels}); ")


def test_failure_text_lists_labels_most_frequent_first():
    from sqp_robust.analysis.montecarlo import failure_text

    counts = {"bottom_out": 154, "overload": 535, "missed_touchdown": 0}
    assert failure_text(689, 1000, counts) == "689/1000 failed (overload 535, bottom_out 154)"
    assert failure_text(0, 1000, {"overload": 0}) == "0/1000 failed"


def test_sensitivity_names_parameters_and_separates_the_switch_windows(tmp_path, capsys):
    path = tmp_path / "s.json"
    assert main(["sensitivity", "bouncing_ball", "--perturb", "0.8,0.95,-0.02",
                 "--out", str(path)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("p = (force_scale 0.8, restitution 0.95, surface_height -0.02): ")
    data = json.loads(path.read_text())
    assert data["parameters"]["names"] == ["force_scale", "restitution", "surface_height"]
    (pert,) = data["perturbations"]
    a, p3 = 0.8 * 10.0, -0.02                 # closed form: τ̄ = √(2 (0.5 − p₃) / (p₁ F))
    tau_true = np.sqrt(2 * (0.5 - p3) / a)
    (tau_pred,) = pert["switch_times_predicted"]
    assert abs(pert["switch_times_true"][0] - tau_true) < 1e-9
    (mismatch,) = pert["switch_mismatch"]
    np.testing.assert_allclose(mismatch, [tau_pred, tau_true], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pert["switch_windows"][0], [np.sqrt(0.1), tau_true], atol=1e-9)
    away = pert["max_error_away_from_switch_by_state"]
    near = pert["max_error_near_switch_by_state"]
    gap = pert["max_error_switch_mismatch_by_state"]
    for name in ("x", "xdot"):      # away from the switch the two predictions are one
        assert away[name]["first_order"] == away[name]["extended"] < 0.05
    # near it on the truth's side the extended prediction is on the right branch
    assert near["x"]["extended"] < near["x"]["first_order"] / 10
    assert near["xdot"]["extended"] < near["xdot"]["first_order"] / 10
    # between the predicted and the true switch it differs by the velocity jump (1 + p₂) a τ̄
    jump = (1 + 0.95) * a * tau_true
    assert jump <= gap["xdot"]["extended"] <= jump + a * (tau_true - tau_pred) + 1e-6
    assert "between the predicted and the true switch (6.4 ms" in err
