"""The result schema: what ``sqp-robust solve`` writes, and reading and validating it back.

:class:`SolveResult` (in the spirit of ``scipy.optimize.OptimizeResult``: ``status``,
``message`` and the numbers) is what :func:`sqp_robust.solve` returns; :meth:`SolveResult.to_json`
writes the result JSON of METHOD.md and :meth:`SolveResult.from_json` reads one back (validated
with :func:`check_result`, every error a one-line :class:`ProblemError` naming the field).
Wherever the library accepts a result it accepts either.

Keys (one meaning each): ``formulation`` (nominal | robust | zero_order; older files: ``mode``),
``mode_boundaries`` (planned start of every hybrid mode and the end of the horizon, M + 1
values; older: ``switch_times``), per mode ``t``/``x`` at the N + 1 nodes and ``t_points``/
``x_points``/``theta_points`` at the N·(S+1) sub-step points (interval-major, so the interval
ends appear twice: as point S of interval k and point 0 of interval k + 1; older:
``Pi_points``), ``theta_names`` the columns of Θ = [Π | Ψ], ``states``/``inputs`` the names
(older: ``state_names``/``input_names``), ``parameters`` = {names, nominal, delta_max}.  Each
constraint carries ``value``, ``radius``, ``margin`` = value − radius (METHOD.md; computed for
nominal plans too) and ``tightened`` (whether the plan imposed value − radius ≥ 0 or value ≥ 0).
``check_points`` (issue 12): the extra rows of the continuous-time tubes (``tube`` options),
each {name, mode, kind: between | ante | post, t, value, radius, margin}.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from sqp_robust.model.compiled import CompiledModel
from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.fields import (
    json_list,
    json_number,
    json_string,
    json_vector,
    kind_of,
    plural,
)
from sqp_robust.simulation.planned import PlannedTrajectory
from sqp_robust.tubes.path import PathConstraint

CHECK_POINT_KINDS = ("between", "ante", "post")   # sqp_robust.tubes.continuous

# old key → new key, read from result files written by earlier versions
RENAMED_KEYS = {"mode": "formulation", "switch_times": "mode_boundaries",
                "state_names": "states", "input_names": "inputs"}
RENAMED_MODE_KEYS = {"Pi_points": "theta_points"}


def upgrade_result_keys(data: dict) -> dict:
    """A result dict with the current key names (a shallow copy; old files stay readable)."""
    out = dict(data)
    for old, new in RENAMED_KEYS.items():
        if old in out and new not in out:
            out[new] = out.pop(old)
    if isinstance(out.get("modes"), list):
        modes = []
        for m in out["modes"]:
            if isinstance(m, dict):
                m = dict(m)
                for old, new in RENAMED_MODE_KEYS.items():
                    if old in m and new not in m:
                        m[new] = m.pop(old)
            modes.append(m)
        out["modes"] = modes
    return out


def result_kind(data: dict) -> str:
    """What a JSON object read as a result is: ``solve result``, ``a sensitivity report``,
    ``a Monte Carlo report``, ``a problem file`` or ``not a solve result``."""
    if data.get("kind") == "sensitivity":
        return "a sensitivity report"
    if "failure_rate" in data and "samples" in data:
        return "a Monte Carlo report"
    if "problem_definition" in data and "modes" in data:
        return "a solve result"
    if "x0" in data and "parameters" in data and "status" not in data:
        return "a problem file"
    return "not a solve result"


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :func:`sqp_robust.solve`.

    ``status`` is ``solved``, ``max_iterations``, ``infeasible`` or ``failed`` (or
    ``evaluated`` for :func:`evaluate_plan`); ``z`` the
    plan (inputs, δt per mode); ``trajectory`` the simulated plan with its sensitivities
    (None when the initial guess failed to simulate); ``constraints`` every path constraint
    and input tube with value and radius at every sub-step point; ``history`` one
    :class:`~sqp_robust.solver.sqp.IterationRecord` per iteration; ``gains`` the feedback gains per
    mode (N, S, n_u, n_x), closed loop only.
    """

    status: str
    message: str
    problem: Problem
    formulation: str
    z: np.ndarray
    cost: float
    iterations: int
    solve_time_s: float
    max_violation: float
    trajectory: Optional[PlannedTrajectory]
    constraints: tuple[PathConstraint, ...]
    history: tuple = ()
    gains: Optional[list] = None
    # the second-order back-off (tube.second_order, sqp_robust.solver.backoff): β per row block
    # {(mode index, constraint, kind): array} imposed in the last solve, and one entry per round
    backoff: Optional[dict] = None
    backoff_upper: Optional[dict] = None     # its counterpart above (reported, not imposed)
    refinement: tuple = ()

    @property
    def success(self) -> bool:
        return self.status == "solved"

    @property
    def robust(self) -> bool:
        return self.formulation != "nominal"

    @property
    def mode(self) -> str:
        """Deprecated name of :attr:`formulation` (``mode`` means a hybrid mode)."""
        warnings.warn("SolveResult.mode is deprecated; use SolveResult.formulation",
                      DeprecationWarning, stacklevel=2)
        return self.formulation

    def inputs_and_dts(self):
        """(inputs per mode (N_i, n_u), δt per mode) of the plan."""
        from sqp_robust.problem.layout import plan_layout

        return plan_layout(self.problem).unpack(self.z)

    def to_json(self) -> dict:
        """The result JSON of METHOD.md (see the module docstring for every key)."""
        from sqp_robust.problem.layout import plan_layout

        problem = self.problem
        model = problem.compiled_model()
        layout = plan_layout(problem)
        inputs, dts = layout.unpack(self.z)
        boundaries = layout.mode_boundaries(dts)
        tightened = {(c.mode, c.name): self.robust and c.robust for c in problem.constraints}
        return {
            "status": self.status, "message": self.message, "problem": problem.name,
            "model": problem.model, "robust": self.robust, "formulation": self.formulation,
            "cost": self.cost, "iterations": self.iterations, "solve_time_s": self.solve_time_s,
            "max_violation": self.max_violation,
            "parameters": {"names": list(model.parameter_names),
                           "nominal": problem.p_nominal.tolist(),
                           "delta_max": problem.delta_max.tolist()},
            "tube": problem.tube_json, "substeps": problem.substeps, "x0": problem.x0.tolist(),
            "states": list(model.state_names), "inputs": list(model.input_names),
            "theta_names": _theta_names(problem, model),
            "modes": [self._mode_json(i, u, dt, boundaries[i])
                      for i, (u, dt) in enumerate(zip(inputs, dts))],
            "constraints": [{"name": c.name, "mode": c.mode, "t": c.t.tolist(),
                             "value": c.value.tolist(), "radius": c.radius.tolist(),
                             "margin": (c.value - c.radius).tolist(),
                             "robust": _spec(problem, c.mode, c.name).robust,
                             "tightened": tightened[(c.mode, c.name)],
                             **self._backoff_json(c)}
                            for c in self.constraints if c.kind == "constraint"],
            "check_points": [{"name": c.name, "mode": c.mode, "kind": c.kind,
                              "t": c.t.tolist(), "value": c.value.tolist(),
                              "radius": c.radius.tolist(), **self._backoff_json(c)}
                             for c in self.constraints if c.kind in CHECK_POINT_KINDS],
            "second_order": list(self.refinement),
            "mode_boundaries": boundaries.tolist(),
            "history": [h.to_json() if hasattr(h, "to_json") else dict(h) for h in self.history],
            "input_tubes": [{"name": c.name, "mode": c.mode, "t": c.t.tolist(),
                             "value": c.value.tolist(), "radius": c.radius.tolist()}
                            for c in self.constraints if c.kind == "input"],
            "feedback": None if self.gains is None else {
                "law": "u = u_ff + K (x_ref - x), sampled at every RK4 sub-step point",
                "gains": [K.tolist() for K in self.gains]},
            "problem_definition": problem.to_json(),
        }

    def _backoff_json(self, c: PathConstraint) -> dict:
        """``backoff`` β and the imposed margin c − s·ρ − β of a row block (second order)."""
        if c.kind == "constraint" and self.backoff is None:
            return {}
        beta = np.zeros_like(c.value) if self.backoff is None else \
            self.backoff.get((c.mode_index, c.name, c.kind), np.zeros_like(c.value))
        scale = self.problem.tube_options.radius_scale
        out = {"backoff": np.asarray(beta).tolist(),
               "imposed_margin": (c.value - scale * c.radius - beta).tolist()}
        if self.backoff_upper is not None:
            out["backoff_upper"] = np.asarray(self.backoff_upper.get(
                (c.mode_index, c.name, c.kind), np.zeros_like(c.value))).tolist()
        return out

    def _mode_json(self, i: int, u: np.ndarray, dt: float, start: float) -> dict:
        entry = {"name": self.problem.modes[i].name, "dt": float(dt), "u": u.tolist(),
                 "t": (start + dt * np.arange(len(u) + 1)).tolist()}
        if self.trajectory is not None:
            mt = self.trajectory.modes[i]
            entry.update(t=mt.node_times.tolist(), x=mt.nodes.tolist(),
                         t_points=mt.t.reshape(-1).tolist(),
                         x_points=mt.x.reshape(-1, mt.x.shape[-1]).tolist())
            if mt.theta is not None:
                entry["theta_points"] = mt.theta.reshape((-1,) + mt.theta.shape[2:]).tolist()
        return entry

    @classmethod
    def from_json(cls, data: dict, model: Optional[CompiledModel] = None) -> "SolveResult":
        """A result read back from its JSON (validated; old key names accepted).

        ``model``: the user's compiled model when the result was solved with a model file.
        The trajectory is re-simulated from the plan (it is a pure function of it).
        """
        from sqp_robust.problem.layout import plan_layout
        from sqp_robust.problem.schema import problem_from_dict

        if not isinstance(data, dict):
            raise ProblemError("result", f"expected a JSON object, got {kind_of(data)}")
        data = upgrade_result_keys(data)
        if "problem_definition" not in data:
            raise ProblemError("problem_definition", "is required (is this a result of "
                                                     "`sqp-robust solve`?)")
        problem = problem_from_dict(data["problem_definition"], model=model)
        check_result(data, problem)
        layout = plan_layout(problem)
        z = layout.pack([np.asarray(m["u"], dtype=float) for m in data["modes"]],
                        [float(m["dt"]) for m in data["modes"]])
        gains = None
        if data.get("feedback"):
            gains = [np.asarray(K, dtype=float) for K in data["feedback"]["gains"]]
        formulation = data.get("formulation", "robust" if data.get("robust", True) else
                               "nominal")
        constraints = _constraints_from_json(data, problem)
        return cls(str(data.get("status", "solved")), str(data.get("message", "")), problem,
                   formulation, z, _float_or_nan(data.get("cost")),
                   int(data.get("iterations", 0) or 0),
                   _float_or_nan(data.get("solve_time_s")),
                   _float_or_nan(data.get("max_violation")),
                   _resimulate(problem, z, gains), constraints,
                   tuple(data.get("history", []) or ()), gains)


