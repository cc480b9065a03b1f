"""Fuzz the CLI with mutated problem (and result) files: a clean error or a valid result.

``sqp_robust/problems/slip_hopper.json`` is mutated by a seeded RNG (delete a key, change a type, wrong
lengths, NaN/Infinity literal text, negative and extreme numbers, random strings, unknown keys,
truncation, deep nesting) and fed to ``sqp-robust solve --max-iterations 2``.  Every run must
end either with exit 0/1 and a valid result JSON in ``--out``, or with exit 2, exactly one
line on stderr, no traceback and no output file.  60 cases run in-process
(:func:`sqp_robust.cli.main`), 5 through a real process, 10 mutations of the closed-loop SLIP
(``sqp_robust/problems/slip_closed_loop.json``); 20 mutated *result* files go through
``sqp-robust montecarlo``.  ``SQP_ROBUST_FUZZ_CASES=N`` runs N in-process cases instead.
"""

from __future__ import annotations

import copy
import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

from cli_runner import run as run_in_process

EXAMPLE = Path(__file__).resolve().parents[2] / "sqp_robust" / "problems" / "slip_hopper.json"
CASES = int(os.environ.get("SQP_ROBUST_FUZZ_CASES", "60"))
STATUSES = {"solved", "max_iterations", "infeasible", "failed"}
CLI = [sys.executable, "-m", "sqp_robust"]


# ---------------------------------------------------------------------------------------
# mutations

