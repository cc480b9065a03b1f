"""Reading problem files: validation of a parsed problem JSON into a :class:`Problem`.

The format is documented in ``docs/problem-format.md``; the checks in ``docs/hardening.md``.
Nothing from the file is ever executed: every value is checked for type, length, finiteness
and range, and every error names the field (``ProblemError.field``) and says what was
expected, in one line (``x0: has 3 values; model slip_hopper has 2 states (z, zdot)``).
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel, load_model
from sqp_robust.models import UnknownModelError
from sqp_robust.problem.description import (
    CONTACT_ROBUST_TUBE,
    EARLY_BRANCHES,
    GLOBALISATIONS,
    HESSIANS,
    STOP_TESTS,
    MAX_INTERVALS,
    MAX_PLAN_BYTES,
    MAX_SUBSTEPS,
    TUBE_NORMS,
    ConstraintSpec,
    FeedbackSpec,
    ModeSpec,
    Problem,
    ProblemError,
    SolverOptions,
    TubeOptions,
)
from sqp_robust.problem.fields import (
    check_keys,
    json_bounds,
    json_integer,
    json_list,
    json_number,
    json_string,
    json_vector,
    kind_of,
    number_text,
    plural,
    short,
    suggest,
)

# (lower bound, lower bound inclusive?, upper bound) of the numeric solver options
_SOLVER_RANGES = {
    "max_iterations": (1, True, None), "line_search_steps": (1, True, None),
    "osqp_max_iter": (1, True, None),
    "tolerance": (0.0, False, None), "constraint_tolerance": (0.0, False, None),
    "regularization": (0.0, True, None), "penalty": (0.0, False, None),
    "trust_region": (0.0, True, None), "armijo": (0.0, False, 1.0),
    "osqp_eps": (0.0, False, None), "osqp_eps_fallback": (0.0, False, None),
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


BUILT_IN_QP_SOLVERS = ("auto", "daqp", "osqp")   # sqp_robust.solver.qp drives these directly


def available_qp_solvers() -> tuple[str, ...]:
    """``auto``, ``daqp``, ``osqp`` (built in) and every installed ``qpsolvers`` backend."""
    try:
        import qpsolvers
        extra = tuple(s for s in qpsolvers.available_solvers if s not in BUILT_IN_QP_SOLVERS)
    except Exception:  # noqa: BLE001 - qpsolvers missing or broken: only the built-in ones
        extra = ()
    return BUILT_IN_QP_SOLVERS + extra


def check_qp_solver(name: str, where: str = "solver.qp_solver") -> str:
    if name in BUILT_IN_QP_SOLVERS:
        return name
    available = available_qp_solvers()
    if name not in available:
        raise ProblemError(where, f"unknown or uninstalled QP solver {short(name)!r}"
                                  f"{suggest(name, available)}; available: "
                                  f"{', '.join(available)}")
    return name


def _model_counts(model: CompiledModel, kind: str) -> str:
    n = {"state": model.n_x, "parameter": model.n_p, "input": model.n_u}[kind]
    return f"model {model.name} has {plural(n, kind)}"


def _parse_mode(entry: Any, i: int, model: CompiledModel) -> ModeSpec:
    where = f"modes[{i}]"
    check_keys(entry, _MODE_KEYS, where, required=("name", "intervals", "initial_guess"))
    name = json_string(entry["name"], f"{where}.name")
    names = [m.name for m in model.modes]
    if name not in names:
        raise ProblemError(f"{where}.name", f"unknown mode {short(name)!r}"
                                            f"{suggest(name, names)}; model {model.name} has "
                                            f"modes {', '.join(names)}")
    N = json_integer(entry["intervals"], f"{where}.intervals", 1, MAX_INTERVALS)
    n_u, unames = model.n_u, model.input_names
    inputs = _model_counts(model, "input")
    bounds = json_vector(entry.get("dt_bounds", [0.002, 0.05]), f"{where}.dt_bounds", 2,
                     expected="expected 2 ([lower, upper] in seconds)")
    if bounds[0] <= 0:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound must be positive, got {bounds[0]}")
    if bounds[0] > bounds[1]:
        raise ProblemError(f"{where}.dt_bounds", f"lower bound {bounds[0]} exceeds upper bound "
                                                 f"{bounds[1]}")
    u_lo = json_bounds(entry.get("input_lower"), f"{where}.input_lower", n_u, unames, inputs, -1)
    u_hi = json_bounds(entry.get("input_upper"), f"{where}.input_upper", n_u, unames, inputs, +1)
    bad = np.nonzero(u_lo > u_hi)[0]
    if bad.size:
        j = int(bad[0])
        raise ProblemError(f"{where}.input_lower", f"exceeds input_upper for input "
                                                   f"{unames[j]} ({u_lo[j]} > {u_hi[j]})")
    weights = json_vector(entry.get("input_weights", [0.0] * n_u), f"{where}.input_weights", n_u,
                      unames, inputs)
    if np.any(weights < 0):
        j = int(np.nonzero(weights < 0)[0][0])
        raise ProblemError(f"{where}.input_weights[{j}]", f"must be non-negative, got "
                                                          f"{weights[j]}")
    guess = entry["initial_guess"]
    gwhere = f"{where}.initial_guess"
    check_keys(guess, _GUESS_KEYS, gwhere, required=("u", "dt"))
    gu = guess["u"]
    if isinstance(gu, list) and gu and all(isinstance(row, list) for row in gu):
        if len(gu) != N:
            raise ProblemError(f"{gwhere}.u", f"has {plural(len(gu), 'row')}; expected {N} "
                                              f"(one per interval of mode {name})")
        guess_u = np.array([json_vector(row, f"{gwhere}.u[{k}]", n_u, unames, inputs)
                            for k, row in enumerate(gu)]).reshape(N, n_u)
    elif isinstance(gu, list) and any(isinstance(row, list) for row in gu):
        k = next(k for k, row in enumerate(gu) if not isinstance(row, list))
        raise ProblemError(f"{gwhere}.u[{k}]", f"expected a list of {plural(n_u, 'number')} "
                                               f"(one row per interval), got {kind_of(gu[k])}")
    else:
        if isinstance(gu, list) and len(gu) != n_u:
            raise ProblemError(f"{gwhere}.u", f"has {plural(len(gu), 'value')}; expected one "
                                              f"input vector of {n_u} ({', '.join(unames)}) or "
                                              f"{N} rows of {n_u} (one per interval)")
        guess_u = np.tile(json_vector(gu, f"{gwhere}.u", n_u, unames, inputs), (N, 1))
    low = np.nonzero(guess_u < u_lo)
    high = np.nonzero(guess_u > u_hi)
    for (rows, cols), side, bound in ((low, "below input_lower", u_lo),
                                      (high, "above input_upper", u_hi)):
        if rows.size:
            k, j = int(rows[0]), int(cols[0])
            raise ProblemError(f"{gwhere}.u", f"{guess_u[k, j]} for input {unames[j]} "
                                              f"(interval {k}) is {side} {bound[j]}")
    guess_dt = json_number(guess["dt"], f"{gwhere}.dt")
    if guess_dt <= 0:
        raise ProblemError(f"{gwhere}.dt", f"must be positive, got {guess_dt}")
    if not bounds[0] <= guess_dt <= bounds[1]:
        raise ProblemError(f"{gwhere}.dt", f"{guess_dt} is outside dt_bounds "
                                           f"[{bounds[0]}, {bounds[1]}]")
    return ModeSpec(name, N, (float(bounds[0]), float(bounds[1])), u_lo, u_hi, weights,
                    guess_u, guess_dt)


def _parse_solver(obj: Any) -> SolverOptions:
    fields = SolverOptions.__dataclass_fields__
    check_keys(obj, set(fields), "solver")
    values = {}
    for key, val in obj.items():
        default = fields[key].default
        where = f"solver.{key}"
        low, inclusive, high = _SOLVER_RANGES.get(key, (None, True, None))
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ProblemError(where, f"expected true or false, got {kind_of(val)}")
            values[key] = val
        elif isinstance(default, int):
            values[key] = json_integer(val, where, low)
        elif isinstance(default, float):
            number = json_number(val, where)
            if (number < low) if inclusive else (number <= low):
                raise ProblemError(where, f"must be {'non-negative' if inclusive else 'positive'}"
                                          f", got {number}")
            if high is not None and number >= high:
                raise ProblemError(where, f"must be below {high}, got {number}")
            values[key] = number
        elif key == "hessian":
            values[key] = _choice(json_string(val, where), HESSIANS, where)
        elif key == "globalisation":
            values[key] = _choice(json_string(val, where), GLOBALISATIONS, where)
        elif key == "stop":
            values[key] = _choice(json_string(val, where), STOP_TESTS, where)
        else:
            values[key] = check_qp_solver(json_string(val, where), where)
    return SolverOptions(**values)


def _choice(value: str, choices, where: str) -> str:
    if value not in choices:
        raise ProblemError(where, f"expected one of {', '.join(repr(c) for c in choices)}, "
                                  f"got {short(value)!r}{suggest(value, choices)}")
    return value


def _resolve_model(name: str, model: Optional[CompiledModel], origin: str) -> CompiledModel:
    if model is not None:
        if name != model.name:
            raise ProblemError("model", f"the problem is for model {short(name)!r} but {origin} "
                                        f"defines model {model.name!r}")
        return model
    try:
        return load_model(name)
    except UnknownModelError:
        from sqp_robust.models import BUILTIN_MODELS

        raise ProblemError("model", f"unknown model {short(name)!r}"
                                    f"{suggest(name, BUILTIN_MODELS)}; built-in models: "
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
    check_keys(data, _TOP_KEYS, "", required=("model", "modes", "x0", "parameters",
                                                "constraints"))
    model_name = json_string(data["model"], "model")
    compiled = _resolve_model(model_name, model, model_origin)
    name = json_string(data.get("name", model_name), "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ProblemError("description", f"expected a string, got {kind_of(description)}")
    modes = _parse_modes(data["modes"], compiled)
    x0 = json_vector(data["x0"], "x0", compiled.n_x, compiled.state_names,
                 _model_counts(compiled, "state"))
    substeps = json_integer(data.get("substeps", 4), "substeps", 1, MAX_SUBSTEPS)
    _check_plan_size(modes, substeps, compiled)
    p_nominal, delta = _parse_parameters(data["parameters"], compiled)
    tw, tt = _parse_terminal(data.get("terminal_cost", {}), compiled)
    constraints = _parse_constraints(data["constraints"], compiled, modes)
    tube, tube_options = parse_tube(data.get("tube", CONTACT_ROBUST_TUBE))
    missed = json_string(data.get("missed_contact_failure", "missed_touchdown"),
                     "missed_contact_failure")
    solver = _parse_solver(data.get("solver", {}))
    feedback = _parse_feedback(data["feedback"], compiled, modes) if "feedback" in data \
        else None
    x0_delta = _parse_x0_uncertainty(data["initial_state_uncertainty"], compiled) \
        if "initial_state_uncertainty" in data else None
    input_tubes = data.get("input_tubes", True)
    if not isinstance(input_tubes, bool):
        raise ProblemError("input_tubes", f"expected true or false, got {kind_of(input_tubes)}")
    return Problem(name, model_name, modes, x0, p_nominal, delta, tw, tt, constraints,
                   substeps, tube, missed, solver, description, model_override=model,
                   feedback=feedback, x0_delta=x0_delta, input_tubes=input_tubes,
                   tube_options=tube_options)


def parse_tube(tube: Any) -> tuple[str, TubeOptions]:
    """``"ellipsoid"`` / ``"box"`` (the paper's first-order tube) or an object
    {norm, between_points, event_timing, window_points, radius_scale, second_order,
    scenarios, impact_cone, early_branch} whose missing keys take the contact-robust tube's values (``TubeOptions()``);
    a problem without ``tube`` has the contact-robust tube (:data:`CONTACT_ROBUST_TUBE`)."""
    if isinstance(tube, dict):
        check_keys(tube, {"norm"} | set(TubeOptions.__dataclass_fields__), "tube")
        norm, where = tube.get("norm", "ellipsoid"), "tube.norm"
    else:
        norm, where = tube, "tube"
    if not isinstance(norm, str) or norm not in TUBE_NORMS:
        shown = repr(short(norm)) if isinstance(norm, str) else kind_of(norm)
        either = " or an object" if not isinstance(tube, (str, dict)) else ""
        raise ProblemError(where, f"expected one of {', '.join(map(repr, TUBE_NORMS))}{either}, "
                                  f"got {shown}")
    if not isinstance(tube, dict):
        return norm, TubeOptions.first_order()
    default = TubeOptions()
    flags = {}
    for key in ("event_timing", "second_order", "scenarios", "impact_cone"):
        flags[key] = tube.get(key, getattr(default, key))
        if not isinstance(flags[key], bool):
            raise ProblemError(f"tube.{key}", f"expected true or false, got {kind_of(flags[key])}")
    early = tube.get("early_branch", default.early_branch)
    if not isinstance(early, str) or early not in EARLY_BRANCHES:
        shown = repr(short(early)) if isinstance(early, str) else kind_of(early)
        raise ProblemError("tube.early_branch",
                           f"expected one of {', '.join(map(repr, EARLY_BRANCHES))}, got {shown}")
    scale = json_number(tube.get("radius_scale", default.radius_scale), "tube.radius_scale")
    if scale < 1.0:
        raise ProblemError("tube.radius_scale", f"must be at least 1, got {number_text(scale)}")
    return norm, TubeOptions(
        json_integer(tube.get("between_points", default.between_points), "tube.between_points",
                     0, 64),
        flags["event_timing"],
        json_integer(tube.get("window_points", default.window_points), "tube.window_points", 1,
                     64),
        scale, flags["second_order"], flags["scenarios"], flags["impact_cone"], early)


def _parse_modes(modes_raw: Any, compiled: CompiledModel) -> tuple[ModeSpec, ...]:
    """The planned mode sequence; consecutive modes must be joined by a model transition."""
    if not isinstance(modes_raw, list) or not modes_raw:
        got = "an empty list" if modes_raw == [] else kind_of(modes_raw)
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
    return modes


def _parse_parameters(params: Any, compiled: CompiledModel) -> tuple[np.ndarray, np.ndarray]:
    """``parameters``: p_n (default: the model's) and Δp_max ≥ 0."""
    check_keys(params, _PARAM_KEYS, "parameters", required=("delta_max",))
    p_counts = _model_counts(compiled, "parameter")
    p_nominal = json_vector(params.get("nominal", compiled.nominal_parameters.tolist()),
                        "parameters.nominal", compiled.n_p, compiled.parameter_names, p_counts)
    delta = json_vector(params["delta_max"], "parameters.delta_max", compiled.n_p,
                    compiled.parameter_names, p_counts)
    _non_negative(delta, "parameters.delta_max")
    return p_nominal, delta


def _non_negative(values: np.ndarray, where: str) -> None:
    if np.any(values < 0):
        i = int(np.nonzero(values < 0)[0][0])
        raise ProblemError(f"{where}[{i}]", f"must be non-negative, got {values[i]}")


def _parse_terminal(terminal: Any, compiled: CompiledModel) -> tuple[np.ndarray, np.ndarray]:
    """``terminal_cost``: diagonal weights ≥ 0 and the target state."""
    check_keys(terminal, _TERMINAL_KEYS, "terminal_cost")
    x_counts = _model_counts(compiled, "state")
    weights = json_vector(terminal.get("weights", [0.0] * compiled.n_x), "terminal_cost.weights",
                      compiled.n_x, compiled.state_names, x_counts)
    _non_negative(weights, "terminal_cost.weights")
    target = json_vector(terminal.get("target", [0.0] * compiled.n_x), "terminal_cost.target",
                     compiled.n_x, compiled.state_names, x_counts)
    return weights, target


def _parse_constraints(cons_raw: Any, compiled: CompiledModel, modes
                       ) -> tuple[ConstraintSpec, ...]:
    """``constraints``: each a constraint function of a planned mode, listed once."""
    cons_raw = json_list(cons_raw, "constraints", "constraint objects")
    constraints, seen = [], set()
    planned = [m.name for m in modes]
    model_modes = [m.name for m in compiled.modes]
    for j, c in enumerate(cons_raw):
        where = f"constraints[{j}]"
        check_keys(c, _CONSTRAINT_KEYS, where, required=("mode", "name"))
        mode = json_string(c["mode"], f"{where}.mode")
        if mode not in model_modes:
            raise ProblemError(f"{where}.mode", f"unknown mode {short(mode)!r}"
                                                f"{suggest(mode, planned)}; the planned modes "
                                                f"are {', '.join(dict.fromkeys(planned))}")
        if mode not in planned:
            raise ProblemError(f"{where}.mode", f"mode {mode!r} is not in the planned sequence "
                                                f"({', '.join(planned)})")
        cname = json_string(c["name"], f"{where}.name")
        known = compiled.mode(mode).constraint_names
        if cname not in known:
            raise ProblemError(f"{where}.name", f"mode {mode} of model {compiled.name} has no "
                                                f"constraint {short(cname)!r}"
                                                f"{suggest(cname, known)}; it has "
                                                f"{', '.join(known) or 'none'}")
        robust = c.get("robust", True)
        if not isinstance(robust, bool):
            raise ProblemError(f"{where}.robust", f"expected true or false, got {kind_of(robust)}")
        failure = c.get("failure")
        if failure is not None:
            failure = json_string(failure, f"{where}.failure")
        if (mode, cname) in seen:
            raise ProblemError(where, f"constraint {mode}.{cname} listed twice")
        seen.add((mode, cname))
        constraints.append(ConstraintSpec(mode, cname, robust, failure))
    return tuple(constraints)


def _parse_x0_uncertainty(unc: Any, compiled: CompiledModel) -> np.ndarray:
    """``initial_state_uncertainty.delta_max``: half-widths ≥ 0 of the x₀ set (Remark 2)."""
    check_keys(unc, {"delta_max"}, "initial_state_uncertainty", required=("delta_max",))
    x0_delta = json_vector(unc["delta_max"], "initial_state_uncertainty.delta_max",
                       compiled.n_x, compiled.state_names,
                       f"model {compiled.name} has {compiled.n_x} states")
    if np.any(x0_delta < 0):
        raise ProblemError("initial_state_uncertainty.delta_max", "must be non-negative")
    return x0_delta


def _parse_feedback(obj: Any, model: CompiledModel, modes) -> FeedbackSpec:
    """The ``feedback`` object: {"type": "lqr", "state_weights", "input_weights"} or
    {"type": "gain", "gains": {mode: n_u rows of n_x numbers}}."""
    check_keys(obj, {"type", "state_weights", "input_weights", "gains"}, "feedback",
                required=("type",))
    kind = obj["type"]
    if kind == "lqr":
        check_keys(obj, {"type", "state_weights", "input_weights"}, "feedback",
                    required=("state_weights", "input_weights"))
        Q = json_vector(obj["state_weights"], "feedback.state_weights", model.n_x, model.state_names)
        R = json_vector(obj["input_weights"], "feedback.input_weights", model.n_u, model.input_names)
        if np.any(Q < 0) or np.any(R <= 0):
            raise ProblemError("feedback", "state_weights must be ≥ 0 and input_weights > 0")
        return FeedbackSpec("lqr", Q, R)
    if kind == "gain":
        check_keys(obj, {"type", "gains"}, "feedback", required=("gains",))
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
            parsed.append((mode, np.array([json_vector(row, f"{where}[{j}]", model.n_x,
                                                   model.state_names)
                                           for j, row in enumerate(K)])))
        return FeedbackSpec("gain", gains=tuple(parsed))
    raise ProblemError("feedback.type", f"expected 'lqr' or 'gain', got {kind!r}")
