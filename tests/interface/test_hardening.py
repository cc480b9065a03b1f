"""Hardening: bad input gets one precise line and exit 2, nothing is ever lost, user models.

Complements tests/interface/test_cli.py (which covers 13 bad inputs through a subprocess).  Most cases
run in-process through :func:`sqp_robust.cli.main` (fast); a few go through a real process
(tracebacks, signals).  ``python tests/interface/test_hardening.py`` prints the table
"bad input → message printed → exit code" of docs/hardening.md from real runs.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_runner import run

from sqp_robust import cli
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.schema import problem_from_dict

CLI = [sys.executable, "-m", "sqp_robust"]
PRECIOUS = "precious: an earlier result that must survive\n"




def slip_dict() -> dict:
    return load_problem("slip_hopper").to_json()


def write(tmp: Path, name: str, content) -> str:
    path = tmp / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


def problem(tmp: Path, mutate=None, name="p.json") -> str:
    data = slip_dict()
    if mutate is not None:
        mutate(data)
    return write(tmp, name, data)


def text_problem(tmp: Path, edit) -> str:
    """The slip problem as JSON text, edited as text (for NaN/Infinity literals etc.)."""
    return write(tmp, "p.json", edit(json.dumps(slip_dict())))


from user_ball import USER_MODEL, USER_PROBLEM


def model_file(tmp: Path, source: str, name="user_model.py") -> str:
    return write(tmp, name, source)


def user_problem(tmp: Path) -> str:
    return write(tmp, "user_problem.json", USER_PROBLEM)


def user_result(tmp: Path) -> str:
    """A nominal solve result of the user model (solved with --model-file)."""
    out = tmp / "user_result.json"
    code, _, err = run(["solve", user_problem(tmp), "--model-file", model_file(tmp, USER_MODEL),
                        "--formulation", "nominal", "--out", out])
    assert code == 0, err
    return str(out)


@pytest.fixture(scope="module")
def slip_result(tmp_path_factory) -> str:
    """A nominal SLIP solve result (in-process, once)."""
    path = tmp_path_factory.mktemp("result") / "slip_nominal.json"
    code, _, err = run(["solve", "slip_hopper", "--formulation", "nominal", "--out", path])
    assert code == 0, err
    return str(path)


def result_variant(tmp: Path, slip_result: str, mutate) -> str:
    data = json.loads(Path(slip_result).read_text())
    mutate(data)
    return write(tmp, "r_bad.json", data)


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


def _reverse_modes(d):
    d["modes"].reverse()


def _existing(t: Path, name: str = "keep.json", mode: int = 0o644) -> Path:
    path = t / name
    path.write_text(PRECIOUS)
    path.chmod(mode)
    return path


def _link(t: Path) -> Path:
    _existing(t, "target.json")
    (t / "link.json").symlink_to("target.json")
    return t / "link.json"


def _set_plan(key, value, mode=0):
    def mutate(d):
        if key == "t0":
            d["modes"][mode]["t"][0] = value
        else:
            d["modes"][mode][key] = value
    return mutate


def _closed_loop(t: Path, mutate) -> str:
    """A slip_closed_loop result (solved here, nominal: 0.2 s), changed by ``mutate``."""
    path = t / "closed_loop.json"
    code, _, err = run(["solve", "slip_closed_loop", "--formulation", "nominal", "--out", path])
    assert code == 0, err
    return result_variant(t, str(path), mutate)


def _set_input(value, mode=0):
    def mutate(d):
        d["modes"][mode]["u"][0][0] = value
    return mutate


def _many_constraints(d):
    d["constraints"] = [dict(d["constraints"][0], name=f"c{i}") for i in range(300)]


def _package_problem() -> Path:
    import sqp_robust

    return Path(sqp_robust.__file__).resolve().parent / "problems" / "slip_hopper.json"


# ---------------------------------------------------------------------------------------
# the table: case → (argv builder, expected message part, exit code, output option)
#
# The builder gets (tmp_path, slip_result).  The output option ("--out"/"-o") is appended
# with an existing file that must be left untouched; None: the case brings its own.

CASES = {
    # --- problem files: reading -------------------------------------------------------
    "problem file missing": (lambda t, r: ["solve", t / "nope.json"],
                             "file not found", 2, "--out"),
    "problem file is a directory": (lambda t, r: ["solve", t],
                                    "is a directory, not a JSON file", 2, "--out"),
    "invalid JSON (missing comma)": (lambda t, r: ["solve", write(
        t, "p.json", '{"model": "slip_hopper"\n "x0": []}')],
                                     "not valid JSON: Expecting ',' delimiter (line 2, column 2)",
                                     2, "--out"),
    "empty file": (lambda t, r: ["solve", write(t, "p.json", "")], "(the file is empty)", 2,
                   "--out"),
    "truncated file": (lambda t, r: ["solve", write(t, "p.json", json.dumps(slip_dict())[:200])],
                       "is not valid JSON", 2, "--out"),
    "not UTF-8 (binary)": (lambda t, r: ["solve", write(t, "p.json", b"\xff\xfe\x00garbage")],
                           "is not a UTF-8 text file", 2, "--out"),
    "top level is a list": (lambda t, r: ["solve", write(t, "p.json", [slip_dict()])],
                            "problem: expected a JSON object, got a list of 1 item", 2, "--out"),
    "duplicate key": (lambda t, r: ["solve", text_problem(t, lambda s: s.replace(
        '"substeps": 4', '"substeps": 4, "substeps": 2'))], "the key 'substeps' appears twice",
                      2, "--out"),
    "nested 100000 deep": (lambda t, r: ["solve", write(t, "p.json", _deep(100000))],
                           "nested too deeply", 2, "--out"),
    "huge file (11 MiB)": (lambda t, r: ["solve", write(t, "p.json", " " * (11 * 2 ** 20) + "{}")],
                           "files are limited to 10.0 MiB", 2, "--out"),
    # --- problem files: keys, types, lengths, values ------------------------------------
    "unknown top-level key": (lambda t, r: ["solve", problem(t, lambda d: d.update(x_0=[0, 0]))],
                              "x_0: unknown key (did you mean 'x0'?)", 2, "--out"),
    "unknown mode key": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][0].update(
        interval=3))], "modes[0].interval: unknown key (did you mean 'intervals'?)", 2, "--out"),
    "missing required key": (lambda t, r: ["solve", problem(t, lambda d: d.pop("x0"))],
                             "x0: is required", 2, "--out"),
    "x0 is a string": (lambda t, r: ["solve", problem(t, lambda d: d.update(x0="0.5, 0"))],
                       "x0: expected a list of 2 numbers (z, zdot), got a string ('0.5, 0')", 2,
                       "--out"),
    "x0 has 1 value": (lambda t, r: ["solve", problem(t, lambda d: d.update(x0=[0.5]))],
                       "x0: has 1 value; model slip_hopper has 2 states (z, zdot)", 2, "--out"),
    "x0 NaN literal": (lambda t, r: ["solve", text_problem(t, lambda s: s.replace(
        '"x0": [0.5, 0.0]', '"x0": [0.5, NaN]'))],
                       "x0[1]: must be a finite number, got NaN (NaN and Infinity are not JSON "
                       "numbers)", 2, "--out"),
    "Infinity literal": (lambda t, r: ["solve", text_problem(t, lambda s: s.replace(
        '"delta_max": [0.1, 10.0]', '"delta_max": [0.1, Infinity]'))],
                         "parameters.delta_max[1]: must be a finite number, got Infinity", 2,
                         "--out"),
    "1e400 overflows to infinity": (lambda t, r: ["solve", text_problem(t, lambda s: s.replace(
        '"x0": [0.5, 0.0]', '"x0": [1e400, 0.0]'))], "x0[0]: must be a finite number, got "
                                                     "Infinity", 2, "--out"),
    "boolean as number": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][0].update(
        intervals=True))], "modes[0].intervals: expected an integer, got a boolean (true)", 2,
                          "--out"),
    "string as number": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][1][
        "initial_guess"].update(dt="0.05"))],
                         "modes[1].initial_guess.dt: expected a number, got a string ('0.05')",
                         2, "--out"),
    "float as integer": (lambda t, r: ["solve", problem(t, lambda d: d.update(substeps=4.0))],
                         "substeps: expected an integer, got the number 4.0 (write it without "
                         "a decimal point or exponent)", 2, "--out"),
    "dict where a list is expected": (lambda t, r: ["solve", problem(
        t, lambda d: d["modes"][0].update(dt_bounds={"lo": 0.002, "hi": 0.05}))],
                                      "modes[0].dt_bounds: expected a list of 2 numbers, got an "
                                      "object", 2, "--out"),
    "guess u row of wrong length": (lambda t, r: ["solve", problem(
        t, lambda d: d["modes"][0]["initial_guess"].update(u=[[0.0, 1.0]] * 15))],
                                    "modes[0].initial_guess.u[0]: has 2 values; model "
                                    "slip_hopper has 1 input (u)", 2, "--out"),
    "guess u with 14 rows for 15 intervals": (lambda t, r: ["solve", problem(
        t, lambda d: d["modes"][1]["initial_guess"].update(u=[[10.0]] * 14))],
                                              "modes[1].initial_guess.u: has 14 rows; expected "
                                              "15 (one per interval of mode stance)", 2, "--out"),
    "guess dt outside dt_bounds": (lambda t, r: ["solve", problem(
        t, lambda d: d["modes"][1]["initial_guess"].update(dt=0.06))],
                                   "modes[1].initial_guess.dt: 0.06 is outside dt_bounds "
                                   "[0.002, 0.05]", 2, "--out"),
    "guess u outside input bounds": (lambda t, r: ["solve", problem(
        t, lambda d: d["modes"][0]["initial_guess"].update(u=[5.0]))],
                                     "modes[0].initial_guess.u: 5.0 for input u (interval 0) is "
                                     "above input_upper 0.0", 2, "--out"),
    "N = 0": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][0].update(intervals=0))],
              "modes[0].intervals: must be at least 1, got 0", 2, "--out"),
    "N absurdly large": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][0].update(
        intervals=10 ** 9))], "modes[0].intervals: must be at most 100000", 2, "--out"),
    "plan too large for memory": (lambda t, r: ["solve", problem(t, lambda d: [
        m.update(intervals=20000, initial_guess={"u": [0.0] if m["name"] == "flight" else [10.0],
                                                 "dt": 0.01}) for m in d["modes"]])],
                                  "modes: the plan is too large", 2, "--out"),
    "substeps = 0": (lambda t, r: ["solve", problem(t, lambda d: d.update(substeps=0))],
                     "substeps: must be at least 1, got 0", 2, "--out"),
    "dt lower bound 0": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][0].update(
        dt_bounds=[0, 0.05]))], "modes[0].dt_bounds: lower bound must be positive, got 0.0", 2,
                         "--out"),
    "delta_max negative": (lambda t, r: ["solve", problem(t, lambda d: d["parameters"].update(
        delta_max=[0.1, -10]))], "parameters.delta_max[1]: must be non-negative, got -10.0", 2,
                           "--out"),
    "delta_max of wrong length": (lambda t, r: ["solve", problem(
        t, lambda d: d["parameters"].update(delta_max=[0.1]))],
                                  "parameters.delta_max: has 1 value; model slip_hopper has 2 "
                                  "parameters (m, k)", 2, "--out"),
    "unknown model (near name)": (lambda t, r: ["solve", problem(
        t, lambda d: d.update(model="slip_hoper"))],
                                  "model: unknown model 'slip_hoper' (did you mean "
                                  "'slip_hopper'?)", 2, "--out"),
    "unknown mode": (lambda t, r: ["solve", problem(t, lambda d: d["modes"][1].update(
        name="stanse"))], "modes[1].name: unknown mode 'stanse' (did you mean 'stance'?)", 2,
                     "--out"),
    "no transition between modes": (lambda t, r: ["solve", problem(t, _reverse_modes)],
                                    "model slip_hopper has no transition stance -> flight; mode "
                                    "stance has no outgoing transition", 2, "--out"),
    "empty mode list": (lambda t, r: ["solve", problem(t, lambda d: d.update(modes=[]))],
                        "modes: expected a non-empty list of mode objects, got an empty list", 2,
                        "--out"),
    "constraint on an unplanned mode": (lambda t, r: ["solve", problem(t, lambda d: d.update(
        modes=d["modes"][:1]))], "constraints[0].mode: mode 'stance' is not in the planned "
                                 "sequence (flight)", 2, "--out"),
    "constraint in an unknown mode": (lambda t, r: ["solve", problem(
        t, lambda d: d["constraints"][0].update(mode="stanse"))],
                                      "constraints[0].mode: unknown mode 'stanse' (did you mean "
                                      "'stance'?)", 2, "--out"),
    "duplicate constraint": (lambda t, r: ["solve", problem(
        t, lambda d: d["constraints"].append(dict(d["constraints"][0])))],
                             "constraints[2]: constraint stance.z listed twice", 2, "--out"),
    "robust is a string": (lambda t, r: ["solve", problem(
        t, lambda d: d["constraints"][0].update(robust="yes"))],
                           "constraints[0].robust: expected true or false, got a string ('yes')",
                           2, "--out"),
    "tube value unknown": (lambda t, r: ["solve", problem(t, lambda d: d.update(tube="sphere"))],
                           "tube: expected one of 'ellipsoid', 'box', got 'sphere'", 2, "--out"),
    "solver: unknown option": (lambda t, r: ["solve", problem(t, lambda d: d["solver"].update(
        max_iter=5))], "solver.max_iter: unknown key (did you mean 'max_iterations'?)", 2,
                               "--out"),
    "solver: option of wrong type": (lambda t, r: ["solve", problem(
        t, lambda d: d["solver"].update(tolerance="1e-6"))],
                                     "solver.tolerance: expected a number, got a string ('1e-6')",
                                     2, "--out"),
    "solver: armijo out of range": (lambda t, r: ["solve", problem(
        t, lambda d: d["solver"].update(armijo=2.0))], "solver.armijo: must be below 1.0, got "
                                                        "2.0", 2, "--out"),
    "solver: unknown QP solver": (lambda t, r: ["solve", problem(
        t, lambda d: d["solver"].update(qp_solver="gurobi_xyz"))],
                                  "solver.qp_solver: unknown or uninstalled QP solver "
                                  "'gurobi_xyz'", 2, "--out"),
    "empty name": (lambda t, r: ["solve", problem(t, lambda d: d.update(name=""))],
                   "name: expected a non-empty string, got an empty string", 2, "--out"),
    "odd key with a newline": (lambda t, r: ["solve", problem(t, lambda d: d.update(
        {"a\nb": 1}))], "problem['a\\nb']: unknown key", 2, "--out"),
    # --- command-line arguments ---------------------------------------------------------
    "--samples 0": (lambda t, r: ["montecarlo", r, "--samples", "0"],
                    "--samples must be at least 1, got 0", 2, "--out"),
    "--samples not a number": (lambda t, r: ["montecarlo", r, "--samples", "many"],
                               "argument --samples: invalid int value: 'many'", 2, "--out"),
    "--samples too many for memory": (lambda t, r: ["montecarlo", r, "--samples", 10 ** 12],
                                      "--samples 1000000000000: the replay would need about", 2,
                                      "--out"),
    "--seed negative": (lambda t, r: ["montecarlo", r, "--seed", "-1"],
                        "--seed must be a non-negative integer, got -1", 2, "--out"),
    "--seed not an integer": (lambda t, r: ["montecarlo", r, "--seed", "1.5"],
                              "argument --seed: invalid int value: '1.5'", 2, "--out"),
    "--sampling grid with 20 samples": (lambda t, r: ["montecarlo", r, "--sampling", "grid",
                                                      "--samples", "20", "--quiet"],
                                        "grid sampling needs samples = n^2", 2, "--out"),
    "--max-iterations 0": (lambda t, r: ["solve", "slip_hopper", "--max-iterations", "0"],
                           "--max-iterations must be at least 1, got 0", 2, "--out"),
    "--qp-solver unknown": (lambda t, r: ["solve", "slip_hopper", "--qp-solver", "nosuch"],
                            "--qp-solver: unknown or uninstalled QP solver 'nosuch'", 2, "--out"),
    "--formulation unknown": (lambda t, r: ["solve", "slip_hopper", "--formulation", "safe"],
                              "argument --formulation: invalid choice: 'safe'", 2, "--out"),
    "--mode (0.2 name) unknown": (lambda t, r: ["solve", "slip_hopper", "--mode", "safe"],
                                  "argument --mode: invalid choice: 'safe'", 2, "--out"),
    "unknown command": (lambda t, r: ["optimise", "slip_hopper"], "invalid choice: 'optimise'",
                        2, None),
    "missing PROBLEM argument": (lambda t, r: ["solve"],
                                 "the following arguments are required: PROBLEM", 2, None),
    "--perturb not numbers": (lambda t, r: ["sensitivity", "bouncing_ball", "--perturb", "a,b,c"],
                              "--perturb: 'a,b,c' is not a comma-separated list of numbers", 2,
                              "--out"),
    "-o not .png": (lambda t, r: ["plot", r, "-o", t / "fig.pdf"],
                    "-o: the figure must be a .png file", 2, None),
    "--out into a missing directory": (lambda t, r: ["solve", "slip_hopper", "--out",
                                                     t / "no" / "such" / "r.json"],
                                       "--out: directory", 2, None),
    "--out is a directory": (lambda t, r: ["solve", "slip_hopper", "--out", t],
                             "is a directory; give a file name", 2, None),
    "--out is the input RESULT": (lambda t, r: ["montecarlo", r, "--out", r],
                                  "is also the input RESULT; refusing to overwrite it", 2, None),
    "RESULT is a Monte Carlo report": (lambda t, r: ["montecarlo", write(
        t, "mc.json", {"samples": 3, "failure_rate": 0.0, "trials": []})],
                                       "is a Monte Carlo report, not a result of `sqp-robust "
                                       "solve`", 2, "--out"),
    "RESULT is a list": (lambda t, r: ["montecarlo", write(t, "r.json", [1, 2])],
                         "must hold a JSON object, not a list", 2, "--out"),
    "RESULT problem_definition malformed": (lambda t, r: ["montecarlo", result_variant(
        t, r, lambda d: d["problem_definition"].update(x0=[0.5, 0.0, 1.0]))],
                                            "problem_definition.x0: has 3 values; model "
                                            "slip_hopper has 2 states (z, zdot)", 2, "--out"),
    "RESULT plan does not fit its problem": (lambda t, r: ["montecarlo", result_variant(
        t, r, lambda d: d["modes"][1].update(u=d["modes"][1]["u"][:-1]))],
                                             "modes[1].u: has 14 rows; expected 15", 2, "--out"),
    "RESULT with a NaN input": (lambda t, r: ["montecarlo", result_variant(
        t, r, lambda d: d["modes"][0]["u"][3].__setitem__(0, float("nan")))],
                                "modes[0].u[3][0]: must be a finite number, got NaN", 2, "--out"),
    "plot of a problem file": (lambda t, r: ["plot", problem(t), "-o", t / "f.png"],
                               "is neither a solve result nor a sensitivity report", 2, None),
    # --- model files ----------------------------------------------------------------------
    "model file missing": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                         t / "nope.py"], "nope.py: file not found", 2, "--out"),
    "model file not Python (.json)": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                    user_problem(t)],
                                      "not a Python file (expected a .py file", 2, "--out"),
    "model file syntax error": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                              model_file(t, "import sympy\ndef build_model(:\n")],
                                "line 2: syntax error", 2, "--out"),
    "model file defines no model": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                  model_file(t, "x = 1\n")],
                                    "defines no model: expected a function build_model()", 2,
                                    "--out"),
    "build_model raises": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                         model_file(t, "def build_model():\n    return 1 / 0\n")],
                           "build_model() raised ZeroDivisionError: division by zero (line 2)",
                           2, "--out"),
    "build_model returns a dict": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                 model_file(t, "def build_model():\n"
                                                               "    return {'name': 'x'}\n")],
                                   "build_model() returned a dict, not a sqp_robust.model."
                                   "HybridModel", 2, "--out"),
    "MODEL is not a HybridModel": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                 model_file(t, "MODEL = 42\n")],
                                   "MODEL is an int, not a sqp_robust.model.HybridModel", 2,
                                   "--out"),
    "invalid model (ModelError)": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                 model_file(t, USER_MODEL.replace(
                                                     "sp.Matrix([v, -k * u])",
                                                     "sp.Matrix([v, -k * u, 0])"))],
                                   "invalid model: mode down: dynamics has 3 rows for 2 states",
                                   2, "--out"),
    "model file import fails": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                              model_file(t, "import no_such_module_xyz\n")],
                                "importing it raised ModuleNotFoundError: No module named "
                                "'no_such_module_xyz' (line 1)", 2, "--out"),
    "model name differs from problem's": (lambda t, r: ["solve", "slip_hopper", "--model-file",
                                                        model_file(t, USER_MODEL)],
                                          "model: the problem is for model 'slip_hopper' but "
                                          "--model-file", 2, "--out"),
    "user model without --model-file": (lambda t, r: ["solve", user_problem(t)],
                                        "(a model of your own needs --model-file PATH)", 2,
                                        "--out"),
    "replay without the model file it was solved with": (lambda t, r: ["montecarlo",
                                                                      user_result(t)],
                                                          "was solved with the model file", 2,
                                                          "--out"),
    "codegen: MODEL and --model-file": (lambda t, r: ["codegen", "slip_hopper", "--model-file",
                                                      model_file(t, USER_MODEL)],
                                        "give MODEL names or --model-file, not both", 2, None),
    # --- output paths, results, limits (issue 14; more cases through a real process in
    # tests/interface/test_write_path.py) ------------------------------------------------------------
    "--out is the --model-file": (lambda t, r: ["solve", user_problem(t), "--model-file",
                                                model_file(t, USER_MODEL), "--out",
                                                t / "user_model.py"],
                                  "is also the input --model-file", 2, None),
    "--out is a file of the installed package": (lambda t, r: ["solve", "slip_hopper", "--out",
                                                               _package_problem()],
                                                 "is inside the installed sqp_robust package",
                                                 2, None),
    "--out keep.json/ (trailing slash)": (lambda t, r: ["solve", "slip_hopper", "--out",
                                                        f"{_existing(t)}/"],
                                          "ends with '/'", 2, None),
    "--out is a symbolic link": (lambda t, r: ["solve", "slip_hopper", "--out", _link(t)],
                                 "is a symbolic link (to target.json); refusing to replace", 2,
                                 None),
    "--out is read-only (0444)": (lambda t, r: ["solve", "slip_hopper", "--out",
                                                _existing(t, mode=0o444)],
                                  "is read-only (mode 0444); refusing to replace it", 2, None),
    "--out name over 255 bytes": (lambda t, r: ["solve", "slip_hopper", "--out",
                                                t / ("r" * 300 + ".json")],
                                  "is 305 bytes long; this file system allows at most", 2, None),
    "RESULT nested 600 deep": (lambda t, r: ["montecarlo", result_variant(
        t, r, lambda d: d.update(problem=json.loads(_deep(600))))],
                               "is nested more than 64 levels deep", 2, "--out"),
    "RESULT with dt = 1e308": (lambda t, r: ["montecarlo", result_variant(
        t, r, _set_plan("dt", 1e308))], "modes[0].dt: 1e+308 is outside the dt_bounds", 2,
                               "--out"),
    "RESULT with dt = 5e-324": (lambda t, r: ["montecarlo", result_variant(
        t, r, _set_plan("dt", 5e-324))], "modes[0].dt: 4.94066e-324 is outside the dt_bounds",
                                2, "--out"),
    "RESULT with t[0] = 1e17": (lambda t, r: ["montecarlo", result_variant(
        t, r, _set_plan("t0", 1e17))], "modes[0].t[0]: is 1e+17; the plan starts mode flight "
                                       "at 0", 2, "--out"),
    # --- issue 34 item 16: a result that contradicts itself or its problem -------------
    "verify: RESULT input above its bound": (lambda t, r: ["verify", result_variant(
        t, r, _set_input(1e6))], "modes[0].u[0][0]: 1e+06 is above its upper bound 0 (u) of "
                                 "mode flight", 2, "--out"),
    "montecarlo: RESULT input below its bound": (lambda t, r: ["montecarlo", result_variant(
        t, r, _set_input(-1e6))], "modes[0].u[0][0]: -1e+06 is below its lower bound", 2,
                                                 "--out"),
    "verify: RESULT of a failed solve": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(status="failed", cost=None))],
                                         "status: is 'failed': the solve produced no plan", 2,
                                         "--out"),
    "verify: unknown schema_version": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(schema_version="9.9"))],
                                       "schema_version: is a string ('9.9'); this version of "
                                       "sqp-robust reads results of schema 0.2", 2, "--out"),
    "verify: formulation banana": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(formulation="banana", mode="banana"))],
                                   "formulation: is a string ('banana'); expected one of "
                                   "nominal, robust, zero_order", 2, "--out"),
    "verify: old and new key disagree": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(mode="robust"))],
                                         "formulation: is a string ('nominal') but its old name "
                                         "'mode' says a string ('robust')", 2, "--out"),
    "verify: robust true with formulation nominal": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(robust=True))], "robust: is a boolean (true); formulation "
                                                 "'nominal' is not robust", 2, "--out"),
    "verify: parameters contradict problem_definition": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d["parameters"].update(nominal=[2.0, 100.0]))],
                                                         "parameters.nominal: is [2, 100]; its "
                                                         "problem_definition says [1, 100]", 2,
                                                         "--out"),
    "verify: x0 contradicts problem_definition": (lambda t, r: ["verify", result_variant(
        t, r, lambda d: d.update(x0=[0.7, 0.0]))], "x0: is [0.7, 0]; its problem_definition "
                                                   "says [0.5, 0]", 2, "--out"),
    "verify: closed-loop RESULT with feedback null": (lambda t, r: ["verify", _closed_loop(
        t, lambda d: d.update(feedback=None))], "feedback: is null, but its problem_definition "
                                                "plans a closed-loop tracking law", 2, "--out"),
    "verify --rtol inf": (lambda t, r: ["verify", r, "--rtol", "inf"],
                          "--rtol must be positive and finite, got inf", 2, "--out"),
    "montecarlo --tolerance nan": (lambda t, r: ["montecarlo", r, "--tolerance", "nan"],
                                   "--tolerance must be positive and finite, got nan", 2,
                                   "--out"),
    "verify --out ''": (lambda t, r: ["verify", r, "--out", ""],
                        "--out: is an empty name; give a file name (or - for stdout)", 2, None),
    "solve --out ''": (lambda t, r: ["solve", "slip_hopper", "--out", ""],
                       "--out: is an empty name", 2, None),
    "RESULT is a sensitivity report": (lambda t, r: ["montecarlo", write(
        t, "s.json", {"kind": "sensitivity", "t": [0.0]})],
                                       "is a sensitivity report, not a result of", 2, "--out"),
    "plot: a 400-digit integer cost": (lambda t, r: ["plot", result_variant(
        t, r, lambda d: d.update(cost=10 ** 400))],
                                       "cost: must be a finite number, got an integer of 401 "
                                       "digits", 2, "-o"),
    "plot: a sensitivity report with a result": (lambda t, r: ["plot", write(
        t, "s.json", {"kind": "sensitivity"}), r], "is a sensitivity report; it is plotted alone",
                                                 2, "-o"),
    "plot of 300 constraint panels": (lambda t, r: ["plot", result_variant(
        t, r, _many_constraints)], "the figure would have 301 panels (limit 40", 2, "-o"),
    "solve with 1000 substeps": (lambda t, r: ["solve", problem(t, lambda d: d.update(
        substeps=1000))], "the plan is large: 30 intervals × 1001 points", 2, "--out"),
    "solve with 500 intervals per mode": (lambda t, r: ["solve", problem(t, lambda d: [
        m.update(intervals=500, initial_guess=dict(m["initial_guess"], u=m["initial_guess"][
            "u"][0])) for m in d["modes"]])], "the plan is large: 1000 intervals", 2, "--out"),
    "guard with the wrong sign": (lambda t, r: ["solve", problem(t), "--model-file",
                                                model_file(t, WRONG_SIGN_SLIP)],
                                  "transition flight->stance: its guard is never positive in "
                                  "mode flight", 2, "--out"),
    "--init of another problem": (lambda t, r: ["solve", "planar_quadruped", "--init", r],
                                  "does not fit problem planar_quadruped", 2, "--out"),
}


WRONG_SIGN_SLIP = (Path(__file__).resolve().parents[2] / "models" / "slip_hopper.py"
                   ).read_text().replace("guard=z - leg_length", "guard=leg_length - z")


def _listing(directory: Path) -> set:
    return {p.name for p in directory.iterdir()}


def run_case(name, tmp_path: Path, slip_result: str):
    build, expected, code, out_option = CASES[name]
    argv = [str(a) for a in build(tmp_path, slip_result)]
    existing = None
    if out_option:
        existing = tmp_path / ("existing.png" if out_option == "-o" else "existing.json")
        existing.write_text(PRECIOUS)
        argv += [out_option, str(existing)]
    before = _listing(tmp_path)
    got, stdout, stderr = run(argv)
    return argv, got, stdout, stderr, existing, before, expected, code


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_one_line_exit_2_and_nothing_lost(name, tmp_path, slip_result):
    argv, got, stdout, stderr, existing, before, expected, code = run_case(
        name, tmp_path, slip_result)
    lines = stderr.strip().splitlines()
    assert got == code, (got, stderr)
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    assert lines[0].startswith("sqp-robust"), lines[0]
    assert "error:" in lines[0]
    assert expected in lines[0], lines[0]
    assert stdout == ""
    if existing is not None:
        assert existing.read_text() == PRECIOUS
    assert _listing(tmp_path) == before, "a file was created or removed (temporary file left?)"


def test_no_traceback_in_a_real_process(tmp_path):
    """The same contract through the console entry point (a few representative cases)."""
    bad = Path(text_problem(tmp_path, lambda s: s.replace('"x0": [0.5, 0.0]', '"x0": [NaN, 0]')))
    for argv, expected in ((["solve", str(bad)], "x0[0]: must be a finite number, got NaN"),
                           (["solve", "slip_hopper", "--model-file", str(tmp_path / "m.py")],
                            "file not found"),
                           (["montecarlo", str(bad), "--samples", "x"], "invalid int value")):
        out = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=120)
        assert out.returncode == 2
        assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
        assert expected in out.stderr


def test_debug_shows_the_traceback(tmp_path):
    bad = problem(tmp_path, lambda d: d.update(x0=[1.0]))
    with pytest.raises(Exception) as info:
        run(["solve", bad, "--debug"])
    assert "x0: has 1 value" in str(info.value)


# ---------------------------------------------------------------------------------------
# validation details that are not errors

def test_json_round_trip_keeps_unbounded_inputs():
    """Regression: unbounded input bounds are -inf/+inf in to_json and null in written JSON;
    both must load again (a Monte Carlo of a quadruped result read its problem_definition)."""
    from sqp_robust.common.io import dumps_json

    quad = load_problem("planar_quadruped")
    for data in (quad.to_json(), json.loads(dumps_json(quad.to_json()))):
        again = problem_from_dict(data)
        assert np.all(np.isneginf(again.modes[0].u_lower))
        assert np.all(np.isposinf(again.modes[0].u_upper))


def test_every_builtin_problem_round_trips():
    from sqp_robust.common.io import dumps_json
    from sqp_robust.problem.loading import builtin_problems

    for name in builtin_problems():
        original = load_problem(name)
        again = problem_from_dict(json.loads(dumps_json(original.to_json())))
        assert again.to_json() == original.to_json()


def test_internal_errors_are_one_line_exit_3(monkeypatch, tmp_path):
    """A bug (an unexpected exception) is not reported as bad input and says so."""
    import sqp_robust.solver.api as sqp

    def broken(*args, **kwargs):
        raise RuntimeError("something inside broke")

    monkeypatch.setattr(sqp, "solve", broken)
    out = tmp_path / "r.json"
    out.write_text(PRECIOUS)
    code, _, err = run(["solve", "slip_hopper", "--out", out])
    assert code == cli.EXIT_INTERNAL
    assert err.count("\n") == 1 and "internal error: RuntimeError: something inside broke" in err
    assert "--debug" in err and "the existing file is unchanged" in err
    assert out.read_text() == PRECIOUS


# ---------------------------------------------------------------------------------------
# nothing lost: atomic writes, failed writes, interrupts

def test_a_failed_write_leaves_the_existing_file_and_no_temporary(monkeypatch, tmp_path):
    import errno

    import sqp_robust.common.io as sio

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sio.os, "replace", full)
    out = tmp_path / "r.json"
    out.write_text(PRECIOUS)
    code, _, err = run(["solve", "slip_hopper", "--formulation", "nominal", "--out", out])
    assert code == 2 and "--out: cannot write" in err and "No space left on device" in err
    assert out.read_text() == PRECIOUS
    assert _listing(tmp_path) == {"r.json"}


@pytest.mark.parametrize("after_rename", [False, True], ids=["before", "after"])
def test_ctrl_c_during_the_write_removes_the_temporary(monkeypatch, tmp_path, after_rename):
    """Ctrl-C just before the rename: the old file stays; just after it (issue 14): the
    report says the result had already been written (it is in place), never "unchanged"."""
    import sqp_robust.common.io as sio

    real = sio.os.replace

    def interrupted(src, dst):
        if after_rename:
            real(src, dst)
        raise KeyboardInterrupt

    monkeypatch.setattr(sio.os, "replace", interrupted)
    out = tmp_path / "r.json"
    out.write_text(PRECIOUS)
    code, _, err = run(["solve", "slip_hopper", "--formulation", "nominal", "--out", out])
    assert code == 130
    if after_rename:
        assert f"interrupted; the result had already been written to {out}" in err, err
        assert json.loads(out.read_text())["status"] == "solved"
    else:
        assert f"interrupted; the result was not written to {out} (the existing file is " \
               "unchanged)" in err
        assert out.read_text() == PRECIOUS
    assert _listing(tmp_path) == {"r.json"}


@pytest.mark.parametrize("command", ["solve", "montecarlo", "sensitivity"])
def test_ctrl_c_in_process_says_what_was_not_written(monkeypatch, tmp_path, slip_result,
                                                     command):
    import sqp_robust.analysis.montecarlo
    import sqp_robust.analysis.prediction
    import sqp_robust.solver.api

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    target = {"solve": (sqp_robust.solver.api, "solve"),
              "montecarlo": (sqp_robust.analysis.montecarlo, "monte_carlo"),
              "sensitivity": (sqp_robust.analysis.prediction, "sensitivity_report")}[command]
    monkeypatch.setattr(*target, interrupt)
    arg = slip_result if command == "montecarlo" else "slip_hopper"
    fresh = tmp_path / "new.json"
    code, stdout, err = run([command, arg, "--out", fresh])
    assert code == 130 and stdout == ""
    assert "interrupted;" in err and f"not written to {fresh} (it was not created)" in err
    assert not fresh.exists()
    code, stdout, err = run([command, arg])
    assert code == 130 and stdout == "" and "was not written (stdout)" in err


def _as_in_a_terminal():
    """The child's SIGINT as in a foreground terminal: a background job (or a CI runner)
    starts with SIGINT ignored, and the CLI rightly keeps an ignored signal ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(argv, wait_for: str, timeout: float = 60.0):
    """Start the CLI in a real process; return once ``wait_for`` appeared on its stderr."""
    proc = subprocess.Popen(CLI + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_as_in_a_terminal)
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if wait_for in line:
            return proc, seen
    proc.kill()
    raise AssertionError(f"{wait_for!r} never appeared on stderr: {''.join(seen)}")


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"),
                                             (signal.SIGTERM, 143, "terminated")])
