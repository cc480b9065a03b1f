"""One exit code per class of error, for every command (sqp_robust.cli.errors, docs/exit-codes.md).

Every command runs (in-process, through :func:`sqp_robust.cli.main`) through each class of
error of ``ERROR_CLASSES`` that applies to it — a bad input file, a bad option value, an
unknown model, an output path that cannot be written, a numerical failure, an interrupt, an
internal error — and must exit with that class's code and report it in one stderr line.
docs/exit-codes.md is rendered from ``EXIT_CODES``, ``ERROR_CLASSES`` and the matrix below;
``python tests/interface/test_exit_codes.py --write-docs`` rewrites it.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest

from sqp_robust.cli import errors
from cli_runner import run
from user_ball import USER_MODEL

COMMANDS = ("list", "codegen", "solve", "montecarlo", "sensitivity", "plot", "sweep", "verify",
            "mpc")
CLASSES = [name for name, _, _ in errors.ERROR_CLASSES]
DOC = Path(__file__).resolve().parents[2] / "docs" / "exit-codes.md"
MARK = {0: "", 1: "", 2: ": error: ", 3: ": internal error: ", 130: ": interrupted; "}


class Files:
    """The inputs the cases need, made once (in-process)."""

    def __init__(self, root: Path):
        self.root = root
        self.slip = json.loads((Path(__file__).resolve().parents[2] / "sqp_robust" /
                                "problems" / "slip_hopper.json").read_text())
        self.result = root / "r.json"
        code, _, err = run(["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out",
                            self.result])
        assert code == 0, err
        self.model = root / "user_model.py"
        self.model.write_text(USER_MODEL)
        (root / "adir.png").mkdir()

    def problem(self, name: str, mutate) -> Path:
        data = json.loads(json.dumps(self.slip))
        mutate(data)
        path = self.root / name
        path.write_text(json.dumps(data))
        return path

    def result_variant(self, name: str, mutate) -> Path:
        data = json.loads(self.result.read_text())
        mutate(data)
        path = self.root / name
        path.write_text(json.dumps(data))
        return path


def _mass0(d):
    d["parameters"]["nominal"][0] = 0.0


def _result_mass0(d):
    """A result whose problem has zero mass, its top-level copy of the parameters too (a
    result contradicting its problem_definition is refused: issue 34)."""
    _mass0(d["problem_definition"])
    _mass0(d)


def _unknown(d):
    d["model"] = "nosuch_model"


def argv_of(command: str, kind: str, f: Files, t: Path):
    """The command line that puts ``command`` in class ``kind`` (None: does not apply)."""
    missing = t / "missing.json"
    normal = {"list": ["list"], "codegen": ["codegen", "--model-file", f.model, "--out",
                                            t / "gen.py"],
              "solve": ["solve", "slip_hopper", "--formulation", "nominal", "-q", "--out",
                        t / "o.json"],
              "montecarlo": ["montecarlo", f.result, "--samples", "4", "--quiet", "--out",
                             t / "o.json"],
              "sensitivity": ["sensitivity", "slip_hopper", "--out", t / "o.json"],
              "plot": ["plot", f.result, "-o", t / "o.png"],
              "sweep": ["sweep", "slip_hopper", "--formulations", "nominal", "--samples", "4",
                        "--quiet", "--out", t / "sw"],
              "verify": ["verify", f.result, "--budget", "4", "--quiet", "--out",
                         t / "o.json"],
              "mpc": ["mpc", "slip_hopper", "--samples", "1", "--period", "0.5", "--rti", "-q",
                      "--out", t / "o.json"]}[command]
    table = {
        "bad input file": {
            "codegen": ["codegen", "--model-file", t / "missing.py"],
            "solve": ["solve", missing], "montecarlo": ["montecarlo", missing],
            "sensitivity": ["sensitivity", missing], "plot": ["plot", missing, "-o",
                                                              t / "o.png"],
            "sweep": ["sweep", missing, "--out", t / "sw"], "verify": ["verify", missing],
            "mpc": ["mpc", missing]},
        "bad option value": {
            "list": ["list", "--columns", "3"], "codegen": ["codegen", "--out", t / "x.py"],
            "solve": normal + ["--max-iterations", "0"],
            "montecarlo": normal + ["--samples", "0"],
            "sensitivity": normal + ["--perturb", "1,2,3"],
            "plot": ["plot", f.result, "-o", t / "o.jpg"],
            "sweep": normal + ["--scale", "1,1"], "verify": normal + ["--budget", "0"],
            "mpc": normal + ["--samples", "0"]},
        "unknown model": {
            "codegen": ["codegen", "nosuch_model"],
            "solve": ["solve", f.problem("unknown.json", _unknown), "-q"],
            "montecarlo": ["montecarlo", f.result_variant(
                "r_unknown.json", lambda d: _unknown(d["problem_definition"])), "--quiet"],
            "sensitivity": ["sensitivity", f.problem("unknown.json", _unknown)],
            "sweep": ["sweep", f.problem("unknown.json", _unknown), "--out", t / "sw"],
            "verify": ["verify", f.result_variant(
                "r_unknown.json", lambda d: _unknown(d["problem_definition"])), "--quiet"],
            "mpc": ["mpc", f.problem("unknown.json", _unknown), "-q"]},
        "output path problem": {
            "codegen": ["codegen", "--model-file", f.model, "--out", f.root],
            "solve": normal[:-1] + [f.root], "montecarlo": normal[:-1] + [f.root],
            "sensitivity": normal[:-1] + [f.root], "plot": normal[:-1] + [f.root / "adir.png"],
            "sweep": normal[:-1] + [f.result], "verify": normal[:-1] + [f.root],
            "mpc": normal[:-1] + [f.root]},
        "numerical failure": {
            "solve": ["solve", f.problem("mass0.json", _mass0), "-q"],
            "montecarlo": ["montecarlo", f.result_variant("r_mass0.json", _result_mass0),
                           "--quiet"],
            "sensitivity": ["sensitivity", f.problem("mass0.json", _mass0)],
            "sweep": ["sweep", f.problem("mass0.json", _mass0), "--formulations", "nominal",
                      "--samples", "4", "--quiet", "--out", t / "sw"],
            "verify": ["verify", f.result_variant("r_mass0.json", _result_mass0), "--budget",
                       "4", "--quiet"],
            "mpc": ["mpc", f.problem("mass0.json", _mass0), "-q"]},
        "interrupted": {c: normal for c in COMMANDS},
        "internal error": {c: normal for c in COMMANDS},
    }
    return table[kind].get(command)


def _inject(kind: str):
    """Ctrl-C (a real SIGINT to this process) or a bug, once the command's work starts."""
    import importlib

    main = importlib.import_module("sqp_robust.cli.main")   # (the package exports main())
    original = main.check_stdout

    def check_stdout(args):
        original(args)
        if kind == "interrupted":
            os.kill(os.getpid(), signal.SIGINT)
        else:
            raise RuntimeError("an injected bug")
    return main, original, check_stdout


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Files:
    return Files(tmp_path_factory.mktemp("exit-codes"))


