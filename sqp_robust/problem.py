"""Problem files: a plain-JSON description of one robust planning problem, validated.

The format is documented in ``docs/problem-format.md``; the checks in ``docs/hardening.md``.
Loading never executes anything from the file: every value is checked for type, length,
finiteness and range, and every error names the field (``ProblemError.field``) and says what
was expected, in one line (``x0: has 3 values; model slip_hopper has 2 states (z, zdot)``).

A problem normally names a built-in model.  A model of the user's own (a Python model file,
:func:`sqp_robust.usermodel.load_model_file`) is passed as ``model=`` to :func:`load_problem`
or :func:`problem_from_dict`; the Problem then carries it in ``model_override`` (not
serialised: ``to_json`` still writes only the model's name).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np

from sqp_robust.compiled import CompiledModel, load_model
from sqp_robust.io import MAX_PROBLEM_BYTES, JSONInputError, read_json
from sqp_robust.models import UnknownModelError


def _problem_dir() -> Path:
    """Built-in problems are the JSON files of ``examples/`` (installed as sqp_robust.examples)."""
    import sqp_robust.examples as examples

    return Path(examples.__file__).parent


TUBE_NORMS = ("ellipsoid", "box")
SOLVE_MODES = ("nominal", "robust", "zero_order")

# sanity limits (docs/hardening.md): far above any real problem, low enough that a typo
# (an extra digit) is an error rather than an hour of swapping
MAX_INTERVALS = 100_000
MAX_SUBSTEPS = 1_000
MAX_PLAN_BYTES = 2 * 2 ** 30      # estimated memory of the second-order sensitivities ∂Θ/∂z


class ProblemError(ValueError):
    """A problem file or argument is invalid; ``field`` names where."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.detail = message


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


# (lower bound, lower bound inclusive?, upper bound) of the numeric solver options
_SOLVER_RANGES = {
    "max_iterations": (1, True, None), "line_search_steps": (1, True, None),
    "osqp_max_iter": (1, True, None),
    "tolerance": (0.0, False, None), "constraint_tolerance": (0.0, False, None),
    "regularization": (0.0, True, None), "penalty": (0.0, False, None),
    "trust_region": (0.0, True, None), "armijo": (0.0, False, 1.0),
    "osqp_eps": (0.0, False, None), "osqp_eps_fallback": (0.0, False, None),
}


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
class FeedbackSpec:
    """A tracking law u = u_ff + K (x_ref − x) around the plan (paper eqs. 2, 4).

    ``kind`` is ``"lqr"`` (time-varying LQR along the nominal trajectory, recomputed every SQP
    iteration from ``state_weights`` and ``input_weights``) or ``"gain"`` (a constant K per
    mode, ``gains``: mode → (n_u, n_x); modes not listed are open loop).
    """

    kind: str
    state_weights: Optional[np.ndarray] = None
    input_weights: Optional[np.ndarray] = None
    gains: tuple[tuple[str, np.ndarray], ...] = ()

    def gain_of(self, mode: str) -> Optional[np.ndarray]:
        return dict(self.gains).get(mode)

    def to_json(self) -> dict:
        if self.kind == "lqr":
            return {"type": "lqr", "state_weights": self.state_weights.tolist(),
                    "input_weights": self.input_weights.tolist()}
        return {"type": "gain", "gains": {m: K.tolist() for m, K in self.gains}}


@dataclass(frozen=True)
class Problem:
    """A validated planning problem (see ``docs/problem-format.md``).

    ``model_override`` is a compiled model of the user's own (``--model-file``); when set,
    :meth:`compiled_model` returns it instead of the built-in model named ``model``.  It is
    not serialised and not compared.
    """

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
    model_override: Optional[CompiledModel] = field(default=None, compare=False, repr=False)
    feedback: Optional[FeedbackSpec] = None
    x0_delta: Optional[np.ndarray] = None     # initial-state uncertainty half-widths (Remark 2)
    input_tubes: bool = True                  # tighten input bounds by ρ_u under feedback

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    def compiled_model(self) -> CompiledModel:
        if self.model_override is not None:
            return self.model_override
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
            **({"feedback": self.feedback.to_json()} if self.feedback else {}),
            **({"initial_state_uncertainty": {"delta_max": self.x0_delta.tolist()}}
               if self.x0_delta is not None else {}),
            "input_tubes": self.input_tubes,
        }


