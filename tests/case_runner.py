"""Running an adversarial case of the CLI and describing its outcome (docs/hardening.md).

A case is a builder ``build(t, runner) -> spec`` that prepares files in its own temporary
directory ``t`` and returns a dict:

``argv``
    the command line (without ``sqp-robust``);
``precious``
    paths that must stay byte-identical (a file that was missing must stay missing);
``check``
    ``check() -> note``: raises AssertionError (the message becomes the damage) when the
    outcome is wrong;
``env``, ``cwd``
    extra environment variables and the working directory of the run;
``patch``
    Python source defining ``install()`` (which may return an ``undo()``): run before
    ``main`` — in a real process as a prelude, in this process around the call;
``during``
    ``during(target)`` run while the command runs (``target.send(signal)``,
    ``target.stderr()``), e.g. a signal at a chosen moment;
``process``
    run it in a real process even when the runner is in-process (stdout at the level of
    file descriptors, dropped capabilities, a cluster);
``no_override``
    as root, run without the capabilities that bypass file permissions (a real process);
``cpus``
    the CPUs the run may use (its affinity), so that a count in a message does not depend
    on the machine;
``stdout``
    a file that receives stdout; ``timeout``, ``cleanup``, ``skip``.

:class:`Runner` runs the checkout under test in this process (``python=None``, through
:func:`sqp_robust.cli.main`) or any interpreter through a real process (the *before* column:
``/work/wt-base/.venv/bin/python``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

ENTRY = "import sys\nfrom sqp_robust.cli import main\nsys.exit(main(sys.argv[1:]))\n"
NO_OVERRIDE = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"]
PRECIOUS = b"precious: an earlier output that must survive\n"


def child_env(root: Path, pythonpath: Optional[str] = None, extra=None) -> dict:
    """The environment of a real-process run: this one without PYTHONPATH and
    PYTHONIOENCODING (``pythonpath`` instead), matplotlib's config under ``root``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONIOENCODING")}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    env["MPLCONFIGDIR"] = str(root / "mpl")
    env.update(extra or {})
    return env


def variant(t: Path, source: Path, mutate, name="r_bad.json") -> Path:
    """A copy of the JSON file ``source`` in ``t``, changed by ``mutate(data)``."""
    data = json.loads(source.read_text())
    mutate(data)
    path = t / name
    path.write_text(json.dumps(data))
    return path


def small_tmpfs(t: Path, size_kib: int, filler_kib: int):
    """A tmpfs of ``size_kib`` at t/small, ``filler_kib`` of it taken by a file ``filler``:
    (mount point, unmount()) or None where mounting is not allowed."""
    mount = t / "small"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs",
                           str(mount)], capture_output=True)
    if done.returncode != 0:
        return None
    with open(mount / "filler", "wb") as filler:
        try:
            filler.write(b"x" * (filler_kib * 1024))
        except OSError:
            pass
    return mount, lambda: subprocess.run(["umount", str(mount)], capture_output=True)


@dataclass
class Runner:
    """Where cases run: this process (``python`` None) or ``python`` in a real process."""

    python: Optional[str] = None
    pythonpath: Optional[str] = None
    root: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="sqp25-")))
    timeout: float = 300.0
    cache: dict = field(default_factory=dict)

    @property
    def inprocess(self) -> bool:
        return self.python is None

    @property
    def interpreter(self) -> str:
        return self.python or sys.executable

    def env(self, extra=None) -> dict:
        return child_env(self.root, self.pythonpath, extra)

    def cli(self, argv, env=None) -> tuple[int, str, str]:
        """A preparation step with the code under test: (exit code, stdout, stderr)."""
        argv = [str(a) for a in argv]
        if self.inprocess:
            with _environment(env or {}):
                return _main(argv)
        proc = subprocess.run([self.interpreter, "-c", ENTRY] + argv, capture_output=True,
                              text=True, env=self.env(env), timeout=self.timeout,
                              cwd=self.root)     # not this checkout: `-c` imports from cwd
        return proc.returncode, proc.stdout, proc.stderr

    def made(self, name: str, argv) -> Path:
        """A file made once by the code under test (``argv`` gets ``--out``)."""
        if name not in self.cache:
            path = self.root / "made" / name
            path.parent.mkdir(exist_ok=True)
            code, _, err = self.cli(list(argv) + ["--out", path])
            assert code in (0, 1) and path.is_file(), err
            self.cache[name] = path
        return self.cache[name]


