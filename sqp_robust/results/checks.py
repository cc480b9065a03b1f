"""Validation of the files the CLI reads back, before any work: every number finite (null only
where the tool itself writes null for a non-finite value), every array as long as it must be,
absurd but finite values (δt outside its bounds, a plan not starting at t = 0) refused naming
the field (:class:`~sqp_robust.problem.description.ProblemError`)."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import FORMULATIONS, Problem, ProblemError
from sqp_robust.problem.fields import (
    json_list,
    json_number,
    json_string,
    json_vector,
    kind_of,
    plural,
)
from sqp_robust.tubes.kinds import result_kinds


def _finite_rows(value: Any, where: str, rows: int, cols: int, names, what: str) -> None:
    value = json_list(value, where, f"{rows} rows ({what})")
    if len(value) != rows:
        raise ProblemError(where, f"has {plural(len(value), 'row')}; expected {rows} ({what})")
    for k, row in enumerate(value):
        json_vector(row, f"{where}[{k}]", cols, names)


CHECK_POINT_KINDS = result_kinds("check_points")   # the registry, sqp_robust.tubes.kinds
STATUSES = ("solved", "max_iterations", "infeasible", "failed", "evaluated")


DT_SLACK = 1e-3       # relative: a plan's δt may sit this far outside dt_bounds (QP tolerance)
U_SLACK = 1e-3        # relative to max(1, |bound|): an input this far outside its bound
READABLE_SCHEMAS = (SCHEMA_VERSION,)     # and none: the files of 0.1
# (old key, current key) of a result: both may be present (written for one minor version,
# solve_result.ALSO_WRITTEN), never with different values
OLD_AND_NEW_KEYS = (("mode", "formulation"), ("switch_times", "mode_boundaries"),
                    ("state_names", "states"), ("input_names", "inputs"))


def _numbers(value: Any, where: str, length: Optional[int] = None,
             nullable: bool = False) -> list:
    """A list of finite numbers (or null where ``nullable``), of ``length`` if given."""
    value = json_list(value, where, "numbers")
    if length is not None and len(value) != length:
        raise ProblemError(where, f"has {plural(len(value), 'value')}; expected {length}")
    return [None if (nullable and v is None) else json_number(v, f"{where}[{k}]")
            for k, v in enumerate(value)]


def _rows(value: Any, where: str, rows: int, cols: int, nullable: bool = False) -> None:
    value = json_list(value, where, "rows of numbers")
    if len(value) != rows:
        raise ProblemError(where, f"has {plural(len(value), 'row')}; expected {rows}")
    for k, row in enumerate(value):
        _numbers(row, f"{where}[{k}]", cols, nullable)


def _object(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise ProblemError(where, f"expected a JSON object, got {kind_of(value)}")
    return value


def _curves(items: Any, where: str) -> None:
    """Constraint values or input tubes: ``t``, ``value``, ``radius`` of one length."""
    for j, c in enumerate(json_list(items, where, "objects")):
        here = f"{where}[{j}]"
        _object(c, here)
        json_string(c.get("name"), f"{here}.name")
        t = _numbers(c.get("t"), f"{here}.t")
        for key in ("value", "radius"):
            _numbers(c.get(key), f"{here}.{key}", len(t), nullable=True)


def check_result_arrays(data: Any) -> None:
    """What a figure of a solve result reads — no problem or model needed (so also for a
    result of a model file): ``status``, ``cost`` (null for a failed solve), per mode ``t``
    and ``u`` (N + 1 times, N rows of n_u), the constraint and input-tube curves."""
    data = _object(data, "result")
    status = data.get("status")
    if status not in STATUSES:
        raise ProblemError("status", f"is {kind_of(status)}; expected one of {', '.join(STATUSES)}")
    for key in ("problem", "formulation"):
        if key in data:
            json_string(data[key], key)
    if data.get("cost") is not None:
        json_number(data["cost"], "cost")
    modes = json_list(data.get("modes"), "modes", "mode objects")
    if not modes:
        raise ProblemError("modes", "is empty; expected one object per planned mode")
    width = None
    for i, entry in enumerate(modes):
        where = f"modes[{i}]"
        _object(entry, where)
        json_string(entry.get("name"), f"{where}.name")
        t = _numbers(entry.get("t"), f"{where}.t")
        if len(t) < 2:
            raise ProblemError(f"{where}.t", f"has {plural(len(t), 'value')}; expected the "
                                             "N + 1 node times of the mode")
        u = json_list(entry.get("u"), f"{where}.u", "rows of inputs")
        width = width if width is not None else (len(u[0]) if u and isinstance(u[0], list)
                                                 else 0)
        _rows(u, f"{where}.u", len(t) - 1, width)
    _curves(data.get("constraints", []), "constraints")
    _curves(data.get("check_points") or [], "check_points")
    _curves(data.get("input_tubes") or [], "input_tubes")
    for j, c in enumerate(data.get("check_points") or []):
        if c.get("kind") not in CHECK_POINT_KINDS:
            raise ProblemError(f"check_points[{j}].kind", f"is {kind_of(c.get('kind'))}; "
                                                          f"expected one of "
                                                          f"{', '.join(CHECK_POINT_KINDS)}")
    if data.get("mode_boundaries") is not None:
        _numbers(data["mode_boundaries"], "mode_boundaries")


def _check_plan_timing(modes: list, problem: Problem) -> None:
    """δt within the mode's dt_bounds; node times from t = 0, each mode starting where the
    previous one ends (a plan shifted to t = 1e17 or with δt = 1e308 is not this plan)."""
    start = 0.0
    for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
        where = f"modes[{i}]"
        dt = json_number(entry["dt"], f"{where}.dt")
        lower, upper = spec.dt_bounds
        if not lower * (1 - DT_SLACK) <= dt <= upper * (1 + DT_SLACK):
            raise ProblemError(f"{where}.dt", f"{dt:g} is outside the dt_bounds [{lower:g}, "
                                              f"{upper:g}] of mode {spec.name} in its "
                                              "problem_definition")
        t = _numbers(entry["t"], f"{where}.t", spec.intervals + 1)
        scale = 1e-6 * max(1.0, abs(start) + spec.intervals * dt)
        if abs(t[0] - start) > scale:
            raise ProblemError(f"{where}.t[0]", f"is {t[0]:g}; the plan starts mode "
                                                f"{spec.name} at {start:g}")
        start = t[0] + spec.intervals * dt
        if abs(t[-1] - start) > scale:
            raise ProblemError(f"{where}.t[{spec.intervals}]", f"is {t[-1]:g}; expected "
                                                               f"t[0] + N·dt = {start:g}")


def check_result_header(data: dict, problem: Problem) -> None:
    """What a result says about itself agrees with itself and with its problem_definition:
    ``schema_version`` one this version reads (or none: 0.1), ``formulation`` a formulation,
    an old and a current key name (``mode``/``formulation``, …) with the same value, and the
    top-level copies of the problem (``problem``, ``model``, ``parameters``, ``x0``,
    ``substeps``, ``robust``) equal to what ``problem_definition`` says."""
    version = data.get("schema_version")
    if version is not None and version not in READABLE_SCHEMAS:
        raise ProblemError("schema_version", f"is {kind_of(version)}; this version of "
                                             f"sqp-robust reads results of schema "
                                             f"{', '.join(READABLE_SCHEMAS)} (or without one: "
                                             "0.1)")
    for old, new in OLD_AND_NEW_KEYS:
        if old in data and new in data and data[old] != data[new]:
            raise ProblemError(new, f"is {kind_of(data[new])} but its old name {old!r} says "
                                    f"{kind_of(data[old])}; a file holds one value")
    formulation = data.get("formulation")
    if formulation is not None and formulation not in FORMULATIONS:
        raise ProblemError("formulation", f"is {kind_of(formulation)}; expected one of "
                                          f"{', '.join(FORMULATIONS)}")
    if "robust" in data and formulation is not None and \
            data["robust"] is not (formulation != "nominal"):
        raise ProblemError("robust", f"is {kind_of(data['robust'])}; formulation "
                                     f"{formulation!r} is {'not ' * (formulation == 'nominal')}"
                                     "robust")
    copies = {"problem": problem.name, "model": problem.model, "substeps": problem.substeps,
              "x0": problem.x0, "parameters.nominal": problem.p_nominal,
              "parameters.delta_max": problem.delta_max}
    for key, expected in copies.items():
        head, _, tail = key.partition(".")
        value = data.get(head)
        if tail and isinstance(value, dict):
            value = value.get(tail)
        elif tail:
            value = None
        if value is None or _same(value, expected):
            continue
        raise ProblemError(key, f"is {_shown(value)}; its problem_definition says "
                                f"{_shown(expected)} (a result holds one problem)")


def _shown(value) -> str:
    """A value for a message: a list (or array) by its numbers, anything else by its kind."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list) and all(isinstance(v, (int, float)) and
                                       not isinstance(v, bool) for v in value):
        text = "[" + ", ".join(f"{v:g}" for v in value[:6]) + (", …" if len(value) > 6 else "")
        return text + "]"
    return kind_of(value)