# ---------------------------------------------------------------------------------------
# validation helpers

_TOP_KEYS = {"feedback", "initial_state_uncertainty", "input_tubes",
             "name", "model", "description", "modes", "x0", "substeps", "parameters",
             "terminal_cost", "constraints", "tube", "solver", "missed_contact_failure"}
_MODE_KEYS = {"name", "intervals", "dt_bounds", "input_lower", "input_upper", "input_weights",
              "initial_guess"}
_GUESS_KEYS = {"u", "dt"}
_PARAM_KEYS = {"nominal", "delta_max"}
_TERMINAL_KEYS = {"weights", "target"}
_CONSTRAINT_KEYS = {"mode", "name", "robust", "failure"}


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[:limit] + "…"


def _key_path(where: str, key: str) -> str:
    """``where.key`` (or ``where["odd key"]`` for keys that are not plain names)."""
    if isinstance(key, str) and key.isidentifier():
        return f"{where}.{key}" if where else key
    return f"{where or 'problem'}[{_short(str(key))!r}]"


def _number_text(value) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "Infinity" if value > 0 else "-Infinity"
        return repr(value)
    text = str(value)
    return text if len(text) <= 20 else f"an integer of {len(text.lstrip('-'))} digits"


def _kind(value: Any) -> str:
    """What a JSON value is, for messages: ``a string ('abc')``, ``the number 1.5``, …"""
    if isinstance(value, bool):
        return f"a boolean ({'true' if value else 'false'})"
    if value is None:
        return "null"
    if isinstance(value, (int, float)):
        return f"the number {_number_text(value)}"
    if isinstance(value, str):
        return f"a string ({_short(value, 30)!r})"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    return type(value).__name__


def _check_keys(obj: Any, allowed: set, where: str, required=()) -> None:
    if not isinstance(obj, dict):
        raise ProblemError(where or "problem", f"expected a JSON object, got {_kind(obj)}")
    for key in obj:
        if key not in allowed:
            hint = _suggest(str(key), allowed) or f" (allowed: {', '.join(sorted(allowed))})"
            raise ProblemError(_key_path(where, key), f"unknown key{hint}")
    for key in required:
        if key not in obj:
            raise ProblemError(_key_path(where, key), "is required")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(where, f"expected a number, got {_kind(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        extra = " (NaN and Infinity are not JSON numbers)" if isinstance(value, float) and \
            not math.isfinite(value) else ""
        raise ProblemError(where, f"must be a finite number, got {_number_text(value)}{extra}")
    return number


def _integer(value: Any, where: str, minimum: int, maximum: Optional[int] = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        hint = " (write it without a decimal point or exponent)" if \
            isinstance(value, float) and math.isfinite(value) and value == int(value) else ""
        raise ProblemError(where, f"expected an integer, got {_kind(value)}{hint}")
    if value < minimum:
        raise ProblemError(where, f"must be at least {minimum}, got {_number_text(value)}")
    if maximum is not None and value > maximum:
        raise ProblemError(where, f"must be at most {maximum}, got {_number_text(value)}")
    return value


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _vector(value: Any, where: str, length: int, names=None, expected: str = "") -> np.ndarray:
    """A list of ``length`` finite numbers; ``expected`` says who wants that length."""
    named = f" ({', '.join(names)})" if names else ""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and length == 1:
        value = [value]
    if not isinstance(value, list):
        raise ProblemError(where, f"expected a list of {_plural(length, 'number')}{named}, "
                                  f"got {_kind(value)}")
    if len(value) != length:
        wanted = expected or f"expected {length}"
        raise ProblemError(where, f"has {_plural(len(value), 'value')}; {wanted}{named}")
    return np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)], dtype=float)