def _paths(obj, prefix=()):
    """Every (path, value) in a JSON tree, containers included (root excluded)."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) \
        if isinstance(obj, list) else ()
    for key, value in items:
        yield prefix + (key,), value
        yield from _paths(value, prefix + (key,))


def _get(obj, path):
    for key in path:
        obj = obj[key]
    return obj


def _set(obj, path, value):
    _get(obj, path[:-1])[path[-1]] = value


def _random_string(rng: random.Random) -> str:
    alphabet = "abcxyz_ 0123456789.-+eE[]{}\",:\n\t\\/é∞\x00"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 12)))


def _random_value(rng: random.Random):
    return rng.choice([
        lambda: _random_string(rng), lambda: rng.choice([True, False]), lambda: None,
        lambda: [], lambda: {}, lambda: [rng.uniform(-5, 5) for _ in range(rng.randint(1, 4))],
        lambda: {"x": 1}, lambda: rng.uniform(-1e3, 1e3), lambda: rng.randint(-5, 40),
        lambda: "slip_hopper", lambda: "stance",
    ])()


def _number_variant(rng: random.Random, value):
    if isinstance(value, int):
        return rng.choice([-value, 0, 1, -1, value + 1, value - 1, 2 * value,
                           rng.randint(-3, 40), 10 ** 6, 10 ** 9, 10 ** 30, 10 ** 400,
                           float(value), value + 0.5])
    return rng.choice([-value, 0.0, -1.0, 1e-300, 1e300, -1e300, value * 1e6, value / 1e6,
                       value * rng.uniform(0.5, 2.0), rng.uniform(-1, 1)])


def _mutate_tree(data, rng: random.Random) -> tuple[str, object]:
    """One structural mutation of the parsed problem; returns (description, new tree)."""
    data = copy.deepcopy(data)
    paths = list(_paths(data))
    kind = rng.choice(["delete", "type", "length", "number", "number", "string", "unknown key",
                       "swap", "nest"])
    if kind == "delete":
        path, _ = rng.choice(paths)
        del _get(data, path[:-1])[path[-1]]
        return f"delete {'/'.join(map(str, path))}", data
    if kind == "type":
        path, _ = rng.choice(paths)
        value = _random_value(rng)
        _set(data, path, value)
        return f"set {'/'.join(map(str, path))} = {value!r}", data
    if kind == "length":
        lists = [(p, v) for p, v in paths if isinstance(v, list) and v]
        path, value = rng.choice(lists)
        if rng.random() < 0.5:
            value.append(copy.deepcopy(rng.choice(value)))
            return f"append to {'/'.join(map(str, path))}", data
        value.pop(rng.randrange(len(value)))
        return f"pop from {'/'.join(map(str, path))}", data
    if kind == "number":
        numbers = [(p, v) for p, v in paths if isinstance(v, (int, float))
                   and not isinstance(v, bool)]
        path, value = rng.choice(numbers)
        new = _number_variant(rng, value)
        _set(data, path, new)
        big = isinstance(new, int) and abs(new) >= 10 ** 12
        shown = f"10**{len(str(new)) - 1}" if big else new
        return f"set {'/'.join(map(str, path))} = {shown}", data
    if kind == "string":
        strings = [(p, v) for p, v in paths if isinstance(v, str)]
        path, _ = rng.choice(strings)
        value = _random_string(rng)
        _set(data, path, value)
        return f"set {'/'.join(map(str, path))} = {value!r}", data
    if kind == "unknown key":
        objects = [((), data)] + [(p, v) for p, v in paths if isinstance(v, dict)]
        path, obj = rng.choice(objects)
        key = rng.choice([_random_string(rng), "substep", "x_0", "intervals ", "Name"])
        obj[key] = _random_value(rng)
        return f"add key {key!r} at /{'/'.join(map(str, path))}", data
    if kind == "swap":
        (p1, v1), (p2, v2) = rng.sample(paths, 2)
        if p1[:len(p2)] == p2 or p2[:len(p1)] == p1:
            return "no-op swap", data
        _set(data, p1, copy.deepcopy(v2))
        _set(data, p2, copy.deepcopy(v1))
        return f"swap {'/'.join(map(str, p1))} <-> {'/'.join(map(str, p2))}", data
    path, value = rng.choice(paths)
    depth = rng.choice([2, 30, 200])
    for _ in range(depth):
        value = [value]
    _set(data, path, value)
    return f"nest {'/'.join(map(str, path))} {depth} deep", data


def _mutate_text(text: str, rng: random.Random) -> tuple[str, str]:
    """A textual mutation (what a hand edit can do that JSON cannot express)."""
    kind = rng.choice(["nonfinite", "truncate", "garbage", "deep"])
    if kind == "nonfinite":
        import re

        numbers = list(re.finditer(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?", text))
        m = rng.choice(numbers)
        literal = rng.choice(["NaN", "Infinity", "-Infinity", "1e400", "-1e999"])
        return f"number at {m.start()} -> {literal}", text[:m.start()] + literal + text[m.end():]
    if kind == "truncate":
        cut = rng.randrange(len(text))
        return f"truncate at {cut}", text[:cut]
    if kind == "garbage":
        pos = rng.randrange(len(text))
        junk = rng.choice([",", "}", "]", "'", "//", "\x00", "\ufeff", "True", "None"])
        return f"insert {junk!r} at {pos}", text[:pos] + junk + text[pos:]
    depth = rng.choice([1000, 100000])
    return f"top level nested {depth} deep", "[" * depth + text + "]" * depth


def mutations(n: int, seed: int = 20261213, example: Path = EXAMPLE):
    rng = random.Random(seed)
    base_text = example.read_text()
    base = json.loads(base_text)
    out = []
    for i in range(n):
        if rng.random() < 0.75:
            what, data = _mutate_tree(base, rng)
            if rng.random() < 0.25:                       # sometimes two at once
                more, data = _mutate_tree(data, rng)
                what = f"{what}; {more}"
            try:
                text = json.dumps(data)
            except (ValueError, RecursionError):
                text = base_text
                what += " (not serialisable: original)"
        else:
            what, text = _mutate_text(base_text, rng)
        out.append((f"{i:02d}: {what}", text))
    return out


# ---------------------------------------------------------------------------------------
def _strict_json(text: str):
    def no_constant(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=no_constant)




def check_outcome(what, code, stderr, out_path: Path, kind="result"):
    if code in (0, 1):
        assert out_path.is_file(), f"{what}: exit {code} but no output; stderr: {stderr}"
        data = _strict_json(out_path.read_text())
        if kind == "result":
            assert data.get("status") in STATUSES, f"{what}: status {data.get('status')!r}"
            assert (code == 0) == (data["status"] == "solved"), f"{what}: exit {code}"
        else:
            assert {"samples", "failures", "failure_rate"} <= set(data), what
        assert "Traceback" not in stderr, f"{what}: {stderr}"
        return
    lines = stderr.strip().splitlines()
    assert code == 2, f"{what}: exit {code}; stderr: {stderr}"
    assert len(lines) == 1, f"{what}: {len(lines)} stderr lines: {stderr}"
    assert "Traceback" not in stderr and " error: " in lines[0], f"{what}: {stderr}"
    assert not out_path.exists(), f"{what}: exit 2 but {out_path.name} was written"


FUZZ = mutations(CASES + 5)
CLOSED_LOOP = mutations(10, seed=11, example=EXAMPLE.with_name("slip_closed_loop.json"))


@pytest.mark.parametrize("what, text", FUZZ[:CASES], ids=[w[:60] for w, _ in FUZZ[:CASES]])
def test_mutated_problem_gives_clean_error_or_valid_result(tmp_path, what, text):
    problem = tmp_path / "problem.json"
    problem.write_text(text)
    out = tmp_path / "result.json"
    code, stdout, stderr = run_in_process(["solve", problem, "--max-iterations", "2",
                                           "--out", out])
    assert stdout == ""
    check_outcome(what, code, stderr, out)
    assert {p.name for p in tmp_path.iterdir()} <= {"problem.json", "result.json"}


@pytest.mark.parametrize("what, text", CLOSED_LOOP, ids=[w[:60] for w, _ in CLOSED_LOOP])
def test_mutated_closed_loop_problem(tmp_path, what, text):
    """The same on the closed-loop SLIP (feedback, input tubes, x0 uncertainty fields)."""
    test_mutated_problem_gives_clean_error_or_valid_result(tmp_path, what, text)


@pytest.mark.parametrize("what, text", FUZZ[CASES:], ids=[w[:60] for w, _ in FUZZ[CASES:]])
def test_mutated_problem_through_a_real_process(tmp_path, what, text):
    problem = tmp_path / "problem.json"
    problem.write_text(text)
    out = tmp_path / "result.json"
    proc = subprocess.run(CLI + ["solve", str(problem), "--max-iterations", "2", "--out",
                                 str(out)], capture_output=True, text=True, timeout=300)
    check_outcome(what, proc.returncode, proc.stderr, out)


# ---------------------------------------------------------------------------------------
# mutated result files through `sqp-robust montecarlo`

@pytest.fixture(scope="module")
def slip_result_data(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "r.json"
    code, _, err = run_in_process(["solve", "slip_hopper", "--formulation", "nominal", "--out", path])
    assert code == 0, err
    data = json.loads(path.read_text())
    # keep the file small: the replay reads modes (name, dt, t, u), constraints, the problem
    for mode in data["modes"]:
        mode.pop("Pi_points", None)
    data.pop("history", None)
    return data


def _result_mutations(data, n=20, seed=7):
    rng = random.Random(seed)
    out = []
    for i in range(n):
        what, mutated = _mutate_tree(data, rng)
        out.append((f"{i:02d}: {what}", mutated))
    return out


def test_mutated_result_files_through_montecarlo(tmp_path, slip_result_data):
    failures = []
    for what, data in _result_mutations(slip_result_data):
        path = tmp_path / "r.json"
        try:
            path.write_text(json.dumps(data))
        except (ValueError, RecursionError):
            continue
        out = tmp_path / "mc.json"
        if out.exists():
            out.unlink()
        code, _, stderr = run_in_process(["montecarlo", path, "--samples", "4", "--quiet",
                                          "--out", out])
        try:
            check_outcome(what, code, stderr, out, kind="montecarlo")
        except AssertionError as exc:
            failures.append(str(exc))
    assert not failures, "\n".join(failures)


# ---------------------------------------------------------------------------------------
# mutated result, sensitivity and Monte Carlo files through `montecarlo` and `plot`, with
# absurd but finite values too; an output that existed before must stay byte-identical

FILE_CASES = int(os.environ.get("SQP_ROBUST_FUZZ_FILES", "12"))
PRECIOUS = b"precious: an earlier output that must survive\n"
ABSURD = [1e308, -1e308, 1e300, 5e-324, -5e-324, 1e17, -1e17, 10 ** 400, -10 ** 400,
          float("nan"), float("inf"), None, True, "1.5", [], {}, 0, -1]


def _absurd(data, rng: random.Random):
    data = copy.deepcopy(data)
    numbers = [(p, v) for p, v in _paths(data) if isinstance(v, (int, float))
               and not isinstance(v, bool)]
    path, _ = rng.choice(numbers)
    value = rng.choice(ABSURD)
    _set(data, path, value)
    shown = "10**400" if isinstance(value, int) and abs(value) > 10 ** 20 else repr(value)
    return f"set {'/'.join(map(str, path))} = {shown}", data


def _nested(data, rng: random.Random):
    data = copy.deepcopy(data)
    path, value = rng.choice(list(_paths(data)))
    for _ in range(600):
        value = [value]
    _set(data, path, value)
    return f"nest {'/'.join(map(str, path))} 600 deep", data


def file_mutations(data, n: int, seed: int):
    """Structural mutations (as for problems), absurd numbers anywhere, deep nesting."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        pick = rng.random()
        mutate = _mutate_tree if pick < 0.45 else _absurd if pick < 0.92 else _nested
        what, mutated = mutate(data, rng)
        try:
            text = json.dumps(mutated)
        except (ValueError, RecursionError):
            continue
        out.append((f"{i:02d}: {what}", text))
    return out


