"""Problem files: a plain-JSON description of one robust planning problem, validated.

The format is documented in ``docs/problem-format.md``.  Loading never executes anything from
the file: every value is checked for type, length, finiteness and range, and every error names
the field (``ProblemError.field``) and says what was expected.
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np

from sqp_robust.compiled import CompiledModel, load_model
from sqp_robust.models import UnknownModelError

def _problem_dir() -> Path:
    """Built-in problems are the JSON files of ``examples/`` (installed as sqp_robust.examples)."""
    import sqp_robust.examples as examples

    return Path(examples.__file__).parent
TUBE_NORMS = ("ellipsoid", "box")
SOLVE_MODES = ("nominal", "robust", "zero_order")


class ProblemError(ValueError):
    """A problem file or argument is invalid; ``field`` names where."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


@dataclass(frozen=True)
class SolverOptions:
    """Options of the SQP (:func:`sqp_robust.sqp.solve`)."""

    max_iterations: int = 100
    tolerance: float = 1e-6            # on the step (scaled) and the KKT stationarity
    constraint_tolerance: float = 1e-6
    qp_solver: str = "osqp"            # or any installed qpsolvers backend
    regularization: float = 1e-6       # added to the Gauss–Newton Hessian
    penalty: float = 100.0             # initial ℓ1 merit penalty (raised as needed)
    trust_region: float = 0.0          # > 0: box bound on the scaled step (0: none)
    line_search_steps: int = 20
    armijo: float = 1e-4
    osqp_eps: float = 1e-3            # ADMM tolerance before polishing (exact on success)
    osqp_eps_fallback: float = 1e-5   # ADMM tolerance when polishing fails
    osqp_max_iter: int = 4000
    verbose: bool = False


@dataclass(frozen=True)
class ModeSpec:
    name: str
    intervals: int
    dt_bounds: tuple[float, float]
    u_lower: np.ndarray
    u_upper: np.ndarray
    input_weights: np.ndarray
    guess_u: np.ndarray          # (N, n_u)
    guess_dt: float


@dataclass(frozen=True)
class ConstraintSpec:
    mode: str
    name: str
    robust: bool = True
    failure: Optional[str] = None   # failure mode reported by the Monte Carlo replay

    @property
    def label(self) -> str:
        return f"{self.mode}.{self.name}"


@dataclass(frozen=True)
class Problem:
    """A validated planning problem (see ``docs/problem-format.md``)."""

    name: str
    model: str
    modes: tuple[ModeSpec, ...]
    x0: np.ndarray
    p_nominal: np.ndarray
    delta_max: np.ndarray
    terminal_weights: np.ndarray
    terminal_target: np.ndarray
    constraints: tuple[ConstraintSpec, ...]
    substeps: int = 4
    tube: str = "ellipsoid"
    missed_contact_failure: str = "missed_touchdown"
    solver: SolverOptions = field(default_factory=SolverOptions)
    description: str = ""

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    def compiled_model(self) -> CompiledModel:
        return load_model(self.model)

    def with_solver(self, **changes) -> "Problem":
        return replace(self, solver=replace(self.solver, **changes))

    def to_json(self) -> dict:
        """The problem as a JSON-ready dict (round-trips through :func:`problem_from_dict`)."""
        return {
            "name": self.name, "model": self.model, "description": self.description,
            "x0": self.x0.tolist(), "substeps": self.substeps, "tube": self.tube,
            "parameters": {"nominal": self.p_nominal.tolist(),
                           "delta_max": self.delta_max.tolist()},
            "terminal_cost": {"weights": self.terminal_weights.tolist(),
                              "target": self.terminal_target.tolist()},
            "modes": [{"name": m.name, "intervals": m.intervals, "dt_bounds": list(m.dt_bounds),
                       "input_lower": m.u_lower.tolist(), "input_upper": m.u_upper.tolist(),
                       "input_weights": m.input_weights.tolist(),
                       "initial_guess": {"u": m.guess_u.tolist(), "dt": m.guess_dt}}
                      for m in self.modes],
            "constraints": [{"mode": c.mode, "name": c.name, "robust": c.robust,
                             "failure": c.failure} for c in self.constraints],
            "missed_contact_failure": self.missed_contact_failure,
            "solver": {k: getattr(self.solver, k) for k in SolverOptions.__dataclass_fields__},
        }