def test_signal_during_a_long_monte_carlo_exits_cleanly(tmp_path, slip_result, sig, code, word):
    out = tmp_path / "mc.json"
    out.write_text(PRECIOUS)
    proc, seen = _start(["montecarlo", slip_result, "--samples", "200000", "--out", str(out)],
                        "montecarlo: replaying")
    time.sleep(1.0)                        # ~1.5 s after the start: inside the replay
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    stderr = "".join(seen) + stderr
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr and stdout == ""
    last = stderr.strip().splitlines()[-1]
    assert last == (f"sqp-robust montecarlo: {word}; the Monte Carlo report was not written to "
                    f"{out} (the existing file is unchanged)"), last
    assert out.read_text() == PRECIOUS
    assert _listing(tmp_path) == {"mc.json"}


def test_ctrl_c_during_a_solve_exits_cleanly(tmp_path):
    """SIGINT once the SQP is iterating (a slow variant of the quadruped problem)."""
    data = load_problem("planar_quadruped").first_order().to_json()   # iterations in seconds
    for mode in data["modes"]:
        mode["intervals"] = 20
        mode["initial_guess"]["u"] = [0.0] * 4
        mode["initial_guess"]["dt"] /= 2
    path = write(tmp_path, "slow.json", data)
    out = tmp_path / "r.json"
    out.write_text(PRECIOUS)
    proc, seen = _start(["solve", path, "--verbose", "--out", str(out)], "  1 ")
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    stderr = "".join(seen) + stderr
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == (
        f"sqp-robust solve: interrupted; the result was not written to {out} (the existing "
        "file is unchanged)")
    assert out.read_text() == PRECIOUS
    assert _listing(tmp_path) == {"slow.json", "r.json"}