@dataclass
class Outcome:
    code: Optional[int]         # None: killed after the timeout
    stderr: str
    stdout: str
    notes: list
    damage: list
    elapsed: float
    argv: tuple = ()

    @property
    def lines(self) -> list[str]:
        return self.stderr.strip().splitlines()


# ---------------------------------------------------------------------------------------
# running

def _main(argv) -> tuple[int, str, str]:
    from sqp_robust import cli
    from sqp_robust.compiled import usermodel

    usermodel._CACHE.clear()                # as in a fresh process
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


@contextlib.contextmanager
def _environment(extra: dict):
    saved = {k: os.environ.get(k) for k in extra}
    os.environ.update({k: str(v) for k, v in extra.items()})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _patched(source: Optional[str]):
    if not source:
        yield
        return
    namespace: dict = {}
    exec(source, namespace)  # noqa: S102 - a test's own patch
    undo = namespace["install"]()
    try:
        yield
    finally:
        if callable(undo):
            undo()


class _Target:
    """What ``during`` may act on: the running command."""

    def __init__(self, send, stderr):
        self.send, self.stderr = send, stderr


def _fingerprint(path: Path):
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return ("missing", None, None)
    if stat.S_ISREG(st.st_mode):
        return ("file", path.read_bytes(), stat.S_IMODE(st.st_mode))
    if stat.S_ISDIR(st.st_mode):
        return ("dir", tuple(sorted(p.name for p in path.iterdir())), None)
    return (stat.S_IFMT(st.st_mode), None, None)


def run_case(build, runner: Runner, t: Path) -> Outcome:
    spec = build(t, runner)
    if "skip" in spec:
        return Outcome(None, "", "", [f"skipped: {spec['skip']}"], [], 0.0)
    before = {Path(p): _fingerprint(Path(p)) for p in spec.get("precious", [])}
    start = time.monotonic()
    try:
        if runner.inprocess and not spec.get("process") and not spec.get("no_override"):
            code, out, err = _run_inprocess(spec)
        else:
            code, out, err = _run_process(spec, runner)
        elapsed = time.monotonic() - start
        notes, damage = [], []
        for path, print_before in before.items():
            now = _fingerprint(path)
            if now != print_before:
                damage.append(f"{path.name} " + ("deleted" if now[0] == "missing" else
                                                 "created" if print_before[0] == "missing"
                                                 else "replaced"))
        if spec.get("check"):
            try:
                note = spec["check"](Outcome(code, err, out, [], [], elapsed))
                if note:
                    notes.append(note)
            except (AssertionError, OSError, ValueError) as exc:
                damage.append(str(exc))
    finally:
        if spec.get("cleanup"):
            spec["cleanup"]()
    return Outcome(code, err, out, notes, damage, elapsed, tuple(map(str, spec["argv"])))


def _run_inprocess(spec) -> tuple[int, str, str]:
    from sqp_robust import cli
    from sqp_robust.compiled import usermodel

    usermodel._CACHE.clear()
    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    helper = None
    with _environment(spec.get("env", {})), _patched(spec.get("patch")):
        if spec.get("during"):
            target = _Target(lambda sig: os.kill(os.getpid(), sig), err.getvalue)
            helper = threading.Thread(target=spec["during"], args=(target,), daemon=True)
        try:
            if spec.get("cwd"):
                os.chdir(spec["cwd"])
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                if helper is not None:
                    helper.start()
                code = cli.main([str(a) for a in spec["argv"]])
        finally:
            os.chdir(cwd)
            if helper is not None:
                helper.join(timeout=30)
    return code, out.getvalue(), err.getvalue()