# ---------------------------------------------------------------------------------------
# validation helpers

_TOP_KEYS = {"name", "model", "description", "modes", "x0", "substeps", "parameters",
             "terminal_cost", "constraints", "tube", "solver", "missed_contact_failure"}
_MODE_KEYS = {"name", "intervals", "dt_bounds", "input_lower", "input_upper", "input_weights",
              "initial_guess"}
_GUESS_KEYS = {"u", "dt"}
_PARAM_KEYS = {"nominal", "delta_max"}
_TERMINAL_KEYS = {"weights", "target"}
_CONSTRAINT_KEYS = {"mode", "name", "robust", "failure"}


def _check_keys(obj: dict, allowed: set, where: str, required=()) -> None:
    if not isinstance(obj, dict):
        raise ProblemError(where or "problem", f"expected a JSON object, got {_kind(obj)}")
    for key in obj:
        if key not in allowed:
            near = difflib.get_close_matches(key, sorted(allowed), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else \
                f" (allowed: {', '.join(sorted(allowed))})"
            raise ProblemError(f"{where}.{key}" if where else key, f"unknown key{hint}")
    for key in required:
        if key not in obj:
            raise ProblemError(f"{where}.{key}" if where else key, "is required")


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(value), type(value).__name__)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(where, f"expected a number, got {_kind(value)}")
    if not math.isfinite(value):
        raise ProblemError(where, f"must be finite, got {value}")
    return float(value)


