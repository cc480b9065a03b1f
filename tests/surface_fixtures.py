"""Files, servers, clusters, patches and checks for the cases of ``tests/surface_cases.py``.

Every check is ``check(outcome) -> note`` and raises AssertionError (its message is the damage
the table shows) when the outcome is wrong; they look at what is on disk or at stdout, never
at the code under test.
"""

from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

from case_runner import PRECIOUS, variant  # noqa: F401 (fx.variant: the cases')

PACKAGE = Path(__file__).resolve().parents[1] / "sqp_robust"
PNG = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------------------
# inputs

def slip_problem() -> Path:
    return PACKAGE / "problems" / "slip_hopper.json"


def slip_result(runner) -> Path:
    return runner.made("slip_nominal.json", ["solve", "slip_hopper", "--formulation", "nominal",
                                             "-q"])


def set_dt(value):
    def mutate(d):
        d["modes"][0]["dt"] = value
    return mutate


def widened_dt(value):
    """dt = value in mode 0, inside the result's own (widened) dt_bounds [0.002, 0.1]."""
    def mutate(d):
        d["problem_definition"]["modes"][0]["dt_bounds"] = [0.002, 0.1]
        mode = d["modes"][0]
        mode["t"] = [value * k for k in range(len(mode["t"]))]
        mode["dt"] = value
        start = mode["t"][-1]
        for later in d["modes"][1:]:
            later["t"] = [start + later["dt"] * k for k in range(len(later["t"]))]
            start = later["t"][-1]
    return mutate


def set_u(value):
    def mutate(d):
        d["modes"][1]["u"][0] = [value]
    return mutate


def zero_mass_result(d):
    d["problem_definition"]["parameters"]["nominal"][0] = 0.0


def zero_mass_problem(t: Path) -> Path:
    data = json.loads(slip_problem().read_text())
    data["parameters"]["nominal"][0] = 0.0
    path = t / "p.json"
    path.write_text(json.dumps(data))
    return path


HELPED_MODEL = '''\
"""A ball whose gravity scale comes from a helper module and restitution from a data file."""
import json
from pathlib import Path

import sympy as sp
from helpers import consts
from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model


def build_model():
    geometry = json.loads(Path(__file__).with_name("geometry.json").read_text())
    x, v, u = sp.symbols("x v u")
    k, e = sp.symbols("k e")
    rhs = sp.Matrix([v, -k * u])
    return make_model("helped_ball", states=[x, v], inputs=[u], parameters=[k, e],
                      nominal_parameters=[consts.GRAVITY_SCALE, geometry["restitution"]],
                      modes=[Mode("down", ExplicitDynamics(rhs), constraints(height=x)),
                             Mode("up", ExplicitDynamics(rhs), constraints(height=x))],
                      transitions=[Transition("down", "up", guard=x,
                                              reset=sp.Matrix([x, -e * v]))])
'''

BALL_PROBLEM = {
    "model": "helped_ball", "x0": [0.5, 0.0], "parameters": {"delta_max": [0.1, 0.05]},
    "terminal_cost": {"weights": [1.0, 0.1], "target": [0.3, 0.0]},
    "modes": [{"name": "down", "intervals": 8, "dt_bounds": [0.001, 0.05],
               "input_lower": [5], "input_upper": [15], "input_weights": [0.001],
               "initial_guess": {"u": [10], "dt": 0.0395284707521047}},
              {"name": "up", "intervals": 8, "dt_bounds": [0.001, 0.05],
               "input_lower": [5], "input_upper": [15], "input_weights": [0.001],
               "initial_guess": {"u": [10], "dt": 0.02}}],
    "constraints": [{"mode": "up", "name": "height", "failure": "ground"}]}


def helped_model(t: Path) -> tuple[Path, Path]:
    """(model file, problem): the model imports helpers/consts.py and reads geometry.json."""
    directory = t / "model"
    (directory / "helpers").mkdir(parents=True)
    (directory / "helpers" / "__init__.py").write_text("")
    (directory / "helpers" / "consts.py").write_text("GRAVITY_SCALE = 1.0\n")
    (directory / "geometry.json").write_text('{"restitution": 0.9}\n')
    (directory / "ball.py").write_text(HELPED_MODEL)
    problem = t / "ball.json"
    problem.write_text(json.dumps(BALL_PROBLEM))
    return directory / "ball.py", problem


def edit_helper(directory: Path) -> None:
    (directory / "helpers" / "consts.py").write_text("GRAVITY_SCALE = 1.5\n")


def edit_data(directory: Path) -> None:
    (directory / "geometry.json").write_text('{"restitution": 0.5}\n')


