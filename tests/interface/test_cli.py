"""The command-line contract of METHOD.md: outputs, exit codes, and bad input."""

import json

import pytest
from cli_runner import completed as run
from cli_runner import real_process


def test_list_names_models_and_problems():
    out = run("list")
    assert out.returncode == 0
    for name in ("bouncing_ball", "slip_hopper", "planar_quadruped"):
        assert name in out.stdout


def test_the_module_entry_point_runs_in_a_real_process():
    out = real_process("list")
    assert out.returncode == 0 and "slip_hopper" in out.stdout
    bad = real_process("solve", "no_such_problem")
    assert bad.returncode == 2 and len(bad.stderr.splitlines()) == 1 and "Traceback" not in bad.stderr


def test_solve_writes_the_result_contract(tmp_path):
    path = tmp_path / "r.json"
    out = run("solve", "slip_hopper", "--formulation", "nominal", "--out", str(path))
    assert out.returncode == 0, out.stderr
    data = json.loads(path.read_text())
    for key in ("status", "problem", "robust", "cost", "iterations", "solve_time_s",
                "parameters", "modes", "constraints"):
        assert key in data
    assert data["robust"] is False and data["status"] == "solved"
    assert set(data["parameters"]) >= {"names", "nominal", "delta_max"}
    for mode in data["modes"]:
        assert len(mode["t"]) == len(mode["x"]) == len(mode["u"]) + 1
    for c in data["constraints"]:
        assert len(c["t"]) == len(c["value"]) == len(c["radius"]) == len(c["margin"]) == 15 * 5
    mc_path = tmp_path / "mc.json"
    mc = run("montecarlo", str(path), "--samples", "20", "--out", str(mc_path), "--quiet")
    assert mc.returncode == 0, mc.stderr
    report = json.loads(mc_path.read_text())
    for key in ("samples", "sampling", "seed", "failures", "failed", "failure_rate",
                "coverage", "time_s"):
        assert key in report
    png = tmp_path / "f.png"
    assert run("plot", str(path), "--montecarlo", str(mc_path), "-o", str(png)).returncode == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_non_converged_solve_still_writes_its_result(tmp_path):
    path = tmp_path / "r.json"
    out = run("solve", "slip_hopper", "--max-iterations", "1", "--out", str(path))
    assert out.returncode == 1
    assert json.loads(path.read_text())["status"] == "max_iterations"


def test_sensitivity_reports_the_fig2_comparison(tmp_path):
    path = tmp_path / "s.json"
    out = run("sensitivity", "bouncing_ball", "--perturb", "0.8,0.95,-0.02",
              "--perturb", "1.2,1.05,0.02", "--out", str(path))
    assert out.returncode == 0, out.stderr
    data = json.loads(path.read_text())
    assert {"t", "x_nominal", "Pi", "perturbations"} <= set(data)
    for pert in data["perturbations"]:
        assert {"p", "x_true", "x_first_order", "x_extended"} <= set(pert)
        # the paper's Fig. 2 point: the extended prediction is far better near the impact
        assert pert["max_error_extended"] <= pert["max_error_first_order"] / 5
        # summaries for every state, named (not state 0 only)
        assert pert["max_error_state"] == "x"
        by_state = pert["max_error_by_state"]
        assert list(by_state) == data["states"]
        assert [e["first_order"] for e in by_state.values()] == \
            pert["max_error_first_order_per_state"]
        assert by_state["x"]["first_order"] == pert["max_error_first_order"]
    assert out.stderr.count("max error first-order / extended prediction:") == 2
    assert out.stderr.count("  away from the switch: x ") == 2 and ", xdot " in out.stderr


def _bad_problem(tmp_path, mutate):
    from sqp_robust.problem.loading import load_problem

    data = load_problem("slip_hopper").to_json()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return str(path)