def _bounds(value: Any, where: str, length: int, names, expected: str, sign: int) -> np.ndarray:
    """Input bounds: absent, or a list whose entries are numbers or null (unbounded).

    An unbounded entry is also accepted as the float −∞ (lower) / +∞ (upper): that is what
    :meth:`Problem.to_json` holds, and JSON output writes it as null.
    """
    unbounded = sign * np.inf
    if value is None:
        return np.full(length, unbounded)
    if not isinstance(value, list):
        return _vector(value, where, length, names, expected)
    free = [v is None or (isinstance(v, float) and v == unbounded) for v in value]
    out = _vector([0.0 if f else v for f, v in zip(free, value)], where, length, names, expected)
    out[np.array(free, dtype=bool)] = unbounded
    return out


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        what = "an empty string" if value == "" else _kind(value)
        raise ProblemError(where, f"expected a non-empty string, got {what}")
    return value


def _list(value: Any, where: str, what: str) -> list:
    if not isinstance(value, list):
        raise ProblemError(where, f"expected a list of {what}, got {_kind(value)}")
    return value


def _suggest(name: str, known) -> str:
    """`` (did you mean 'x'?)``: a known name that extends ``name`` (``max_iter`` →
    ``max_iterations``), else the closest by difflib, else nothing."""
    known = sorted(str(k) for k in known)
    longer = [k for k in known if len(name) >= 3 and k.startswith(name)]
    near = sorted(longer, key=len)[:1] or difflib.get_close_matches(name, known, n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""


def available_qp_solvers() -> tuple[str, ...]:
    """``osqp`` (built in) and every installed ``qpsolvers`` backend."""
    try:
        import qpsolvers
        extra = tuple(s for s in qpsolvers.available_solvers if s != "osqp")
    except Exception:  # noqa: BLE001 - qpsolvers missing or broken: only osqp
        extra = ()
    return ("osqp",) + extra


def check_qp_solver(name: str, where: str = "solver.qp_solver") -> str:
    if name == "osqp":
        return name
    available = available_qp_solvers()
    if name not in available:
        raise ProblemError(where, f"unknown or uninstalled QP solver {_short(name)!r}"
                                  f"{_suggest(name, available)}; available: "
                                  f"{', '.join(available)}")
    return name


def _model_counts(model: CompiledModel, kind: str) -> str:
    n = {"state": model.n_x, "parameter": model.n_p, "input": model.n_u}[kind]
    return f"model {model.name} has {_plural(n, kind)}"


def _parse_mode(entry: Any, i: int, model: CompiledModel) -> ModeSpec:
    where = f"modes[{i}]"
    _check_keys(entry, _MODE_KEYS, where, required=("name", "intervals", "initial_guess"))
    name = _string(entry["name"], f"{where}.name")
    names = [m.name for m in model.modes]
    if name not in names:
        raise ProblemError(f"{where}.name", f"unknown mode {_short(name)!r}"
                                            f"{_suggest(name, names)}; model {model.name} has "
                                            f"modes {', '.join(names)}")
    N = _integer(entry["intervals"], f"{where}.intervals", 1, MAX_INTERVALS)
    n_u, unames = model.n_u, model.input_names
    inputs = _model_counts(model, "input")
    bounds = _vector(entry.get("dt_bounds", [0.002, 0.05]), f"{where}.dt_bounds", 2,
                     expected="expected 2 ([lower, upper] in seconds)")
    if bounds[0] <= 0:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound must be positive, got {bounds[0]}")
    if bounds[0] > bounds[1]:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound {bounds[0]} exceeds upper bound "
                                                 f"{bounds[1]}")
    u_lo = _bounds(entry.get("input_lower"), f"{where}.input_lower", n_u, unames, inputs, -1)
    u_hi = _bounds(entry.get("input_upper"), f"{where}.input_upper", n_u, unames, inputs, +1)
    bad = np.nonzero(u_lo > u_hi)[0]
    if bad.size:
        j = int(bad[0])
        raise ProblemError(f"{where}.input_lower", f"exceeds input_upper for input "
                                                   f"{unames[j]} ({u_lo[j]} > {u_hi[j]})")
    weights = _vector(entry.get("input_weights", [0.0] * n_u), f"{where}.input_weights", n_u,
                      unames, inputs)
    if np.any(weights < 0):
        j = int(np.nonzero(weights < 0)[0][0])
        raise ProblemError(f"{where}.input_weights[{j}]", f"must be non-negative, got "
                                                          f"{weights[j]}")
    guess = entry["initial_guess"]
    gwhere = f"{where}.initial_guess"
    _check_keys(guess, _GUESS_KEYS, gwhere, required=("u", "dt"))
    gu = guess["u"]
    if isinstance(gu, list) and gu and all(isinstance(row, list) for row in gu):
        if len(gu) != N:
            raise ProblemError(f"{gwhere}.u", f"has {_plural(len(gu), 'row')}; expected {N} "
                                              f"(one per interval of mode {name})")
        guess_u = np.array([_vector(row, f"{gwhere}.u[{k}]", n_u, unames, inputs)
                            for k, row in enumerate(gu)]).reshape(N, n_u)
    elif isinstance(gu, list) and any(isinstance(row, list) for row in gu):
        k = next(k for k, row in enumerate(gu) if not isinstance(row, list))
        raise ProblemError(f"{gwhere}.u[{k}]", f"expected a list of {_plural(n_u, 'number')} "
                                               f"(one row per interval), got {_kind(gu[k])}")
    else:
        if isinstance(gu, list) and len(gu) != n_u:
            raise ProblemError(f"{gwhere}.u", f"has {_plural(len(gu), 'value')}; expected one "
                                              f"input vector of {n_u} ({', '.join(unames)}) or "
                                              f"{N} rows of {n_u} (one per interval)")
        guess_u = np.tile(_vector(gu, f"{gwhere}.u", n_u, unames, inputs), (N, 1))
    low = np.nonzero(guess_u < u_lo)
    high = np.nonzero(guess_u > u_hi)
    for (rows, cols), side, bound in ((low, "below input_lower", u_lo),
                                      (high, "above input_upper", u_hi)):
        if rows.size:
            k, j = int(rows[0]), int(cols[0])
            raise ProblemError(f"{gwhere}.u", f"{guess_u[k, j]} for input {unames[j]} "
                                              f"(interval {k}) is {side} {bound[j]}")
    guess_dt = _number(guess["dt"], f"{gwhere}.dt")
    if guess_dt <= 0:
        raise ProblemError(f"{gwhere}.dt", f"must be positive, got {guess_dt}")
    if not bounds[0] <= guess_dt <= bounds[1]:
        raise ProblemError(f"{gwhere}.dt", f"{guess_dt} is outside dt_bounds "
                                           f"[{bounds[0]}, {bounds[1]}]")
    return ModeSpec(name, N, (float(bounds[0]), float(bounds[1])), u_lo, u_hi, weights,
                    guess_u, guess_dt)