# ---------------------------------------------------------------------------------------
# model files from users

def test_user_model_file_through_every_command(tmp_path):
    mfile = model_file(tmp_path, USER_MODEL)
    pfile = user_problem(tmp_path)
    result = tmp_path / "r.json"
    code, _, err = run(["solve", pfile, "--model-file", mfile, "--formulation", "nominal",
                        "--out", result])
    assert code == 0, err
    data = json.loads(result.read_text())
    assert data["model"] == "user_ball" and data["problem_definition"]["model"] == "user_ball"
    mc = tmp_path / "mc.json"
    code, _, err = run(["montecarlo", result, "--model-file", mfile, "--samples", "16",
                        "--quiet", "--out", mc])
    assert code == 0, err
    assert json.loads(mc.read_text())["samples"] == 16
    code, _, err = run(["sensitivity", pfile, "--model-file", mfile, "--perturb", "1.1,0.9",
                        "--out", tmp_path / "s.json"])
    assert code == 0, err
    code, _, err = run(["codegen", "--model-file", mfile])
    generated = tmp_path / "user_model_generated.py"
    assert code == 0 and generated.is_file(), err
    assert "Regenerate with: sqp-robust codegen --model-file user_model.py" in \
        generated.read_text()
    code, _, err = run(["codegen", "--model-file", mfile, "--check"])
    assert code == 0 and "current" in err
    generated.write_text("# edited\n")
    code, _, err = run(["codegen", "--model-file", mfile, "--check"])
    assert code == 1 and "STALE" in err