BAD_INPUTS = {
    "missing file": (lambda tmp: ["solve", str(tmp / "nope.json")], "file not found"),
    "invalid json": (lambda tmp: ["solve", _write(tmp, "{not json")], "not valid JSON"),
    "unknown model": (lambda tmp: ["sensitivity", _bad_problem(
        tmp, lambda d: d.update(model="hopper"))], "unknown model"),
    "unknown problem": (lambda tmp: ["solve", "no_such_problem"], "no built-in problem"),
    "perturbation length": (lambda tmp: ["sensitivity", "bouncing_ball", "--perturb", "1,1"],
                            "expected 3"),
    "non-finite perturbation": (lambda tmp: ["sensitivity", "bouncing_ball", "--perturb",
                                             "1,nan,0"], "finite"),
    "x0 length": (lambda tmp: ["solve", _bad_problem(tmp, lambda d: d.update(x0=[0.5, 0, 1]))],
                  "x0: has 3 values; model slip_hopper has 2 states (z, zdot)"),
    "unknown key": (lambda tmp: ["solve", _bad_problem(tmp, lambda d: d.update(substep=2))],
                    "did you mean 'substeps'"),
    "unknown constraint": (lambda tmp: ["solve", _bad_problem(
        tmp, lambda d: d["constraints"][0].update(name="Fz"))], "did you mean 'F_z'"),
    "negative N": (lambda tmp: ["solve", _bad_problem(
        tmp, lambda d: d["modes"][0].update(intervals=-3))], "intervals: must be at least 1"),
    "dt bounds reversed": (lambda tmp: ["solve", _bad_problem(
        tmp, lambda d: d["modes"][1].update(dt_bounds=[0.05, 0.002]))], "exceeds upper bound"),
    "negative delta": (lambda tmp: ["solve", _bad_problem(
        tmp, lambda d: d["parameters"].update(delta_max=[-0.1, 10]))], "non-negative"),
    "no transition": (lambda tmp: ["solve", _bad_problem(
        tmp, lambda d: d["modes"].reverse())], "no transition stance -> flight"),
}


def _write(tmp, text):
    path = tmp / "x.json"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_gives_one_clear_line_and_keeps_existing_output(tmp_path, case):
    make_args, expected = BAD_INPUTS[case]
    existing = tmp_path / "out.json"
    existing.write_text("precious")
    out = run(*make_args(tmp_path), "--out", str(existing))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert expected in lines[0], lines[0]
    assert existing.read_text() == "precious"


def test_infeasible_problem_reports_infeasible_and_writes_result(tmp_path):
    def too_short_flight(d):
        d["modes"][0]["dt_bounds"] = [0.002, 0.003]       # touchdown out of reach
        d["modes"][0]["initial_guess"]["dt"] = 0.003

    path = tmp_path / "r.json"
    out = run("solve", _bad_problem(tmp_path, too_short_flight), "--out", str(path))
    assert out.returncode == 1
    assert json.loads(path.read_text())["status"] == "infeasible"


def test_montecarlo_accurate_and_plan_replays_statistics_and_certify(tmp_path):
    path = tmp_path / "r.json"
    assert run("solve", "slip_hopper", "--formulation", "robust", "--out", str(path)).returncode == 0
    runs = {}
    for integrator in ("accurate", "plan"):
        mc_path = tmp_path / f"mc_{integrator}.json"
        out = run("montecarlo", str(path), "--certify", "0.05", "--integrator", integrator,
                  "--traces", "3", "--out", str(mc_path))
        assert out.returncode == 0, out.stderr
        runs[integrator] = report = json.loads(mc_path.read_text())
        assert report["samples"] == 59 and report["integrator"]["integrator"] == integrator
        assert report["certify"]["shown"] == (report["failed"] == 0)
        assert "p_fail ≤ 0.05 at 95 % confidence" in out.stderr
        assert len(report["trials"]) == report["traces"] == 3
        assert report["failure_probability"]["ci95"][0] == 0.0
    assert runs["accurate"]["integrator"]["rtol"] == 1e-8
    assert runs["accurate"]["self_check"]["agree"] and runs["plan"]["self_check"] is None
    assert runs["accurate"]["coverage_between"] > 0.9 and runs["plan"]["coverage_between"] is None
    bad = run("montecarlo", str(path), "--rtol", "0")
    assert bad.returncode == 2 and "--rtol must be positive" in bad.stderr


def test_the_old_option_names_still_work_and_say_the_new_ones(tmp_path):
    """``solve --mode`` (METHOD.md's 0.1 contract) and ``plot --output`` still work, with one
    warning line naming ``--formulation`` / ``--out``; the new names print none."""
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    a = run("solve", "slip_hopper", "--mode", "nominal", "-q", "--out", str(old))
    b = run("solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", str(new))
    assert a.returncode == b.returncode == 0
    assert "--mode is deprecated" in a.stderr and "use --formulation" in a.stderr
    assert "deprecated" not in b.stderr
    assert json.loads(old.read_text())["formulation"] == "nominal"
    assert json.loads(old.read_text())["cost"] == json.loads(new.read_text())["cost"]
    fig = tmp_path / "f.png"
    c = run("plot", str(new), "--output", str(fig))
    assert c.returncode == 0 and fig.exists() and "use --out" in c.stderr