def _same(value, expected) -> bool:
    if isinstance(expected, str):
        return value == expected
    try:
        got = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    want = np.asarray(expected, dtype=float)
    return got.shape == want.shape and bool(np.all(np.abs(got - want) <=
                                                   1e-12 * np.maximum(1.0, np.abs(want))))


def _check_input_bounds(modes: list, problem: Problem, model: CompiledModel) -> None:
    """Every input within its mode's input bounds (a QP tolerance of slack): replaying a
    plan the solver could never have returned certifies nothing of it."""
    for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
        u = np.asarray(entry["u"], dtype=float)
        for bound, sign, word in ((spec.u_lower, 1.0, "below its lower"),
                                  (spec.u_upper, -1.0, "above its upper")):
            bound = np.broadcast_to(np.asarray(bound, dtype=float), u.shape)
            slack = U_SLACK * np.maximum(1.0, np.abs(np.where(np.isfinite(bound), bound, 0.0)))
            bad = np.argwhere(sign * (u - bound) < -slack)
            if bad.size:
                k, j = (int(v) for v in bad[0])
                raise ProblemError(f"modes[{i}].u[{k}][{j}]",
                                   f"{u[k, j]:g} is {word} bound {bound[k, j]:g} "
                                   f"({model.input_names[j]}) of mode {spec.name} in its "
                                   "problem_definition")