def _parse_solver(obj: Any) -> SolverOptions:
    fields = SolverOptions.__dataclass_fields__
    _check_keys(obj, set(fields), "solver")
    values = {}
    for key, val in obj.items():
        default = fields[key].default
        where = f"solver.{key}"
        low, inclusive, high = _SOLVER_RANGES.get(key, (None, True, None))
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ProblemError(where, f"expected true or false, got {_kind(val)}")
            values[key] = val
        elif isinstance(default, int):
            values[key] = _integer(val, where, low)
        elif isinstance(default, float):
            number = _number(val, where)
            if (number < low) if inclusive else (number <= low):
                raise ProblemError(where, f"must be {'non-negative' if inclusive else 'positive'}"
                                          f", got {number}")
            if high is not None and number >= high:
                raise ProblemError(where, f"must be below {high}, got {number}")
            values[key] = number
        else:
            values[key] = check_qp_solver(_string(val, where), where)
    return SolverOptions(**values)


def _resolve_model(name: str, model: Optional[CompiledModel], origin: str) -> CompiledModel:
    if model is not None:
        if name != model.name:
            raise ProblemError("model", f"the problem is for model {_short(name)!r} but {origin} "
                                        f"defines model {model.name!r}")
        return model
    try:
        return load_model(name)
    except UnknownModelError:
        from sqp_robust.models import BUILTIN_MODELS

        raise ProblemError("model", f"unknown model {_short(name)!r}"
                                    f"{_suggest(name, BUILTIN_MODELS)}; built-in models: "
                                    f"{', '.join(sorted(BUILTIN_MODELS))} (a model of your own "
                                    "needs --model-file PATH)") from None