def test_model_file_output_does_not_pollute_stdout_json(tmp_path):
    noisy = USER_MODEL.replace("def build_model():", "print('importing');\n\n"
                                                      "def build_model():\n    print('building')")
    code, stdout, err = run(["solve", user_problem(tmp_path), "--model-file",
                             model_file(tmp_path, noisy, name="noisy.py"), "--formulation", "nominal"])
    assert code == 0, err
    assert json.loads(stdout)["model"] == "user_ball"
    assert "importing" in err and "building" in err


def test_replay_warns_when_the_model_file_changed(tmp_path):
    result = user_result(tmp_path)
    assert json.loads(Path(result).read_text())["model_file"].endswith("user_model.py")
    changed = model_file(tmp_path, USER_MODEL.replace("[1.0, 0.9]", "[1.0, 0.8]"),
                         name="changed.py")
    code, _, err = run(["montecarlo", result, "--model-file", changed, "--samples", "4",
                        "--quiet", "--out", tmp_path / "mc.json"])
    assert code == 0, err
    assert "warning: model user_ball of" in err and "differs" in err


def test_load_model_file_library_api(tmp_path):
    from sqp_robust.compiled.model import CompiledModel
    from sqp_robust.compiled.usermodel import load_model_file

    mfile = model_file(tmp_path, USER_MODEL)
    model = load_model_file(mfile)
    assert isinstance(model, CompiledModel) and model.name == "user_ball"
    assert model.state_names == ("x", "v") and model.parameter_names == ("k", "e")
    assert load_model_file(mfile) is model                     # compiled once per file version
    prob = load_problem(user_problem(tmp_path), model=model)
    assert prob.compiled_model() is model and prob.model == "user_ball"
    assert "model_override" not in prob.to_json()
    assert problem_from_dict(prob.to_json(), model=model).compiled_model() is model
    # a module-level MODEL works as well as build_model()
    alt = model_file(tmp_path, USER_MODEL + "\nMODEL = build_model()\ndel build_model\n",
                     name="alt_model.py")
    assert load_model_file(alt).name == "user_ball"


