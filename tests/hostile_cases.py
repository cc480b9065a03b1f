"""Issue 14: what a user owns is never destroyed — each case through a real process.

Every case starts ``python -c 'main()'`` of a given interpreter (and ``PYTHONPATH``), so the same
cases run against an older checkout: ``python tests/hostile_cases.py --before SITE`` prints the
table "case | before | after" of docs/notes/2026-12-24-hardening-history.md (exit code, the stderr line reporting the
outcome — the last one, after any progress lines —, what was damaged).  ``tests/interface/test_write_path.py`` asserts the "after" column.

A case builds, in its own temporary directory, a dict: ``argv``; optionally ``precious`` (files
that must stay byte-identical; a device node or FIFO must stay one), ``stdout`` (a file path,
``/dev/full`` or ``"closed"``), ``stderr_closed``, ``env``, ``prelude`` (Python run before
``main``, e.g. a signal at a chosen moment), ``umask``, ``no_override`` (permission cases: as root,
run without the capabilities that bypass file permissions), ``term_after`` (seconds: SIGTERM
then; ``"handler"``: as soon as the process catches SIGTERM), ``check`` (a function returning a
note, which raises AssertionError when the outcome is wrong) and ``cleanup``.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from case_runner import child_env, small_tmpfs, variant  # noqa: F401 (variant: the cases')

ENTRY = "import sys\nfrom sqp_robust.cli import main\nsys.exit(main(sys.argv[1:]))\n"
PRECIOUS = b"precious: an earlier result that must survive\n"
FAST = ["--formulation", "nominal"]         # the SLIP converges in 2 iterations (0.3 s)

TERM_AFTER_RENAME = """
import os, signal
_replace = os.replace
def _after_rename(src, dst):
    _replace(src, dst)
    os.kill(os.getpid(), signal.SIGTERM)