def _check_gains(data: dict, modes: list, problem: Problem, model: CompiledModel) -> None:
    feedback = data.get("feedback")
    if not isinstance(feedback, dict) or not isinstance(feedback.get("gains"), list):
        raise ProblemError("feedback", "expected an object with a list of gains per mode")
    if len(feedback["gains"]) != len(modes):
        raise ProblemError("feedback.gains", f"has {plural(len(feedback['gains']), 'entry')}"
                                             f"; expected one per mode ({len(modes)})")
    S = problem.substeps
    for i, spec in enumerate(problem.modes):
        if "x_points" not in modes[i]:
            raise ProblemError(f"modes[{i}].x_points", "is required with feedback")
        _finite_rows(modes[i]["x_points"], f"modes[{i}].x_points", spec.intervals * (S + 1),
                     model.n_x, model.state_names, "one state per sub-step point")
        shape = (spec.intervals, S, model.n_u, model.n_x)
        try:
            gains = np.asarray(feedback["gains"][i], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ProblemError(f"feedback.gains[{i}]", "expected a nested list of numbers") \
                from None
        if gains.shape != shape:
            raise ProblemError(f"feedback.gains[{i}]", f"has shape {gains.shape}; expected "
                                                       f"{shape} (intervals, substeps, n_u, n_x)")
        if not np.all(np.isfinite(gains)):
            raise ProblemError(f"feedback.gains[{i}]", "holds a non-finite number (NaN, "
                                                       "Infinity or null)")


def _check_rows_modes(entries: list, key: str, problem: Problem) -> None:
    """Each row block's ``mode_index`` (written since 0.2) names a planned mode of its ``mode``
    name, and its back-off arrays are as long as its values."""
    for j, c in enumerate(entries):
        where = f"{key}[{j}]"
        index = c.get("mode_index")
        if index is not None:
            if not (isinstance(index, int) and not isinstance(index, bool)
                    and 0 <= index < len(problem.modes)):
                raise ProblemError(f"{where}.mode_index", f"is {kind_of(index)}; expected an "
                                                          f"index of the {len(problem.modes)} "
                                                          "planned modes")
            if problem.modes[index].name != c.get("mode"):
                raise ProblemError(f"{where}.mode_index", f"planned mode {index} is "
                                                          f"{problem.modes[index].name!r}, not "
                                                          f"{c.get('mode')!r}")
        elif c.get("mode") not in problem.mode_names:
            raise ProblemError(f"{where}.mode", f"is {kind_of(c.get('mode'))}; expected a "
                                                f"planned mode ({', '.join(problem.mode_names)})")
        for extra in ("backoff", "backoff_upper", "imposed_margin"):
            if extra in c:
                _numbers(c[extra], f"{where}.{extra}", len(c["value"]), nullable=True)


def _check_points(entry: dict, where: str, points: int, problem: Problem,
                  model: CompiledModel) -> None:
    """A mode's recorded sub-step points, where present: ``t_points`` (finite, one per point),
    ``x_points`` (one state each), ``theta_points`` (one n_x × n_θ sensitivity each)."""
    if "t_points" in entry:
        _numbers(entry["t_points"], f"{where}.t_points", points)
    if "x_points" in entry:
        _finite_rows(entry["x_points"], f"{where}.x_points", points, model.n_x,
                     model.state_names, "one state per sub-step point")
    if "theta_points" in entry:
        n_theta = model.n_p + (0 if problem.x0_delta is None else model.n_x)
        value = json_list(entry["theta_points"], f"{where}.theta_points",
                          f"{points} sensitivities")
        if len(value) != points:
            raise ProblemError(f"{where}.theta_points", f"has {plural(len(value), 'entry')}; "
                                                        f"expected {points} (one per sub-step "
                                                        "point)")
        for k, theta in enumerate(value):
            _finite_rows(theta, f"{where}.theta_points[{k}]", model.n_x, n_theta, None,
                         f"{n_theta} sensitivities per state")


def check_result(data: Any, problem: Problem) -> None:
    """Check that a solve result's plan fits ``problem`` (its ``problem_definition``).

    Raises :class:`ProblemError` with the field inside the result (``modes[1].u``, …): the
    arrays of :func:`check_result_arrays`, the modes' names, δt within dt_bounds, node times
    from t = 0, inputs (one finite row per interval), the planned constraint values and
    radii (one per sub-step point), and feedback gains (N, S, n_u, n_x, finite) if present.
    """
    model = problem.compiled_model()
    modes = json_list(_object(data, "result").get("modes"), "modes", "mode objects")
    if len(modes) != len(problem.modes):
        raise ProblemError("modes", f"has {plural(len(modes), 'entry')}; its problem_definition "
                                    f"plans {len(problem.modes)} ({', '.join(problem.mode_names)})")
    for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
        where = f"modes[{i}]"
        _object(entry, where)
        for key in ("name", "dt", "t", "u"):
            if key not in entry:
                raise ProblemError(f"{where}.{key}", "is required")
        if entry["name"] != spec.name:
            raise ProblemError(f"{where}.name", f"is {kind_of(entry['name'])}; the "
                                                f"problem_definition plans mode {spec.name!r} here")
        _finite_rows(entry["u"], f"{where}.u", spec.intervals, model.n_u, model.input_names,
                     f"one input per interval of mode {spec.name}")
    _check_plan_timing(modes, problem)
    _check_input_bounds(modes, problem, model)
    check_result_header(data, problem)
    for i, (entry, spec) in enumerate(zip(modes, problem.modes)):
        _check_points(entry, f"modes[{i}]", spec.intervals * (problem.substeps + 1), problem,
                      model)
    check_result_arrays(data)
    if data.get("feedback") is not None:
        _check_gains(data, modes, problem, model)
    elif problem.feedback is not None and data.get("status") != "failed":
        raise ProblemError("feedback", f"is {'missing' if 'feedback' not in data else 'null'}, "
                                       "but its problem_definition plans a closed-loop "
                                       f"tracking law (feedback: {problem.feedback.kind})"
                                       "; the plan is replayed with its gains, not open loop "
                                       "(solve it again to record them)")
    for key in ("constraints", "check_points", "input_tubes"):
        _check_rows_modes(data.get(key) or [], key, problem)
    points = {m.name: m.intervals * (problem.substeps + 1) for m in problem.modes}
    for j, c in enumerate(json_list(data.get("constraints", []), "constraints", "objects")):
        mode = c.get("mode")
        if mode not in points:
            raise ProblemError(f"constraints[{j}].mode", f"is {kind_of(mode)}; expected a planned "
                                                         f"mode ({', '.join(problem.mode_names)})")
        if len(c["value"]) != points[mode]:
            raise ProblemError(f"constraints[{j}].value",
                               f"has {plural(len(c['value']), 'value')}; mode {mode} has "
                               f"{points[mode]} sub-step points")


def check_sensitivity_json(data: Any) -> None:
    """A sensitivity report of ``sqp-robust sensitivity`` as the figure reads it: ``states``,
    ``t``, ``x_nominal`` (one row per time), each perturbation's truth and predictions (the
    same shape; null where a prediction was not finite), the extended branches."""
    data = _object(data, "report")
    states = json_list(data.get("states"), "states", "state names")
    for k, name in enumerate(states):
        json_string(name, f"states[{k}]")
    n = len(states)
    t = _numbers(data.get("t"), "t")
    _rows(data.get("x_nominal"), "x_nominal", len(t), n)
    _numbers(data.get("mode_boundaries", data.get("switch_times", [])), "switch_times")
    for e, ext in enumerate(json_list(data.get("extensions", []), "extensions", "objects")):
        _object(ext, f"extensions[{e}]")
        for side in ("ante", "post"):
            te = _numbers(ext.get(f"{side}_t"), f"extensions[{e}].{side}_t")
            _rows(ext.get(f"{side}_x"), f"extensions[{e}].{side}_x", len(te), n, nullable=True)
    for i, pert in enumerate(json_list(data.get("perturbations"), "perturbations", "objects")):
        where = f"perturbations[{i}]"
        _object(pert, where)
        _numbers(pert.get("p"), f"{where}.p")
        for key in ("x_true", "x_first_order", "x_extended"):
            _rows(pert.get(key), f"{where}.{key}", len(t), n, nullable=True)
        _numbers(pert.get("switch_times_predicted", []), f"{where}.switch_times_predicted",
                 nullable=True)


def check_montecarlo_json(data: Any) -> None:
    """A Monte Carlo report as the figure reads it: ``samples``/``failed`` counts, the time
    grid of every mode (``trial_modes[i].t``) and each trial's constraint curves on it."""
    data = _object(data, "report")
    for key in ("samples", "failed"):
        if not isinstance(data.get(key), int) or isinstance(data.get(key), bool) or \
                data[key] < 0:
            raise ProblemError(key, f"expected a non-negative integer, got {kind_of(data.get(key))}")
    grids = [len(_numbers(_object(m, f"trial_modes[{i}]").get("t"), f"trial_modes[{i}].t"))
             for i, m in enumerate(json_list(data.get("trial_modes"), "trial_modes", "objects"))]
    for j, trial in enumerate(json_list(data.get("trials"), "trials", "objects")):
        modes = json_list(_object(trial, f"trials[{j}]").get("modes"), f"trials[{j}].modes",
                      "objects")
        for i, (record, size) in enumerate(zip(modes, grids)):
            where = f"trials[{j}].modes[{i}]"
            curves = _object(_object(record, where).get("constraints"), f"{where}.constraints")
            for name, values in curves.items():
                _numbers(values, f"{where}.constraints.{name}", size, nullable=True)
            in_mode = json_list(record.get("in_mode"), f"{where}.in_mode", "booleans")
            if len(in_mode) != size:
                raise ProblemError(f"{where}.in_mode", f"has {plural(len(in_mode), 'value')}; "
                                                       f"expected {size}")