def _outcome_keeps_output(what, code, stderr, out: Path, kind: str):
    """Exit 0 with a valid new output, or exit 2: one line, the old output byte-identical."""
    assert "Traceback" not in stderr, f"{what}: {stderr}"
    if code == 0:
        if kind == "png":
            assert out.read_bytes().startswith(b"\x89PNG"), f"{what}: not a PNG"
        else:
            assert {"samples", "failures", "failure_rate"} <= set(_strict_json(
                out.read_text())), what
        return
    lines = stderr.strip().splitlines()
    assert code == 2, f"{what}: exit {code}; stderr: {stderr}"
    assert len(lines) == 1 and " error: " in lines[0], f"{what}: {stderr}"
    assert out.read_bytes() == PRECIOUS, f"{what}: exit 2 but {out.name} changed"


def _fuzz_files(tmp_path, cases, argv_of, out_name, kind):
    failures = []
    for what, text in cases:
        path = tmp_path / "input.json"
        path.write_text(text)
        out = tmp_path / out_name
        out.write_bytes(PRECIOUS)
        code, stdout, stderr = run_in_process(argv_of(path, out))
        try:
            assert stdout == "", f"{what}: stdout {stdout[:80]!r}"
            _outcome_keeps_output(what, code, stderr, out, kind)
            left = {p.name for p in tmp_path.iterdir()} - {"input.json", out_name, "mc.json",
                                                           "r.json"}
            assert not left, f"{what}: left behind {left}"
        except AssertionError as exc:
            failures.append(str(exc))
    assert not failures, "\n".join(failures)