def evaluate_plan(problem, formulation: str, z) -> SolveResult:
    """The plan z of ``problem`` evaluated (not solved) as a result, status ``evaluated``:
    its NLP values, trajectory and tubes, e.g. to replay a plan that another solver found."""
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.solver.nlp import PlanningNLP

    nlp = PlanningNLP(load_problem(problem), formulation)
    gains = nlp.feedback_gains(np.asarray(z, dtype=float))
    values = nlp.evaluate(z, gains)
    return SolveResult("evaluated", "the plan evaluated, not solved", nlp.problem, formulation,
                       values.z, values.cost, 0, 0.0, values.max_violation(), values.trajectory,
                       values.constraints, (), gains)


def as_result_json(result) -> dict:
    """A result as its JSON dict: a :class:`SolveResult` is converted, a dict upgraded."""
    if isinstance(result, SolveResult):
        return result.to_json()
    if isinstance(result, dict):
        return upgrade_result_keys(result)
    raise TypeError(f"expected a SolveResult or a result JSON dict, got {type(result).__name__}")


def _theta_names(problem: Problem, model: CompiledModel) -> list[str]:
    names = list(model.parameter_names)
    if problem.x0_delta is not None:
        names += [f"x0_{s}" for s in model.state_names]
    return names


def _spec(problem: Problem, mode: str, name: str):
    for c in problem.constraints:
        if c.mode == mode and c.name == name:
            return c
    raise KeyError((mode, name))