def _run_process(spec, runner: Runner) -> tuple[Optional[int], str, str]:
    source = spec.get("patch")
    prelude = f"{source}\ninstall()\n" if source else ""
    argv = [runner.interpreter, "-c", prelude + ENTRY] + [str(a) for a in spec["argv"]]
    if spec.get("no_override") and os.geteuid() == 0:
        argv = NO_OVERRIDE + argv
    cpus = spec.get("cpus")

    def preexec():
        if cpus and hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:cpus])

    workdir = Path(tempfile.mkdtemp(dir=runner.root))
    err_path, out_path = workdir / "stderr.txt", Path(spec.get("stdout") or workdir / "out")
    with open(err_path, "wb") as err_file, open(out_path, "wb") as out_file:
        proc = subprocess.Popen(argv, stdout=out_file, stderr=err_file,
                                cwd=spec.get("cwd") or workdir,
                                env=runner.env(spec.get("env")), preexec_fn=preexec)
        try:
            if spec.get("during"):
                spec["during"](_Target(proc.send_signal,
                                       lambda: err_path.read_text(errors="replace")))
            code = proc.wait(timeout=spec.get("timeout", runner.timeout))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            code = None
    err = err_path.read_text(errors="replace")
    out = out_path.read_text(errors="replace")
    shutil.rmtree(workdir, ignore_errors=True)
    if code is None:
        err += f"\n(still running after {spec.get('timeout', runner.timeout):.0f} s: killed)"
    return code, out, err


# ---------------------------------------------------------------------------------------
# describing