@pytest.fixture(scope="module")
def report_files(tmp_path_factory):
    """A slim nominal SLIP result, its Monte Carlo report (8 trials), a sensitivity report."""
    base = tmp_path_factory.mktemp("reports")
    code, _, err = run_in_process(["solve", "slip_hopper", "--formulation", "nominal", "--out",
                                   base / "r.json"])
    assert code == 0, err
    result = json.loads((base / "r.json").read_text())
    for mode in result["modes"]:
        for key in ("theta_points", "Pi_points", "x_points", "t_points"):
            mode.pop(key, None)
    result.pop("history", None)
    (base / "r.json").write_text(json.dumps(result))
    code, _, err = run_in_process(["montecarlo", base / "r.json", "--samples", "8", "--quiet",
                                   "--out", base / "mc.json"])
    assert code == 0, err
    code, _, err = run_in_process(["sensitivity", "slip_hopper", "--perturb", "1.1,110",
                                   "--out", base / "s.json"])
    assert code == 0, err
    return {name: json.loads((base / name).read_text()) for name in ("r.json", "mc.json",
                                                                   "s.json")}


def test_mutated_results_through_montecarlo_keep_the_old_report(tmp_path, report_files):
    _fuzz_files(tmp_path, file_mutations(report_files["r.json"], FILE_CASES, seed=14),
                lambda path, out: ["montecarlo", path, "--samples", "4", "--quiet", "--out",
                                   out], "out.json", "json")