def noisy_model(t: Path) -> tuple[Path, Path]:
    """A model file that writes to file descriptor 1 while imported and while built."""
    model, problem = helped_model(t)
    source = model.read_text().replace(
        "import json\n", "import json\nimport os\nos.write(1, b'import: hello on fd 1\\n')\n", 1)
    source = source.replace("    geometry = ", "    os.write(1, b'build: hello on fd 1\\n')\n"
                                              "    geometry = ", 1)
    model.write_text(source)
    return model, problem


def old_pair(directory: Path) -> Path:
    """A directory holding an earlier sweep.json and sweep.png (PRECIOUS bytes each)."""
    directory.mkdir(parents=True)
    for name in ("sweep.json", "sweep.png"):
        (directory / name).write_bytes(PRECIOUS)
    return directory


# ---------------------------------------------------------------------------------------
# patches: Python source defining install() -> undo (case_runner)

_SWEEP_MODULE = '''
import importlib, os, shutil
def _sweep_module():
    for name in ("sqp_robust.analysis.sweep", "sqp_robust.sweep"):
        try:
            return importlib.import_module(name)
        except ImportError:
            pass
'''


def after_run_sweep(out: Path, action: str) -> str:
    """After the sweep's points ran: ``read_only_png`` or ``replace_by_file`` its --out."""
    harm = {"read_only_png": f"os.chmod(os.path.join({str(out)!r}, 'sweep.png'), 0o444)",
            "replace_by_file": f"shutil.rmtree({str(out)!r}); "
                               f"open({str(out)!r}, 'wb').write({PRECIOUS!r})"}[action]
    return _SWEEP_MODULE + f'''
def install():
    module = _sweep_module()
    run = module.run_sweep
    def run_sweep(*args, **kwargs):
        rows = run(*args, **kwargs)
        {harm}
        return rows
    module.run_sweep = run_sweep
    return lambda: setattr(module, "run_sweep", run)
'''


INT_DURING_FIRST_POINT = _SWEEP_MODULE + '''
def install():
    import os, signal
    module = _sweep_module()
    row = module._plan_row
    def interrupted_row(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        return row(*args, **kwargs)
    module._plan_row = interrupted_row
    return lambda: setattr(module, "_plan_row", row)
'''

TERM_AFTER_FIGURE = '''
def install():
    import os, signal
    import sqp_robust.plotting as plotting
    draw = plotting.sweep_figure
    def sweep_figure(*args, **kwargs):
        png = draw(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return png
    plotting.sweep_figure = sweep_figure
    return lambda: setattr(plotting, "sweep_figure", draw)
'''

TERM_BETWEEN_RENAMES = '''
def install():
    import os, signal
    replace = os.replace
    def replace_then_term(src, dst, *args, **kwargs):
        replace(src, dst, *args, **kwargs)
        if os.fspath(dst).endswith("sweep.json"):
            os.kill(os.getpid(), signal.SIGTERM)
    os.replace = replace_then_term
    return lambda: setattr(os, "replace", replace)
'''


def count_processes(path: Path) -> str:
    return f'''
def install():
    import multiprocessing.process as mp
    start = mp.BaseProcess.start
    def counted(self):
        with open({str(path)!r}, "a") as log:
            log.write("x")
        return start(self)
    mp.BaseProcess.start = counted
    return lambda: setattr(mp.BaseProcess, "start", start)
'''


# ---------------------------------------------------------------------------------------
# checks

def pair_check(out: Path, expect: str):
    """sweep.json and sweep.png: both the earlier ones (``old``) or both new (``new``)."""
    def check(outcome):
        files = [out / "sweep.json", out / "sweep.png"]
        old = [f.read_bytes() == PRECIOUS for f in files]
        state = ", ".join(f"{f.name} {'old' if o else 'new'}" for f, o in zip(files, old))
        assert old[0] == old[1], f"{state}: the pair no longer matches"
        if expect == "old":
            assert all(old), f"{state}: expected both untouched"
        else:
            assert not any(old), f"{state}: expected both replaced"
            json.loads(files[0].read_text())
            assert files[1].read_bytes()[:8] == PNG, "sweep.png is not a PNG"
        leftovers = sorted(p.name for p in out.iterdir() if p.name.startswith("."))
        assert not leftovers, f"left behind: {leftovers}"
        return f"{state}"
    return check


def cost_check(path: Path, fresh):
    """The result's cost is the one a fresh build (cache off) gives."""
    def check(outcome):
        assert path.exists(), f"{path.name} was not written"
        cost = json.loads(path.read_text())["cost"]
        if fresh is None:
            return f"{path.name}: solved, cost {cost:.6g}"
        assert abs(cost - fresh) <= 1e-9 * max(1.0, abs(fresh)), \
            f"cost {cost:.6g}, a fresh build gives {fresh:.6g} (stale generated code)"
        return f"cost {cost:.6g} = a fresh build's"
    return check