def test_model_file_may_import_a_helper_beside_it(tmp_path):
    from sqp_robust.compiled.usermodel import load_model_file

    write(tmp_path, "ball_helpers.py", "NOMINAL = [2.0, 0.5]\n")
    source = USER_MODEL.replace("import sympy as sp", "import sympy as sp\nimport ball_helpers")
    source = source.replace("nominal_parameters=[1.0, 0.9]",
                            "nominal_parameters=ball_helpers.NOMINAL")
    model = load_model_file(model_file(tmp_path, source, name="helped.py"))
    assert list(model.nominal_parameters) == [2.0, 0.5]
    assert str(tmp_path) not in sys.path


def test_problem_json_is_never_executed(tmp_path):
    """A string that looks like code stays a string: a name is carried through verbatim, and
    where a number or a model name is expected it is refused naming the field (exit 2)."""
    marker = tmp_path / "pwned"
    payload = f"__import__('pathlib').Path({str(marker)!r}).write_text('x')"
    exec(payload)                       # the check can see an execution: it makes the marker
    assert marker.exists()
    marker.unlink()
    out = tmp_path / "r.json"
    code, _, err = run(["solve", problem(tmp_path, lambda d: d.update(name=payload)), "--mode",
                        "nominal", "--max-iterations", "1", "-q", "--out", out])
    assert code in (0, 1), err
    assert json.loads(out.read_text())["problem"] == payload      # kept as text
    for key, message in (("x0", "x0: expected a list of 2 numbers"),
                         ("model", "model: unknown model")):
        code, _, err = run(["solve", problem(tmp_path, lambda d: d.update({key: payload})),
                            "--max-iterations", "1", "--out", tmp_path / "r2.json"])
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"sqp-robust solve: error: {message}"), err
    assert not marker.exists() and not (tmp_path / "r2.json").exists()


# ---------------------------------------------------------------------------------------
def table(tmp_root: Path) -> str:
    """The markdown table of docs/hardening.md, from real (in-process) runs."""
    import tempfile

    slip_dir = Path(tempfile.mkdtemp(dir=tmp_root))
    slip = slip_dir / "slip_nominal.json"
    assert run(["solve", "slip_hopper", "--formulation", "nominal", "--out", slip])[0] == 0
    rows = ["| bad input | message printed (stderr) | exit |", "|---|---|---|"]
    for name in CASES:
        case_dir = Path(tempfile.mkdtemp(dir=tmp_root))
        _, got, _, stderr, *_ = run_case(name, case_dir, str(slip))
        message = stderr.strip().replace(str(case_dir), "…").replace(str(slip_dir), "…")
        message = message.replace("|", "\\|")
        rows.append(f"| {name} | `{message}` | {got} |")
    return "\n".join(rows)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as root:
        print(table(Path(root)))