_PROGRESS = ("sweep: point ",)      # how far a run got before a signal depends on timing
_TIMES = re.compile(r"\b\d+\.\d+ s\b")
_STAMP = re.compile(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+")
_HEX = re.compile(r"0x[0-9a-f]{6,}")
_PORT = re.compile(r"(127\.0\.0\.1|localhost):(3[2-9]\d{3}|[4-6]\d{4})\b")   # ephemeral
_KEY = re.compile(r"model-[0-9a-f]{32}\.py")
# a violation at round-off (below 1e-12) changes its digits with any change of the path
_ROUNDOFF = re.compile(r"\b\d\.\d+e-(1[3-9]|[2-9]\d)\b")


def normalise(text: str, t: Path, runner: Runner) -> str:
    """A line as the docs show it: temporary directories as …, times as … s, no addresses,
    round-off as <1e-12."""
    for root in (str(t), str(runner.root), tempfile.gettempdir()):
        text = text.replace(root, "…")
    text = _PORT.sub(r"\1:PORT", text)
    text = _STAMP.sub("…", _HEX.sub("0x…", _TIMES.sub("… s", text)))
    text = _KEY.sub("model-KEY.py", text)
    return _ROUNDOFF.sub("<1e-12", text)


def record(outcome: Outcome, t: Path, runner: Runner) -> dict:
    """An outcome as stored and shown: exit code, every stderr line and every note about the
    disk, normalised (temporary paths, times, ports); :func:`summary` makes the cells."""
    lines = [normalise(line, t, runner) for line in outcome.lines]
    code = outcome.code
    if code is None and lines and lines[-1].startswith("(still running"):
        code = lines.pop().strip("()")          # "still running after 60 s: killed"
    return {"code": code, "lines": lines,
            "disk": [normalise(note, t, runner) for note in outcome.damage + outcome.notes]}


def summary(recorded: dict) -> dict:
    """The cells of a recorded outcome: stderr's first line, how many more lines and the last
    (per-point progress lines not counted), what is on disk."""
    lines = [line for line in recorded["lines"] if not line.startswith(_PROGRESS)]
    return {"code": recorded["code"], "first": lines[0] if lines else "(nothing)",
            "more": max(0, len(lines) - 1), "last": lines[-1] if len(lines) > 1 else "",
            "disk": "; ".join(recorded["disk"]) or "—"}


def command_line(outcome: Outcome, t: Path, runner: Runner) -> str:
    """The case's command as a user would type it in the case's directory."""
    import shlex

    words = []
    for arg in outcome.argv:
        for prefix in (f"{t}{os.sep}", f"{runner.root}{os.sep}made{os.sep}", str(t)):
            arg = arg.replace(prefix, "")
        name = os.path.basename(arg)
        if len(name) > 60:
            arg = arg.replace(name, f"{name[:4]}…({len(name)} characters)")
        words.append(shlex.quote(normalise(arg, t, runner)))
    return "sqp-robust " + " ".join(words)


def cell(recorded: dict) -> str:
    """Markdown cells: exit | stderr | on disk."""
    description = summary(recorded)
    text = f"`{_short(description['first'])}`".replace("|", "\\|")
    if description["more"]:
        text += f" (+{description['more']} more line{'s' if description['more'] > 1 else ''}"
        if description["last"]:
            text += f"; last: `{_short(description['last'])}`".replace("|", "\\|")
        text += ")"
    return f"{description['code']} | {text} | {description['disk'].replace('|', '/')}"


def _short(line: str, keep: int = 220) -> str:
    return line if len(line) <= keep else line[:keep] + "…"


# ---------------------------------------------------------------------------------------
# a table of cases, before and after (tests/surface_cases.py, tests/issue34_cases.py)

@dataclass(frozen=True)
class CaseTable:
    """``cases`` ({name: (build, exit code, text, "first"|"last")}) with their "before"
    (``before``: JSON measured on an older checkout) and the generated table in ``doc``
    between the lines ``begin`` and ``end``."""

    cases: dict
    before: Path
    doc: Path
    begin: str
    end: str

    def run_all(self, runner: Runner, names=None) -> dict:
        """{case: (outcome, description)} of every case run with ``runner``."""
        found = {}
        for name in names or self.cases:
            t = Path(tempfile.mkdtemp(dir=runner.root))
            outcome = run_case(self.cases[name][0], runner, t)
            found[name] = (outcome, dict(record(outcome, t, runner),
                                         command=command_line(outcome, t, runner)))
        return found

    def table(self, after: dict, before: dict) -> str:
        rows = [self.begin, "",
                "| case | before: exit | before: stderr | before: on disk | after: exit | "
                "after: stderr | after: on disk |", "|---|---|---|---|---|---|---|"]
        for name in self.cases:
            old = before.get(name)
            old_cells = cell(old) if old else "— | (not measured) | —"
            command = after[name]["command"].replace("|", "\\|")
            rows.append(f"| {name}: `{command}` | {old_cells} | {cell(after[name])} |")
        return "\n".join(rows + ["", self.end])

    def committed_table(self) -> str:
        text = self.doc.read_text()
        return text[text.index(self.begin):text.index(self.end) + len(self.end)]

    def write_docs(self, rendered: str) -> None:
        text = self.doc.read_text()
        self.doc.write_text(text[:text.index(self.begin)] + rendered +
                            text[text.index(self.end) + len(self.end):])

    def load_before(self) -> dict:
        return json.loads(self.before.read_text())["cases"] if self.before.exists() else {}

    def main(self, argv) -> None:
        """``--write-docs`` (rewrite the table), ``--measure-before PYTHON [--case NAME]``
        (the "before" column), else print the table."""
        import argparse

        parser = argparse.ArgumentParser()
        parser.add_argument("--write-docs", action="store_true")
        parser.add_argument("--measure-before", metavar="PYTHON")
        parser.add_argument("--case", action="append")
        args = parser.parse_args(argv)
        if args.measure_before:
            runner = Runner(args.measure_before, timeout=60.0)
            found = {name: {k: v for k, v in d.items() if k != "command"}
                     for name, (_, d) in self.run_all(runner, args.case).items()}
            data = {"python": args.measure_before, "measured": time.strftime("%Y-%m-%d"),
                    "cases": dict(self.load_before(), **found)}
            self.before.parent.mkdir(exist_ok=True)
            self.before.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n")
            return
        after = {name: d for name, (_, d) in self.run_all(Runner()).items()}
        rendered = self.table(after, self.load_before())
        if args.write_docs:
            self.write_docs(rendered)
        else:
            print(rendered)


def check_case(outcome: Outcome, code, expected: str, where: str) -> None:
    """A case's outcome as its table expects: the exit code, nothing damaged, no traceback,
    ``expected`` in the first (``where="first"``) or last stderr line, at most one line that
    reports (``sqp-robust …``) — for an error, the last one.  A case that could not run
    here is skipped (pytest.skip)."""
    if outcome.code is None and outcome.notes[:1] and outcome.notes[0].startswith("skipped"):
        import pytest

        pytest.skip(outcome.notes[0])
    assert outcome.code == code, (outcome.code, outcome.stderr)
    assert not outcome.damage, outcome.damage
    assert "Traceback" not in outcome.stderr, outcome.stderr
    lines = outcome.lines
    assert lines, "nothing on stderr"
    assert expected in (lines[0] if where == "first" else lines[-1]), outcome.stderr
    reports = [line for line in lines if line.startswith("sqp-robust")]
    assert len(reports) <= 1, outcome.stderr
    if code not in (0, 1):
        assert len(reports) == 1 and reports[0] == lines[-1], outcome.stderr