def outcome(command: str, kind: str, files: Files, t: Path):
    argv = argv_of(command, kind, files, t)
    if argv is None:
        return None
    if kind in ("interrupted", "internal error"):
        main, original, patched = _inject(kind)
        main.check_stdout = patched
        try:
            return run(argv)
        finally:
            main.check_stdout = original
    return run(argv)


@pytest.mark.parametrize("kind", CLASSES)
@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_exits_with_the_code_of_its_class_of_error(command, kind, files,
                                                                 tmp_path):
    code_of = {name: code for name, code, _ in errors.ERROR_CLASSES}
    got = outcome(command, kind, files, tmp_path)
    if got is None:
        pytest.skip(f"{command} has no {kind}")
    code, stdout, stderr = got
    lines = stderr.strip().splitlines()
    assert code == code_of[kind], (code, stderr)
    assert "Traceback" not in stderr
    reports = [line for line in lines if line.startswith("sqp-robust")]
    if kind == "numerical failure" and command in ("solve", "sweep"):   # written, with status
        assert not reports, stderr
        assert "did not converge" in lines[-1] if command == "sweep" else \
            (len(lines) == 1 and "non-finite state" in lines[0]), stderr
    else:
        assert len(reports) == 1, stderr
        prefix = "sqp-robust" if kind == "bad option value" else f"sqp-robust {command}"
        assert reports[0].startswith(prefix) and \
            (MARK[code] or ": numerical failure: ") in reports[0], reports[0]
    if code != 0 and kind != "numerical failure":
        assert not stdout, stdout
    assert not list(tmp_path.glob("o.*")), "an output was written"


def test_the_exit_code_table_is_the_one_in_docs():
    assert DOC.read_text() == render(), "regenerate: python tests/interface/test_exit_codes.py --write-docs"


def render() -> str:
    """docs/exit-codes.md from sqp_robust.cli.errors and the matrix of this test."""
    lines = ["# Exit codes", "",
             "Every `sqp-robust` command exits with one of these codes (the source of truth "
             "is `EXIT_CODES` in `sqp_robust/cli/errors.py`; this page is generated from it "
             "by `python tests/interface/test_exit_codes.py --write-docs`, and checked by that test).",
             "", "| code | name | meaning |", "|---|---|---|"]
    lines += [f"| {code} | {name} | {meaning} |" for code, name, meaning in errors.EXIT_CODES]
    lines += ["", "## Classes of error", "",
              "The code each class of error gets, whichever command meets it "
              "(`ERROR_CLASSES`):", "", "| class of error | exit | for example |",
              "|---|---|---|"]
    lines += [f"| {name} | {code} | {example} |" for name, code, example in
              errors.ERROR_CLASSES]
    lines += ["", "## Every command through every class", "",
              "`tests/interface/test_exit_codes.py` runs each command into each class of error that "
              "applies to it and checks the code and the single stderr line (— : the class "
              "does not apply: `list` reads no file and writes only to stdout, `plot` "
              "needs no model and does no numerics):", "",
              "| class of error | " + " | ".join(f"`{c}`" for c in COMMANDS) + " |",
              "|---|" + "---|" * len(COMMANDS)]
    code_of = {name: code for name, code, _ in errors.ERROR_CLASSES}
    probe = Path("/nonexistent")
    for kind in CLASSES:
        cells = ["—" if argv_of(c, kind, _NoFiles(probe), probe) is None else
                 str(code_of[kind]) for c in COMMANDS]
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    lines += ["", "SIGTERM is reported like Ctrl-C with 143, a closed stdout with 141 (see "
              "[hardening.md](hardening.md)).", ""]
    return "\n".join(lines)


class _NoFiles(Files):
    """Paths only: which cells of the matrix apply (nothing is made)."""

    def __init__(self, root: Path):
        self.root = self.result = self.model = root

    def problem(self, name, mutate):
        return self.root / name

    def result_variant(self, name, mutate):
        return self.root / name


if __name__ == "__main__":
    if "--write-docs" in sys.argv:
        DOC.write_text(render())
    else:
        print(render())