os.replace = _after_rename
"""

TERM_AFTER_OUTPUT = """
import os, signal
_signal, _calls = signal.signal, []
def _restore_then_term(sig, handler):   # the second SIGTERM call restores the handler
    if sig == signal.SIGTERM:
        _calls.append(handler)
        if len(_calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
    return _signal(sig, handler)
signal.signal = _restore_then_term
"""


@dataclass
class Context:
    """The interpreter under test and files made with it (results, reports)."""
    python: str
    pythonpath: Optional[str] = None
    root: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="sqp14-")))
    cache: dict = field(default_factory=dict)
    timeout: float = 600.0        # seconds a case may run (the table gives old code less)

    def env(self, extra=None) -> dict:
        return child_env(self.root, self.pythonpath, extra)

    def cli(self, argv, **kwargs) -> subprocess.CompletedProcess:
        return subprocess.run([self.python, "-c", ENTRY] + [str(a) for a in argv],
                              capture_output=True, env=self.env(), timeout=600, **kwargs)

    def made(self, name: str, argv) -> Path:
        """A file made once with the interpreter under test (``argv`` gets ``--out``)."""
        if name not in self.cache:
            path = self.root / "made" / name
            path.parent.mkdir(exist_ok=True)
            proc = self.cli(list(argv) + ["--out", path])
            assert proc.returncode in (0, 1) and path.is_file(), proc.stderr.decode()
            self.cache[name] = path
        return self.cache[name]

    def result(self) -> Path:
        return self.made("slip_nominal.json", ["solve", "slip_hopper", "--formulation", "nominal"])

    def closed_loop_result(self) -> Path:
        return self.made("slip_closed_loop.json", ["solve", "slip_closed_loop", "--mode",
                                                   "nominal"])

    def sensitivity(self) -> Path:
        return self.made("sensitivity.json", ["sensitivity", "slip_hopper", "--perturb",
                                              "1.1,110"])

    def user_files(self) -> tuple[Path, Path, Path]:
        """(model file, problem, result solved with it)."""
        if "user" not in self.cache:
            from user_ball import USER_MODEL, USER_PROBLEM

            base = self.root / "made"
            base.mkdir(exist_ok=True)
            (base / "user_model.py").write_text(USER_MODEL)
            (base / "user_problem.json").write_text(json.dumps(USER_PROBLEM))
            result = base / "user_result.json"
            proc = self.cli(["solve", base / "user_problem.json", "--model-file",
                             base / "user_model.py", "--formulation", "nominal", "--out", result])
            assert proc.returncode == 0, proc.stderr.decode()
            self.cache["user"] = (base / "user_model.py", base / "user_problem.json", result)
        return self.cache["user"]

    def package_examples(self) -> Path:
        """The directory of the built-in problems (sqp_robust/problems; older: examples/)."""
        code = ("import pathlib, sqp_robust\n"
                "p = pathlib.Path(sqp_robust.__file__).parent / 'problems'\n"
                "if not p.is_dir():\n"
                "    import sqp_robust.examples as e\n"
                "    p = list(e.__path__)[0]\n"
                "print(p)\n")
        proc = subprocess.run([self.python, "-c", code], capture_output=True, text=True,
                              env=self.env(), check=True)
        return Path(proc.stdout.strip())


# ---------------------------------------------------------------------------------------
# helpers for building cases

def precious(path: Path, content: bytes = PRECIOUS, mode: Optional[int] = None) -> Path:
    path.write_bytes(content)
    if mode is not None:
        path.chmod(mode)
    return path


def _set_mode_value(key, value, mode=0):
    def mutate(d):
        d["modes"][mode][key] = value
    return mutate


def _deep(depth: int):
    value = []
    for _ in range(depth - 1):
        value = [value]
    return value


def _user_copy(t: Path, ctx: Context) -> tuple[Path, Path, Path]:
    model, problem, result = ctx.user_files()
    copies = []
    for source in (model, problem, result):
        copies.append(t / source.name)
        shutil.copy(source, copies[-1])
    return tuple(copies)


def _valid_json(path: Path) -> str:
    json.loads(path.read_text())
    return f"{path.name}: valid JSON"


def _mode_is(path: Path, mode: int) -> Callable[[], str]:
    def check():
        got = stat.S_IMODE(path.stat().st_mode)
        assert got == mode, f"{path.name} has mode {got:04o}, expected {mode:04o}"
        return f"{path.name} mode {got:04o}"
    return check


def _pngs(t: Path) -> str:
    found = [p for p in t.iterdir() if p.suffix == ".png"]
    assert found, "no figure written"
    return f"{found[0].name} written ({found[0].stat().st_size} bytes)"


def _stdout_json(t: Path) -> Callable[[], str]:
    def check():
        assert not (t / "-").exists(), "a file named '-' was created"
        return _valid_json(t / "stdout.txt")
    return check


def _link_kept(link: Path, target: Path, replaced: bool) -> Callable[[], str]:
    def check():
        assert link.is_symlink(), f"{link.name} is no longer a symbolic link"
        if replaced:
            _valid_json(target)
            return f"{link.name} still a link; its target holds the new JSON"
        assert target.read_bytes() == PRECIOUS, f"{target.name} changed"
        return f"{link.name} still a link, {target.name} untouched"
    return check


# ---------------------------------------------------------------------------------------
# the cases: name -> (builder(t, ctx) -> spec, expected exit code, expected text of line 1)

def _model_file_as_out(command):
    def build(t, ctx):
        model, problem, result = _user_copy(t, ctx)
        source = result if command == "montecarlo" else problem
        extra = ["--samples", "4", "--quiet"] if command == "montecarlo" else \
            (FAST if command == "solve" else [])
        return {"argv": [command, source, "--model-file", model, *extra, "--out", model],
                "precious": [model]}
    return build


def _package_file(t, ctx):
    target = ctx.package_examples() / "slip_hopper.json"
    backup = t / "backup.json"
    shutil.copy(target, backup)

    def restore():
        if target.read_bytes() != backup.read_bytes():
            shutil.copy(backup, target)
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", target], "precious": [target],
            "cleanup": restore}


def _device(t, ctx):
    node = t / "null"
    os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", node], "precious": [node]}


def _fifo(t, ctx):
    fifo = t / "pipe"
    os.mkfifo(fifo)
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", fifo], "precious": [fifo]}


def _socket(t, ctx):
    path = t / "sock"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", path], "precious": [path],
            "cleanup": server.close}


def _trailing_slash(t, ctx):
    keep = precious(t / "keep.json")
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", f"{keep}/"], "precious": [keep]}


def _symlink(follow):
    def build(t, ctx):
        target = precious(t / "target.json")
        link = t / "link.json"
        link.symlink_to(target.name)
        return {"argv": ["solve", "slip_hopper", *FAST, "--out", link]
                + (["--follow-symlinks"] if follow else []),
                "precious": [] if follow else [target],
                "check": _link_kept(link, target, replaced=follow)}
    return build


def _link_to_input(t, ctx):
    result = t / "r.json"
    shutil.copy(ctx.result(), result)
    link = t / "link.json"
    link.symlink_to(result.name)
    return {"argv": ["montecarlo", result, "--samples", "4", "--quiet", "--out", link,
                     "--follow-symlinks"], "precious": [result]}


def _symlink_loop(t, ctx):
    (t / "a.json").symlink_to("b.json")
    (t / "b.json").symlink_to("a.json")
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", t / "a.json",
                     "--follow-symlinks"]}


def _read_only(t, ctx):
    out = precious(t / "r.json", mode=0o444)
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", out], "precious": [out]}


def _keeps_mode(t, ctx):
    out = precious(t / "r.json", mode=0o600)
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", out],
            "check": _mode_is(out, 0o600)}


def _umask(t, ctx):
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", t / "r.json"], "umask": 0o077,
            "check": _mode_is(t / "r.json", 0o600)}


def _stderr_closed(t, ctx):
    out = t / "stdout.txt"
    return {"argv": ["solve", "slip_hopper", *FAST], "stdout": out, "stderr_closed": True,
            "check": lambda: _valid_json(out)}


def _stdout_closed(t, ctx):
    return {"argv": ["solve", "slip_hopper", *FAST], "stdout": "closed"}


def _term_after_rename(t, ctx):
    out = precious(t / "r.json")
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", out], "prelude": TERM_AFTER_RENAME,
            "check": lambda: _valid_json(out)}


def _term_after_output(t, ctx):
    out = precious(t / "r.json")
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", out], "prelude": TERM_AFTER_OUTPUT,
            "check": lambda: _valid_json(out)}


def _term_at_start(t, ctx):
    out = precious(t / "r.json")
    return {"argv": ["solve", "slip_hopper", "--out", out], "precious": [out],
            "term_after": "handler"}


def _long_name(size, option="--out"):
    def build(t, ctx):
        if option == "-o":
            name = "f" * (size - 4) + ".png"
            return {"argv": ["plot", ctx.result(), "-o", t / name]}
        name = "r" * (size - 5) + ".json"
        return {"argv": ["solve", "slip_hopper", *FAST, "--out", t / name],
                "check": (lambda: _valid_json(t / name)) if size <= 255 else None}
    return build


def _no_entry(kind):
    def build(t, ctx):
        locked = t / "locked"
        locked.mkdir()
        if kind == "out":
            argv = ["solve", "slip_hopper", *FAST, "--out", locked / "r.json"]
        elif kind == "problem":
            problem = t / "p.json"
            shutil.copy(ctx.package_examples() / "slip_hopper.json", problem)
            problem.chmod(0)
            argv = ["solve", problem, *FAST, "--out", t / "r.json"]
        elif kind == "model in it":
            model, problem, _ = _user_copy(t, ctx)
            shutil.move(model, locked / model.name)
            argv = ["solve", problem, "--model-file", locked / model.name, *FAST]
        elif kind == "problem in it":
            shutil.copy(ctx.package_examples() / "slip_hopper.json", locked / "p.json")
            argv = ["solve", locked / "p.json", *FAST, "--out", t / "r.json"]
        else:
            shutil.copy(ctx.result(), locked / "r.json")
            argv = ["montecarlo", locked / "r.json", "--samples", "4", "--quiet"]
        locked.chmod(0)
        return {"argv": argv, "no_override": True, "cleanup": lambda: locked.chmod(0o755)}
    return build


def _zero_mass(t, ctx):
    data = json.loads((ctx.package_examples() / "slip_hopper.json").read_text())
    data["parameters"]["nominal"][0] = 0.0
    problem = t / "p.json"
    problem.write_text(json.dumps(data))
    return {"argv": ["sensitivity", problem]}


def _result_case(mutate, command="montecarlo", source="result"):
    def build(t, ctx):
        base = getattr(ctx, source)()
        bad = variant(t, base, mutate)
        out = precious(t / ("fig.png" if command == "plot" else "out.json"))
        if command == "plot":
            argv = ["plot", bad, "-o", out]
        else:
            argv = ["montecarlo", bad, "--samples", "4", "--quiet", "--out", out]
        return {"argv": argv, "precious": [out]}
    return build


def _plot_ok(mutate):
    def build(t, ctx):
        bad = variant(t, ctx.result(), mutate)
        return {"argv": ["plot", bad, "-o", t / "fig.png"], "check": lambda: _pngs(t)}
    return build


def _null_constraints(d):
    c = d["constraints"][0]
    c["value"][3] = None
    c["radius"][3] = None


def _failed_result(d):
    d["cost"] = None
    d["status"] = "failed"


def _report_and_result(t, ctx):
    return {"argv": ["plot", ctx.sensitivity(), ctx.result(), "-o", precious(t / "f.png")],
            "precious": [t / "f.png"]}


def _report_as_result(t, ctx):
    return {"argv": ["montecarlo", ctx.sensitivity(), "--samples", "4", "--quiet"]}


def _full_stdout(command):
    def build(t, ctx):
        argv = ["list"] if command == "list" else ["solve", "slip_hopper", *FAST]
        return {"argv": argv, "stdout": "/dev/full"}
    return build


def _ascii_list(t, ctx):
    return {"argv": ["list"], "env": {"PYTHONIOENCODING": "ascii"}, "stdout": t / "list.txt",
            "check": lambda: f"{len((t / 'list.txt').read_text().splitlines())} lines listed"}


def _dash_is_stdout(t, ctx):
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", "-"], "cwd": t,
            "stdout": t / "stdout.txt", "check": _stdout_json(t)}


def _many_panels(t, ctx):
    def mutate(d):
        first = d["constraints"][0]
        d["constraints"] = [dict(copy.deepcopy(first), name=f"c{i}") for i in range(300)]
    bad = variant(t, ctx.result(), mutate)
    return {"argv": ["plot", bad, "-o", t / "fig.png"]}


def _big_plan(key, value):
    def build(t, ctx):
        data = json.loads((ctx.package_examples() / "slip_hopper.json").read_text())
        if key == "intervals":
            for mode in data["modes"]:
                mode["intervals"] = value
        else:
            data[key] = value
        problem = t / "p.json"
        problem.write_text(json.dumps(data))
        return {"argv": ["solve", problem, "--out", precious(t / "r.json")],
                "precious": [t / "r.json"]}
    return build


def _full_disk(t, ctx):
    small = small_tmpfs(t, 16, 12)                     # leave a few KiB free
    if small is None:
        return {"skip": "cannot mount a small tmpfs here"}
    mount, unmount = small
    out = precious(mount / "mc.json")

    def check():
        left = sorted(p.name for p in mount.iterdir())
        assert left == ["filler", "mc.json"], f"left behind: {left}"
        return "no temporary file left"
    return {"argv": ["montecarlo", ctx.result(), "--samples", "64", "--quiet", "--out", out],
            "precious": [out], "check": check, "cleanup": unmount}


def _codegen_over_model(t, ctx):
    model, _, _ = _user_copy(t, ctx)
    return {"argv": ["codegen", "--model-file", model, "--out", model], "precious": [model]}


def _through_a_file(t, ctx):
    out = precious(t / "r.json")
    return {"argv": ["solve", "slip_hopper", *FAST, "--out", out / "x.json"],
            "precious": [out]}


CASES: dict[str, tuple[Callable, int, str]] = {
    # --- data loss ----------------------------------------------------------------------
    "solve --out = its --model-file": (_model_file_as_out("solve"), 2,
                                       "is also the input --model-file"),
    "montecarlo --out = its --model-file": (_model_file_as_out("montecarlo"), 2,
                                            "is also the input --model-file"),
    "sensitivity --out = its --model-file": (_model_file_as_out("sensitivity"), 2,
                                             "is also the input --model-file"),
    "codegen --model-file m.py --out m.py": (_codegen_over_model, 2,
                                             "is also the input --model-file"),
    "--out = a file of the installed package": (_package_file, 2,
                                                "is inside the installed sqp_robust package"),
    "--out = a character device": (_device, 2, "is a character device, not a regular file"),
    "--out = a FIFO": (_fifo, 2, "is a FIFO (named pipe), not a regular file"),
    "--out = a socket": (_socket, 2, "is a socket, not a regular file"),
    "--out keep.json/ (trailing slash)": (_trailing_slash, 2, "ends with '/'"),
    "--out through a file (r.json/x.json)": (_through_a_file, 2,
                                             "a part of the path is not a directory"),
    "--out = a symbolic link": (_symlink(False), 2, "is a symbolic link"),
    "--out = a symbolic link, --follow-symlinks": (_symlink(True), 0, ""),
    "--out = a link to the input RESULT, --follow-symlinks": (_link_to_input, 2,
                                                              "is also the input RESULT"),
    "--out = a symbolic link loop": (_symlink_loop, 2, "symbolic links"),
    "--out read-only (0444)": (_read_only, 2, "is read-only (mode 0444)"),
    "--out 0600 keeps its mode": (_keeps_mode, 0, ""),
    "umask 077: a new output is 0600": (_umask, 0, ""),
    "stderr closed (2>&-), JSON to stdout": (_stderr_closed, 0, ""),
    "SIGTERM just after the rename": (_term_after_rename, 143,
                                      "terminated; the result had already been written to"),
    "SIGTERM after the output was complete": (_term_after_output, 143,
                                              "the result had already been written to"),
    "SIGTERM during start-up": (_term_at_start, 143, "terminated;"),
    # --- tracebacks, internal errors, wrong codes ---------------------------------------
    "--out name of 300 bytes": (_long_name(300), 2, "bytes long; this file system allows"),
    "-o name of 300 bytes (plot)": (_long_name(300, "-o"), 2,
                                    "bytes long; this file system allows"),
    "--out name of 250 bytes": (_long_name(250), 0, ""),
    "--out in a directory one cannot enter": (_no_entry("out"), 2, "Permission denied"),
    "PROBLEM unreadable (mode 000)": (_no_entry("problem"), 2, "Permission denied"),
    "PROBLEM in a directory one cannot enter": (_no_entry("problem in it"), 2,
                                                "Permission denied"),
    "RESULT in a directory one cannot enter": (_no_entry("result"), 2, "Permission denied"),
    "--model-file in a directory one cannot enter": (_no_entry("model in it"), 2,
                                                     "cannot read it: Permission denied"),
    "sensitivity with a zero nominal mass": (_zero_mass, 1, "numerical failure"),
    "RESULT problem field nested 600 deep": (_result_case(lambda d: d.update(
        problem=_deep(600))), 2, "nested more than"),
    "plot: a 400-digit integer cost": (_result_case(lambda d: d.update(cost=10 ** 400), "plot"),
                                       2, "cost"),
    "plot: a 400-digit integer in u": (_result_case(lambda d: d["modes"][0]["u"].__setitem__(
        0, [10 ** 400]), "plot"), 2, "modes[0].u[0][0]"),
    "plot: a 400-digit integer in t": (_result_case(lambda d: d["modes"][0]["t"].__setitem__(
        0, 10 ** 400), "plot"), 2, "modes[0].t[0]"),
    "plot: the tool's own failed result (cost null)": (_plot_ok(_failed_result), 0, ""),
    "plot: null constraint values (montecarlo accepts them)": (_plot_ok(_null_constraints), 0,
                                                               ""),
    "plot: a sensitivity report and a result": (_report_and_result, 2, "plotted alone"),
    "montecarlo: a sensitivity report as RESULT": (_report_as_result, 2,
                                                   "is a sensitivity report"),
    "montecarlo: dt = 1e308": (_result_case(_set_mode_value("dt", 1e308)), 2, "modes[0].dt"),
    "montecarlo: dt = 1e300": (_result_case(_set_mode_value("dt", 1e300)), 2, "modes[0].dt"),
    "montecarlo: dt = 5e-324": (_result_case(_set_mode_value("dt", 5e-324)), 2, "modes[0].dt"),
    "montecarlo: t[0] = 1e17": (_result_case(lambda d: d["modes"][0]["t"].__setitem__(
        0, 1e17)), 2, "modes[0].t[0]"),
    "montecarlo: NaN feedback gains": (_result_case(
        lambda d: d["feedback"]["gains"][0][0][0][0].__setitem__(0, float("nan")),
        source="closed_loop_result"), 2, "feedback.gains[0]"),
    "stdout on a full disk (list > /dev/full)": (_full_stdout("list"), 2,
                                                 "cannot write to stdout: No space left"),
    "stdout on a full disk (solve > /dev/full)": (_full_stdout("solve"), 2,
                                                  "cannot write to stdout: No space left"),
    "stdout closed (>&-)": (_stdout_closed, 2, "stdout was closed when sqp-robust started"),
    "--out on a full file system (16 KiB tmpfs)": (_full_disk, 2, "No space left on device"),
    "PYTHONIOENCODING=ascii sqp-robust list": (_ascii_list, 0, ""),
    "--out - (stdout)": (_dash_is_stdout, 0, ""),
    # --- limits -------------------------------------------------------------------------
    "plot of 300 constraint panels": (_many_panels, 2, "panels (limit 40"),
    "robust solve, 500 intervals per mode": (_big_plan("intervals", 500), 2,
                                             "the plan is large"),
    "robust solve, 1000 substeps": (_big_plan("substeps", 1000), 2, "the plan is large"),
}


# ---------------------------------------------------------------------------------------
# running a case

@dataclass
class Outcome:
    code: Optional[int]
    stderr: str
    notes: list
    damage: list

    @property
    def last_line(self) -> str:
        """The line that reports the outcome (after any progress lines)."""
        lines = self.stderr.strip().splitlines()
        return lines[-1] if lines else "(nothing)"


def _fingerprint(path: Path):
    st = os.lstat(path)
    if stat.S_ISREG(st.st_mode):
        return ("file", path.read_bytes(), stat.S_IMODE(st.st_mode))
    return (stat.S_IFMT(st.st_mode), None, None)


# permission cases as root: without the capabilities that bypass file permissions
NO_OVERRIDE = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"]


def _preexec(spec):
    def run():
        if "umask" in spec:
            os.umask(spec["umask"])
        if spec.get("stderr_closed"):
            os.close(2)
        if spec.get("stdout") == "closed":
            os.close(1)
    return run


def _wait_for_handler(proc, limit=20.0) -> None:
    """Until the process catches SIGTERM (its handler is installed), then SIGTERM."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            status = Path(f"/proc/{proc.pid}/status").read_text()
        except OSError:
            break
        caught = int(next(line for line in status.splitlines()
                          if line.startswith("SigCgt:")).split()[1], 16)
        if caught & (1 << (signal.SIGTERM - 1)):
            break
        time.sleep(0.002)
    proc.send_signal(signal.SIGTERM)


def run_case(name: str, ctx: Context, t: Path, overrides: Optional[dict] = None) -> Outcome:
    build, _, _ = CASES[name]
    spec = dict(build(t, ctx), **(overrides or {}))
    if "skip" in spec:
        return Outcome(None, "", [f"skipped: {spec['skip']}"], [])
    before = {p: _fingerprint(p) for p in spec.get("precious", [])}
    stdout = spec.get("stdout")
    out_handle = open(stdout, "wb") if stdout not in (None, "closed") else subprocess.PIPE
    argv = [ctx.python, "-c", (spec.get("prelude") or "") + ENTRY] + \
        [str(a) for a in spec["argv"]]
    if spec.get("no_override") and os.geteuid() == 0:
        if not shutil.which("setpriv"):
            return Outcome(None, "", ["skipped: root without setpriv"], [])
        argv = NO_OVERRIDE + argv
    env = ctx.env(spec.get("env"))
    try:
        proc = subprocess.Popen(argv, stdout=out_handle, env=env, cwd=spec.get("cwd"),
                                stderr=subprocess.DEVNULL if spec.get("stderr_closed")
                                else subprocess.PIPE, preexec_fn=_preexec(spec))
        term = spec.get("term_after")
        if term == "handler":
            _wait_for_handler(proc)
        elif term is not None:
            time.sleep(term)
            proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=ctx.timeout)
            err = err or b""                # None when stderr is closed
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            err = f"(still running after {ctx.timeout:.0f} s: killed)".encode()
    finally:
        if out_handle is not subprocess.PIPE:
            out_handle.close()
    notes, damage = [], []
    for path, print_before in before.items():
        if not os.path.lexists(path):
            damage.append(f"{path.name} deleted")
        elif _fingerprint(path) != print_before:
            damage.append(f"{path.name} replaced")
    if spec.get("check"):
        try:
            notes.append(spec["check"]())
        except (AssertionError, OSError, ValueError) as exc:
            damage.append(str(exc))
    if spec.get("cleanup"):
        spec["cleanup"]()
    code = None if err.startswith(b"(still running") else proc.returncode
    return Outcome(code, err.decode(errors="replace"), notes, damage)


def _cell(outcome: Outcome, t: Path) -> str:
    line = outcome.last_line.replace(str(t), "…").replace("|", "\\|")
    line = line if len(line) <= 160 else line[:160] + "…"
    extra = "; ".join(outcome.damage + outcome.notes)
    return f"{outcome.code} | `{line}`" + (f" ({extra})" if extra else "")


def table(before: Optional[str]) -> str:
    after_ctx = Context(sys.executable)
    before_ctx = Context(sys.executable, before, timeout=90.0) if before else None
    rows = ["| case | before: exit | before: last stderr line (damage) | after: exit | after: "
            "last stderr line (notes) |", "|---|---|---|---|---|"]
    for name in CASES:
        cells = []
        for ctx in ([before_ctx] if before_ctx else []) + [after_ctx]:
            t = Path(tempfile.mkdtemp(dir=ctx.root))
            # both at the same moment (0.3 s: the old code installed its handler at ~0.6 s)
            timed = {"term_after": 0.3} if name == "SIGTERM during start-up" else None
            outcome = run_case(name, ctx, t, timed)
            cells.append(_cell(outcome, t))
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--before", metavar="SITE", help="PYTHONPATH of the older checkout")
    print(table(parser.parse_args().before))