def _integer(value: Any, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProblemError(where, f"expected an integer, got {_kind(value)}")
    if value < minimum:
        raise ProblemError(where, f"must be at least {minimum}, got {value}")
    return value


def _vector(value: Any, where: str, length: int, names=None, expected: str = "") -> np.ndarray:
    """A list of ``length`` finite numbers; ``expected`` says who wants that length."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and length == 1:
        value = [value]
    if not isinstance(value, list):
        raise ProblemError(where, f"expected a list of {length} numbers, got {_kind(value)}")
    if len(value) != length:
        named = f" ({', '.join(names)})" if names else ""
        wanted = expected or f"expected {length}"
        raise ProblemError(where, f"has {len(value)} values; {wanted}{named}")
    return np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)])


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise ProblemError(where, f"expected a non-empty string, got {_kind(value)}")
    return value


def _parse_mode(entry: dict, i: int, model: CompiledModel) -> ModeSpec:
    where = f"modes[{i}]"
    _check_keys(entry, _MODE_KEYS, where, required=("name", "intervals", "initial_guess"))
    name = _string(entry["name"], f"{where}.name")
    names = [m.name for m in model.modes]
    if name not in names:
        raise ProblemError(f"{where}.name", f"unknown mode {name!r}; model {model.name} has "
                                            f"modes {', '.join(names)}")
    N = _integer(entry["intervals"], f"{where}.intervals", 1)
    n_u, unames = model.n_u, model.input_names
    bounds = _vector(entry.get("dt_bounds", [0.002, 0.05]), f"{where}.dt_bounds", 2)
    if bounds[0] <= 0:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound must be positive, got {bounds[0]}")
    if bounds[0] > bounds[1]:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound {bounds[0]} exceeds upper bound "
                                                 f"{bounds[1]}")
    u_lo = _vector(entry["input_lower"], f"{where}.input_lower", n_u, unames) \
        if "input_lower" in entry else np.full(n_u, -np.inf)
    u_hi = _vector(entry.get("input_upper"), f"{where}.input_upper", n_u, unames) \
        if "input_upper" in entry else np.full(n_u, np.inf)
    bad = np.nonzero(u_lo > u_hi)[0]
    if bad.size:
        raise ProblemError(f"{where}.input_lower", f"exceeds input_upper for input "
                                                   f"{unames[bad[0]]}")
    weights = _vector(entry.get("input_weights", [0.0] * n_u), f"{where}.input_weights", n_u,
                      unames)
    if np.any(weights < 0):
        raise ProblemError(f"{where}.input_weights", "must be non-negative")
    guess = entry["initial_guess"]
    _check_keys(guess, _GUESS_KEYS, f"{where}.initial_guess", required=("u", "dt"))
    gu = guess["u"]
    if isinstance(gu, list) and gu and isinstance(gu[0], list):
        if len(gu) != N:
            raise ProblemError(f"{where}.initial_guess.u", f"has {len(gu)} rows; expected "
                                                           f"{N} (one per interval)")
        guess_u = np.array([_vector(row, f"{where}.initial_guess.u[{k}]", n_u, unames)
                            for k, row in enumerate(gu)])
    else:
        guess_u = np.tile(_vector(gu, f"{where}.initial_guess.u", n_u, unames), (N, 1))
    guess_dt = _number(guess["dt"], f"{where}.initial_guess.dt")
    if guess_dt <= 0:
        raise ProblemError(f"{where}.initial_guess.dt", f"must be positive, got {guess_dt}")
    return ModeSpec(name, N, (float(bounds[0]), float(bounds[1])), u_lo, u_hi, weights,
                    guess_u, guess_dt)


def _parse_solver(obj: Any) -> SolverOptions:
    fields = SolverOptions.__dataclass_fields__
    _check_keys(obj, set(fields), "solver")
    values = {}
    for key, val in obj.items():
        default = fields[key].default
        where = f"solver.{key}"
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ProblemError(where, f"expected true or false, got {_kind(val)}")
            values[key] = val
        elif isinstance(default, int):
            values[key] = _integer(val, where, 1)
        elif isinstance(default, float):
            number = _number(val, where)
            if number < 0:
                raise ProblemError(where, f"must be non-negative, got {number}")
            values[key] = number
        else:
            values[key] = _string(val, where)
    return SolverOptions(**values)


def problem_from_dict(data: Any, source: str = "") -> Problem:
    """Validate a parsed problem file; raises :class:`ProblemError` naming the field."""
    _check_keys(data, _TOP_KEYS, "", required=("model", "modes", "x0", "parameters",
                                                "constraints"))
    model_name = _string(data["model"], "model")
    try:
        model = load_model(model_name)
    except UnknownModelError as exc:
        raise ProblemError("model", str(exc)) from None
    name = _string(data.get("name", model_name), "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ProblemError("description", f"expected a string, got {_kind(description)}")
    modes_raw = data["modes"]
    if not isinstance(modes_raw, list) or not modes_raw:
        raise ProblemError("modes", "expected a non-empty list of mode objects")
    modes = tuple(_parse_mode(m, i, model) for i, m in enumerate(modes_raw))
    for i in range(len(modes) - 1):
        a, b = modes[i].name, modes[i + 1].name
        if not any(t.source == a and t.target == b for t in model.transitions):
            raise ProblemError(f"modes[{i + 1}].name", f"model {model.name} has no transition "
                                                       f"{a} -> {b}")
    x0 = _vector(data["x0"], "x0", model.n_x, model.state_names,
                 f"model {model.name} has {model.n_x} states")
    substeps = _integer(data.get("substeps", 4), "substeps", 1)
    params = data["parameters"]
    _check_keys(params, _PARAM_KEYS, "parameters", required=("delta_max",))
    p_nominal = _vector(params.get("nominal", model.nominal_parameters.tolist()),
                        "parameters.nominal", model.n_p, model.parameter_names)
    delta = _vector(params["delta_max"], "parameters.delta_max", model.n_p, model.parameter_names,
                    f"model {model.name} has {model.n_p} parameters")
    if np.any(delta < 0):
        i = int(np.nonzero(delta < 0)[0][0])
        raise ProblemError(f"parameters.delta_max[{i}]", f"must be non-negative, got {delta[i]}")
    terminal = data.get("terminal_cost", {})
    _check_keys(terminal, _TERMINAL_KEYS, "terminal_cost")
    tw = _vector(terminal.get("weights", [0.0] * model.n_x), "terminal_cost.weights", model.n_x,
                 model.state_names)
    if np.any(tw < 0):
        raise ProblemError("terminal_cost.weights", "must be non-negative")
    tt = _vector(terminal.get("target", [0.0] * model.n_x), "terminal_cost.target", model.n_x,
                 model.state_names)
    cons_raw = data["constraints"]
    if not isinstance(cons_raw, list):
        raise ProblemError("constraints", f"expected a list, got {_kind(cons_raw)}")
    constraints, seen = [], set()
    planned = set(m.name for m in modes)
    for j, c in enumerate(cons_raw):
        where = f"constraints[{j}]"
        _check_keys(c, _CONSTRAINT_KEYS, where, required=("mode", "name"))
        mode = _string(c["mode"], f"{where}.mode")
        if mode not in planned:
            raise ProblemError(f"{where}.mode", f"mode {mode!r} is not in the planned sequence "
                                                f"({', '.join(m.name for m in modes)})")
        cname = _string(c["name"], f"{where}.name")
        known = model.mode(mode).constraint_names
        if cname not in known:
            near = difflib.get_close_matches(cname, known, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ProblemError(f"{where}.name", f"mode {mode} of model {model.name} has no "
                                                f"constraint {cname!r}{hint}; it has "
                                                f"{', '.join(known) or 'none'}")
        robust = c.get("robust", True)
        if not isinstance(robust, bool):
            raise ProblemError(f"{where}.robust", f"expected true or false, got {_kind(robust)}")
        failure = c.get("failure")
        if failure is not None:
            failure = _string(failure, f"{where}.failure")
        if (mode, cname) in seen:
            raise ProblemError(where, f"constraint {mode}.{cname} listed twice")
        seen.add((mode, cname))
        constraints.append(ConstraintSpec(mode, cname, robust, failure))
    tube = data.get("tube", "ellipsoid")
    if tube not in TUBE_NORMS:
        raise ProblemError("tube", f"expected one of {', '.join(TUBE_NORMS)}, got {tube!r}")
    missed = _string(data.get("missed_contact_failure", "missed_touchdown"),
                     "missed_contact_failure")
    solver = _parse_solver(data.get("solver", {}))
    return Problem(name, model_name, modes, x0, p_nominal, delta, tw, tt, tuple(constraints),
                   substeps, tube, missed, solver, description)


def builtin_problems() -> list[str]:
    return sorted(p.stem for p in _problem_dir().glob("*.json"))


def load_problem(source) -> Problem:
    """A problem from a JSON file path, or a built-in problem name (``sqp-robust list``)."""
    if isinstance(source, Problem):
        return source
    if isinstance(source, dict):
        return problem_from_dict(source)
    text_source = str(source)
    path = Path(text_source)
    if not path.suffix and not path.exists():
        if text_source not in builtin_problems():
            raise ProblemError("problem", f"no file {text_source!r} and no built-in problem of "
                                          f"that name (built-in: {', '.join(builtin_problems())})")
        path = _problem_dir() / f"{text_source}.json"
    if not path.is_file():
        raise ProblemError("problem", f"file not found: {text_source}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ProblemError("problem", f"{text_source} is not valid JSON: {exc.msg} at line "
                                      f"{exc.lineno} column {exc.colno}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError("problem", f"cannot read {text_source}: {exc}") from None
    return problem_from_dict(data, str(path))