def at_once(outcome):
    assert outcome.elapsed < 8.0, f"it took {outcome.elapsed:.0f} s"
    return "no wait"


def no_traceback(outcome):
    records = sum(" - ERROR - " in line for line in outcome.lines)
    tracebacks = outcome.stderr.count("Traceback")
    assert not records and not tracebacks, \
        f"{records} ERROR records of Dask and {tracebacks} tracebacks on stderr"
    return "no Dask log record, no traceback"


def line_length(outcome):
    longest = max((len(line) for line in outcome.lines), default=0)
    assert longest <= 300, f"a {longest}-character line"
    return f"{len(outcome.lines)} line of {longest} characters"


def processes_started(path: Path):
    def check(outcome):
        count = len(path.read_text()) if path.exists() else 0
        assert count <= 2, f"{count} worker processes started"
        return f"{count} worker processes started"
    return check


def intervals_check(out: Path):
    def check(outcome):
        assert (out / "sweep.json").exists(), "no sweep.json written"
        table = json.loads((out / "sweep.json").read_text())
        (point,) = table["points"]
        assert point["set"] == {"modes[0].intervals": 16}, point["set"]
        return f"sweep.json: the point with 16 intervals, {point['nominal']['status']}"
    return check


def stdout_json(path: Path):
    def check(outcome):
        text = path.read_text()
        try:
            json.loads(text)
        except ValueError:
            raise AssertionError(f"stdout is not JSON (starts {text[:30]!r})") from None
        return "stdout: valid JSON"
    return check


# ---------------------------------------------------------------------------------------
# schedulers that are not, and a real one

BAD_ADDRESSES = {"localhost": "localhost", "not a url": "not a url", "foo": "foo://host:1",
                 "empty": ""}


class _QuietHandler(http.server.BaseHTTPRequestHandler):
    def log_message(self, *args):          # the test's stderr is not its log
        pass


class Listener:
    """A TCP port on 127.0.0.1 that is no Dask scheduler: ``silent`` (accepts, never
    answers), ``http`` (an HTTP server), ``interrupted`` (silent; Ctrl-C once connected),
    ``closed`` (nothing listens)."""

    def __init__(self, kind: str):
        self.kind, self.connected, self.signalled = kind, threading.Event(), None
        self._held: list = []
        if kind == "http":
            self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _QuietHandler)
            self.port = self.server.server_address[1]
            threading.Thread(target=self.server.serve_forever, daemon=True).start()
            return
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        if kind == "closed":
            self.server.close()
            return
        self.server.listen(8)
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            self._held.append(conn)
            self.connected.set()

    def interrupt_when_connected(self, target) -> None:
        if self.connected.wait(120):
            time.sleep(0.5)
            self.signalled = time.monotonic()
            target.send(signal.SIGINT)

    def ended_soon_after_signal(self, outcome) -> str:
        assert self.signalled is not None, "it never connected"
        took = time.monotonic() - self.signalled
        assert took < 5.0, f"it ended {took:.0f} s after Ctrl-C"
        return "ended within 5 s of Ctrl-C"

    def close(self) -> None:
        if self.kind == "http":
            self.server.shutdown()
            self.server.server_close()
        else:
            self.server.close()
        for conn in self._held:
            conn.close()


class DaskCluster:
    """``dask scheduler`` + ``dask worker`` (one thread) of an interpreter on 127.0.0.1."""

    def __init__(self, python: str, t: Path):
        self.python, self.t, self.procs = python, t, []
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.address = f"tcp://127.0.0.1:{self.port}"

    def _spawn(self, *args) -> subprocess.Popen:
        dask = Path(self.python).with_name("dask")
        command = [str(dask)] if dask.exists() else [self.python, "-m", "dask"]
        log = open(self.t / "dask.log", "ab")
        proc = subprocess.Popen(command + list(args), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, cwd=self.t)
        self.procs.append(proc)
        return proc

    def start(self) -> bool:
        self._spawn("scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                    "--no-dashboard")
        self._spawn("worker", self.address, "--nworkers", "1", "--nthreads", "1", "--host",
                    "127.0.0.1", "--no-dashboard", "--memory-limit", "0",
                    "--death-timeout", "30")
        probe = ("import sys, distributed\n"
                 "c = distributed.Client(sys.argv[1], timeout=60)\n"
                 "c.wait_for_workers(1, timeout=120)\nc.close()\n")
        done = subprocess.run([self.python, "-c", probe, self.address], capture_output=True,
                              timeout=200, cwd=self.t)
        return done.returncode == 0

    def kill_after_first_point(self, target) -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and "point 1/" not in target.stderr():
            time.sleep(0.1)
        os.killpg(self.procs[0].pid, signal.SIGKILL)

    def stop(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(timeout=30)