def _check_plan_size(modes, substeps: int, model: CompiledModel) -> None:
    """Refuse plans whose second-order sensitivities would not fit in memory."""
    intervals = sum(m.intervals for m in modes)
    points = intervals * (substeps + 1)
    n_z = intervals * model.n_u + len(modes)
    estimate = 8 * points * model.n_x * max(model.n_p, 1) * n_z
    if estimate > MAX_PLAN_BYTES:
        raise ProblemError("modes", f"the plan is too large: {intervals} intervals × "
                                    f"{substeps} substeps need about {estimate / 2 ** 30:.0f} GiB "
                                    f"for the second-order sensitivities (limit "
                                    f"{MAX_PLAN_BYTES / 2 ** 30:.0f} GiB); use fewer intervals "
                                    "or substeps")


def problem_from_dict(data: Any, source: str = "", model: Optional[CompiledModel] = None,
                      model_origin: str = "the given model") -> Problem:
    """Validate a parsed problem file; raises :class:`ProblemError` naming the field.

    ``model``: a compiled model of the user's own (its name must equal the file's ``model``);
    the returned Problem carries it as ``model_override``.
    """
    _check_keys(data, _TOP_KEYS, "", required=("model", "modes", "x0", "parameters",
                                                "constraints"))
    model_name = _string(data["model"], "model")
    compiled = _resolve_model(model_name, model, model_origin)
    name = _string(data.get("name", model_name), "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ProblemError("description", f"expected a string, got {_kind(description)}")
    modes_raw = data["modes"]
    if not isinstance(modes_raw, list) or not modes_raw:
        got = "an empty list" if modes_raw == [] else _kind(modes_raw)
        raise ProblemError("modes", f"expected a non-empty list of mode objects, got {got}")
    modes = tuple(_parse_mode(m, i, compiled) for i, m in enumerate(modes_raw))
    for i in range(len(modes) - 1):
        a, b = modes[i].name, modes[i + 1].name
        if not any(t.source == a and t.target == b for t in compiled.transitions):
            out = [f"{t.source} -> {t.target}" for t in compiled.transitions if t.source == a]
            has = f"; from {a} it has {', '.join(out)}" if out else \
                f"; mode {a} has no outgoing transition"
            raise ProblemError(f"modes[{i + 1}].name", f"model {compiled.name} has no transition "
                                                       f"{a} -> {b}{has}")
    x0 = _vector(data["x0"], "x0", compiled.n_x, compiled.state_names,
                 _model_counts(compiled, "state"))
    substeps = _integer(data.get("substeps", 4), "substeps", 1, MAX_SUBSTEPS)
    _check_plan_size(modes, substeps, compiled)
    params = data["parameters"]
    _check_keys(params, _PARAM_KEYS, "parameters", required=("delta_max",))
    p_counts = _model_counts(compiled, "parameter")
    p_nominal = _vector(params.get("nominal", compiled.nominal_parameters.tolist()),
                        "parameters.nominal", compiled.n_p, compiled.parameter_names, p_counts)
    delta = _vector(params["delta_max"], "parameters.delta_max", compiled.n_p,
                    compiled.parameter_names, p_counts)
    if np.any(delta < 0):
        i = int(np.nonzero(delta < 0)[0][0])
        raise ProblemError(f"parameters.delta_max[{i}]", f"must be non-negative, got {delta[i]}")
    terminal = data.get("terminal_cost", {})
    _check_keys(terminal, _TERMINAL_KEYS, "terminal_cost")
    x_counts = _model_counts(compiled, "state")
    tw = _vector(terminal.get("weights", [0.0] * compiled.n_x), "terminal_cost.weights",
                 compiled.n_x, compiled.state_names, x_counts)
    if np.any(tw < 0):
        i = int(np.nonzero(tw < 0)[0][0])
        raise ProblemError(f"terminal_cost.weights[{i}]", f"must be non-negative, got {tw[i]}")
    tt = _vector(terminal.get("target", [0.0] * compiled.n_x), "terminal_cost.target",
                 compiled.n_x, compiled.state_names, x_counts)
    cons_raw = _list(data["constraints"], "constraints", "constraint objects")
    constraints, seen = [], set()
    planned = [m.name for m in modes]
    model_modes = [m.name for m in compiled.modes]
    for j, c in enumerate(cons_raw):
        where = f"constraints[{j}]"
        _check_keys(c, _CONSTRAINT_KEYS, where, required=("mode", "name"))
        mode = _string(c["mode"], f"{where}.mode")
        if mode not in model_modes:
            raise ProblemError(f"{where}.mode", f"unknown mode {_short(mode)!r}"
                                                f"{_suggest(mode, planned)}; the planned modes "
                                                f"are {', '.join(dict.fromkeys(planned))}")
        if mode not in planned:
            raise ProblemError(f"{where}.mode", f"mode {mode!r} is not in the planned sequence "
                                                f"({', '.join(planned)})")
        cname = _string(c["name"], f"{where}.name")
        known = compiled.mode(mode).constraint_names
        if cname not in known:
            raise ProblemError(f"{where}.name", f"mode {mode} of model {compiled.name} has no "
                                                f"constraint {_short(cname)!r}"
                                                f"{_suggest(cname, known)}; it has "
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
    if not isinstance(tube, str) or tube not in TUBE_NORMS:
        shown = repr(_short(tube)) if isinstance(tube, str) else _kind(tube)
        raise ProblemError("tube", f"expected one of {', '.join(map(repr, TUBE_NORMS))}, got "
                                   f"{shown}")
    missed = _string(data.get("missed_contact_failure", "missed_touchdown"),
                     "missed_contact_failure")
    solver = _parse_solver(data.get("solver", {}))
    feedback = _parse_feedback(data["feedback"], compiled, modes) if "feedback" in data \
        else None
    x0_delta = None
    if "initial_state_uncertainty" in data:
        unc = data["initial_state_uncertainty"]
        _check_keys(unc, {"delta_max"}, "initial_state_uncertainty", required=("delta_max",))
        x0_delta = _vector(unc["delta_max"], "initial_state_uncertainty.delta_max",
                           compiled.n_x, compiled.state_names,
                           f"model {compiled.name} has {compiled.n_x} states")
        if np.any(x0_delta < 0):
            raise ProblemError("initial_state_uncertainty.delta_max", "must be non-negative")
    input_tubes = data.get("input_tubes", True)
    if not isinstance(input_tubes, bool):
        raise ProblemError("input_tubes", f"expected true or false, got {_kind(input_tubes)}")
    return Problem(name, model_name, modes, x0, p_nominal, delta, tw, tt, tuple(constraints),
                   substeps, tube, missed, solver, description, model_override=model,
                   feedback=feedback, x0_delta=x0_delta, input_tubes=input_tubes)


def _parse_feedback(obj: Any, model: CompiledModel, modes) -> FeedbackSpec:
    """The ``feedback`` object: {"type": "lqr", "state_weights", "input_weights"} or
    {"type": "gain", "gains": {mode: n_u rows of n_x numbers}}."""
    _check_keys(obj, {"type", "state_weights", "input_weights", "gains"}, "feedback",
                required=("type",))
    kind = obj["type"]
    if kind == "lqr":
        _check_keys(obj, {"type", "state_weights", "input_weights"}, "feedback",
                    required=("state_weights", "input_weights"))
        Q = _vector(obj["state_weights"], "feedback.state_weights", model.n_x, model.state_names)
        R = _vector(obj["input_weights"], "feedback.input_weights", model.n_u, model.input_names)
        if np.any(Q < 0) or np.any(R <= 0):
            raise ProblemError("feedback", "state_weights must be ≥ 0 and input_weights > 0")
        return FeedbackSpec("lqr", Q, R)
    if kind == "gain":
        _check_keys(obj, {"type", "gains"}, "feedback", required=("gains",))
        gains = obj["gains"]
        if not isinstance(gains, dict):
            raise ProblemError("feedback.gains", "expected an object mode → gain matrix")
        planned = {m.name for m in modes}
        parsed = []
        for mode, K in gains.items():
            where = f"feedback.gains.{mode}"
            if mode not in planned:
                raise ProblemError(where, f"mode {mode!r} is not in the planned sequence")
            if not isinstance(K, list) or len(K) != model.n_u:
                raise ProblemError(where, f"expected {model.n_u} rows (one per input), each "
                                          f"of {model.n_x} numbers")
            parsed.append((mode, np.array([_vector(row, f"{where}[{j}]", model.n_x,
                                                   model.state_names)
                                           for j, row in enumerate(K)])))
        return FeedbackSpec("gain", gains=tuple(parsed))
    raise ProblemError("feedback.type", f"expected 'lqr' or 'gain', got {kind!r}")


def builtin_problems() -> list[str]:
    return sorted(p.stem for p in _problem_dir().glob("*.json"))


def load_problem(source, model: Optional[CompiledModel] = None,
                 model_origin: str = "the given model") -> Problem:
    """A problem from a JSON file path, or a built-in problem name (``sqp-robust list``).

    ``model``: a compiled model of the user's own, used instead of a built-in one (see
    :func:`problem_from_dict`).
    """
    if isinstance(source, Problem):
        if model is not None and source.model_override is not model:
            _resolve_model(source.model, model, model_origin)
            return replace(source, model_override=model)
        return source
    if isinstance(source, dict):
        return problem_from_dict(source, model=model, model_origin=model_origin)
    text_source = str(source)
    path = Path(text_source)
    if not path.suffix and not path.exists():
        if text_source not in builtin_problems():
            known = builtin_problems()
            raise ProblemError("problem", f"no file {_short(text_source, 80)!r} and no built-in "
                                          f"problem of that name{_suggest(text_source, known)} "
                                          f"(built-in: {', '.join(known)})")
        path = _problem_dir() / f"{text_source}.json"
    try:
        data = read_json(path if path.exists() else text_source, "problem", MAX_PROBLEM_BYTES)
    except JSONInputError as exc:
        raise ProblemError("problem", str(exc)) from None
    return problem_from_dict(data, str(path), model=model, model_origin=model_origin)


# ---------------------------------------------------------------------------------------
# result files (the input of `sqp-robust montecarlo`)

def _finite_rows(value: Any, where: str, rows: int, cols: int, names, what: str) -> None:
    value = _list(value, where, f"{rows} rows ({what})")
    if len(value) != rows:
        raise ProblemError(where, f"has {_plural(len(value), 'row')}; expected {rows} ({what})")
    for k, row in enumerate(value):
        _vector(row, f"{where}[{k}]", cols, names)


def check_result(data: Any, problem: Problem) -> None:
    """Check that a solve result's plan fits ``problem`` (its ``problem_definition``).

    Raises :class:`ProblemError` with the field inside the result (``modes[1].u``, …).
    Only what a Monte Carlo replay reads is checked: the modes' names, δt, start time and
    inputs, the planned constraint values and radii, and feedback gains if present.
    """
    model = problem.compiled_model()
    modes = _list(data.get("modes"), "modes", "mode objects")
    if len(modes) != len(problem.modes):
        raise ProblemError("modes", f"has {_plural(len(modes), 'entry')}; its problem_definition "
                                    f"plans {len(problem.modes)} ({', '.join(problem.mode_names)})")
    S = problem.substeps
    for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
        where = f"modes[{i}]"
        if not isinstance(entry, dict):
            raise ProblemError(where, f"expected a JSON object, got {_kind(entry)}")
        for key in ("name", "dt", "t", "u"):
            if key not in entry:
                raise ProblemError(f"{where}.{key}", "is required")
        if entry["name"] != spec.name:
            raise ProblemError(f"{where}.name", f"is {_kind(entry['name'])}; the "
                                                f"problem_definition plans mode {spec.name!r} here")
        dt = _number(entry["dt"], f"{where}.dt")
        if dt <= 0:
            raise ProblemError(f"{where}.dt", f"must be positive, got {dt}")
        t = _list(entry["t"], f"{where}.t", "node times")
        if not t:
            raise ProblemError(f"{where}.t", "is empty; expected the node times of the mode")
        _number(t[0], f"{where}.t[0]")
        _finite_rows(entry["u"], f"{where}.u", spec.intervals, model.n_u, model.input_names,
                     f"one input per interval of mode {spec.name}")
    feedback = data.get("feedback")
    if feedback is not None:
        if not isinstance(feedback, dict) or not isinstance(feedback.get("gains"), list):
            raise ProblemError("feedback", "expected an object with a list of gains per mode")
        if len(feedback["gains"]) != len(modes):
            raise ProblemError("feedback.gains", f"has {_plural(len(feedback['gains']), 'entry')}"
                                                 f"; expected one per mode ({len(modes)})")
        for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
            if "x_points" not in entry:
                raise ProblemError(f"modes[{i}].x_points", "is required with feedback")
            _finite_rows(entry["x_points"], f"modes[{i}].x_points", spec.intervals * (S + 1),
                         model.n_x, model.state_names, "one state per sub-step point")
            try:
                np.asarray(feedback["gains"][i], dtype=float)
            except (TypeError, ValueError):
                raise ProblemError(f"feedback.gains[{i}]", "expected a nested list of numbers") \
                    from None
    constraints = _list(data.get("constraints", []), "constraints", "constraint objects")
    points = {m.name: m.intervals * (S + 1) for m in problem.modes}
    for j, c in enumerate(constraints):
        where = f"constraints[{j}]"
        if not isinstance(c, dict):
            raise ProblemError(where, f"expected a JSON object, got {_kind(c)}")
        mode = c.get("mode")
        if mode not in points:
            raise ProblemError(f"{where}.mode", f"is {_kind(mode)}; expected a planned mode "
                                                f"({', '.join(problem.mode_names)})")
        _string(c.get("name"), f"{where}.name")
        for key in ("value", "radius"):
            values = _list(c.get(key), f"{where}.{key}", "numbers")
            if len(values) != points[mode]:
                raise ProblemError(f"{where}.{key}", f"has {_plural(len(values), 'value')}; mode "
                                                     f"{mode} has {points[mode]} sub-step points")
            for k, v in enumerate(values):
                if v is not None:        # null: a non-finite value, written as null
                    _number(v, f"{where}.{key}[{k}]")