def test_mutated_results_through_plot_keep_the_old_figure(tmp_path, report_files):
    _fuzz_files(tmp_path, file_mutations(report_files["r.json"], FILE_CASES, seed=15),
                lambda path, out: ["plot", path, "-o", out], "fig.png", "png")


def test_mutated_sensitivity_reports_through_plot(tmp_path, report_files):
    _fuzz_files(tmp_path, file_mutations(report_files["s.json"], FILE_CASES, seed=16),
                lambda path, out: ["plot", path, "-o", out], "fig.png", "png")


def test_mutated_montecarlo_reports_through_plot(tmp_path, report_files):
    (tmp_path / "r.json").write_text(json.dumps(report_files["r.json"]))
    _fuzz_files(tmp_path, file_mutations(report_files["mc.json"], FILE_CASES, seed=17),
                lambda path, out: ["plot", tmp_path / "r.json", "--montecarlo", path, "-o",
                                   out], "fig.png", "png")


if __name__ == "__main__":                           # list the cases
    for what, _ in FUZZ:
        print(what)


# ---------------------------------------------------------------------------------------
# regressions: what the fuzzer found (SQP_ROBUST_FUZZ_CASES=600, seed 1)

# Regression (fixed): core: huge-but-finite bounds (a user's 1e300 for 'unbounded') make the
# SQP's variable scaling ub − lb overflow the scaled Hessian, and an overflowing linearisation
# (x0 = −1e300) reaches OSQP setup, which raises OSQPException(4) instead of the solve ending
# with status 'failed' (sqp.solve scale; qp.solve)


def _extreme(mutate):
    data = json.loads(EXAMPLE.read_text())
    mutate(data)
    return json.dumps(data)


@pytest.mark.parametrize("what, text", [
    ("input_lower = -1e300", _extreme(lambda d: d["modes"][0]["input_lower"].__setitem__(
        0, -1e300))),
    ("dt_bounds upper = 1e300", _extreme(lambda d: d["modes"][1]["dt_bounds"].__setitem__(
        1, 1e300))),
    ("x0 velocity = -1e300", _extreme(lambda d: d["x0"].__setitem__(1, -1e300))),
], ids=["input_lower", "dt_bounds", "x0"])
def test_regression_extreme_values_end_in_a_status_not_an_osqp_exception(tmp_path, what, text):
    problem = tmp_path / "problem.json"
    problem.write_text(text)
    out = tmp_path / "result.json"
    code, _, stderr = run_in_process(["solve", problem, "--max-iterations", "2", "--out", out])
    check_outcome(what, code, stderr, out)