def _float_or_nan(value) -> float:
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _resimulate(problem: Problem, z: np.ndarray, gains) -> Optional[PlannedTrajectory]:
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.problem.uncertainty import uncertainty_of
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.solver.nlp import NUMERICAL_FAILURES

    model = problem.compiled_model()
    spec, _ = uncertainty_of(problem, model)
    try:
        with np.errstate(all="ignore"):
            return simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal, z,
                                 sensitivity=spec, gains=gains)
    except NUMERICAL_FAILURES:
        return None


def _constraints_from_json(data: dict, problem: Problem) -> tuple[PathConstraint, ...]:
    index = {m.name: i for i, m in reversed(list(enumerate(problem.modes)))}
    out = []
    for kind, key in (("constraint", "constraints"), ("input", "input_tubes")):
        for c in data.get(key) or []:
            value = np.array([np.nan if v is None else v for v in c["value"]], dtype=float)
            radius = np.array([np.nan if v is None else v for v in c["radius"]], dtype=float)
            out.append(PathConstraint(c["mode"], index[c["mode"]], c["name"],
                                      np.asarray(c.get("t", []), dtype=float), value, radius,
                                      kind=kind))
    return tuple(out)


def _finite_rows(value: Any, where: str, rows: int, cols: int, names, what: str) -> None:
    value = json_list(value, where, f"{rows} rows ({what})")
    if len(value) != rows:
        raise ProblemError(where, f"has {plural(len(value), 'row')}; expected {rows} ({what})")
    for k, row in enumerate(value):
        json_vector(row, f"{where}[{k}]", cols, names)


# ---------------------------------------------------------------------------------------
# validation of the files the CLI reads back, before any work: every number finite (null
# only where the tool itself writes null for a non-finite value), every array as long as it
# must be, absurd but finite values (δt outside its bounds, a plan not starting at t = 0)
# refused naming the field

STATUSES = ("solved", "max_iterations", "infeasible", "failed", "evaluated")
DT_SLACK = 1e-3       # relative: a plan's δt may sit this far outside dt_bounds (QP tolerance)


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
    _curves(data.get("input_tubes") or [], "input_tubes")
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
    check_result_arrays(data)
    if data.get("feedback") is not None:
        _check_gains(data, modes, problem, model)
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
