"""The result JSON (METHOD.md): a :class:`~sqp_robust.results.solve_result.SolveResult`
written (:func:`result_to_json`) and read back (:func:`fields_from_json`, validated with
:func:`~sqp_robust.results.checks.check_result`, every error a one-line :class:`ProblemError`
naming the field; nothing re-simulated: the recorded sub-step points become a trajectory
without tangents).

Keys (one meaning each): ``formulation`` (nominal | robust | zero_order; older files: ``mode``),
``mode_boundaries`` (planned start of every hybrid mode and the end of the horizon, M + 1
values; older: ``switch_times``), per mode ``t``/``x`` at the N + 1 nodes and ``t_points``/
``x_points``/``theta_points`` at the N·(S+1) sub-step points (interval-major, so the interval
ends appear twice: as point S of interval k and point 0 of interval k + 1; older:
``Pi_points``), ``theta_names`` the columns of Θ = [Π | Ψ], ``states``/``inputs`` the names
(older: ``state_names``/``input_names``), ``units`` {name: unit} of the model's states,
inputs, parameters and constraints (as declared; for axis labels), ``parameters`` = {names,
nominal, delta_max}.  Each
constraint carries ``value``, ``radius``, ``margin`` = value − radius (METHOD.md; computed for
nominal plans too) and ``tightened`` (whether the plan imposed value − radius ≥ 0 or value ≥ 0).
``check_points``: the extra rows of the continuous-time tubes (``tube`` options),
each {name, mode, kind: between | ante | post, t, value, radius, margin}.  ``second_order``:
the back-off rounds; ``scenarios``, ``scenario_rounds``: scenario refinement.  The key names
of older files: :mod:`sqp_robust.results.compat`.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.fields import kind_of
from sqp_robust.results.checks import CHECK_POINT_KINDS, check_result
from sqp_robust.results.compat import (ALSO_WRITTEN, ALSO_WRITTEN_MODE, row_mode_indices,
                                       upgrade_result_keys, with_old_names)
from sqp_robust.simulation.trajectory import ModeTrajectory, PlannedTrajectory
from sqp_robust.tubes.kinds import result_kinds, row_kind
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.rows import RowKind
from sqp_robust.tubes.scenarios import KIND as SCENARIO_KIND
from sqp_robust.tubes.scenarios import Scenario
from sqp_robust.tubes.scenarios import row_name as scenario_row_name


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


def result_to_json(result) -> dict:
    """The result JSON of METHOD.md of ``result`` (a :class:`~sqp_robust.results.
    solve_result.SolveResult`; see the module docstring for every key)."""
    from sqp_robust.models import units_of
    from sqp_robust.problem.layout import plan_layout

    problem = result.problem
    model = problem.compiled_model()
    layout = plan_layout(problem)
    inputs, dts = layout.unpack(result.z)
    boundaries = layout.mode_boundaries(dts)
    tightened = {(c.mode, c.name): result.robust and c.tightened for c in problem.constraints}
    data = {
        "schema_version": SCHEMA_VERSION,
        "status": result.status, "message": result.message, "problem": problem.name,
        "model": problem.model, "robust": result.robust, "formulation": result.formulation,
        "cost": result.cost, "iterations": result.iterations, "solve_time_s": result.solve_time_s,
        "max_violation": result.max_violation,
        "parameters": {"names": list(model.parameter_names),
                       "nominal": problem.p_nominal.tolist(),
                       "delta_max": problem.delta_max.tolist()},
        "tube": problem.tube_json, "substeps": problem.substeps, "x0": problem.x0.tolist(),
        "states": list(model.state_names), "inputs": list(model.input_names),
        "units": units_of(model),
        "theta_names": _theta_names(problem, model),
        "modes": [_mode_json(result, i, u, dt, boundaries[i])
                  for i, (u, dt) in enumerate(zip(inputs, dts))],
        "constraints": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                         "t": c.t.tolist(),
                         "value": c.value.tolist(), "radius": c.radius.tolist(),
                         "margin": (c.value - c.radius).tolist(),
                         "robust": _spec(problem, c.mode, c.name).tightened,
                         "tightened": tightened[(c.mode, c.name)],
                         **_backoff_json(result, c)}
                        for c in result.constraints
                        if c.kind in result_kinds("constraints")],
        "check_points": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                          "kind": c.kind,
                          "t": c.t.tolist(), "value": c.value.tolist(),
                          "radius": c.radius.tolist(), **_backoff_json(result, c)}
                         for c in result.constraints if c.kind in CHECK_POINT_KINDS],
        "second_order": list(result.backoff_rounds),
        "scenarios": [{**s.to_json(), **_scenario_json(result, k)}
                      for k, s in enumerate(result.scenarios)],
        "scenario_rounds": list(result.scenario_rounds),
        "mode_boundaries": boundaries.tolist(),
        "history": [h.to_json() if hasattr(h, "to_json") else dict(h) for h in result.history],
        "input_tubes": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                         "t": c.t.tolist(),
                         "value": c.value.tolist(), "radius": c.radius.tolist()}
                        for c in result.constraints
                        if c.kind in result_kinds("input_tubes")],
        "feedback": None if result.gains is None else {
            "law": "u = u_ff + K (x_ref - x), sampled at every RK4 sub-step point",
            "gains": [K.tolist() for K in result.gains]},
        "problem_definition": problem.to_json(),
    }
    if result.model_file is not None:
        data.update(model_file=result.model_file, model_code_sha1=result.model_code_sha1)
    return with_old_names(data, ALSO_WRITTEN)


def _scenario_json(result, k: int) -> dict:
    """The plan's rows of scenario k: times and c − b_s (value) on the planned schedule."""
    name = scenario_row_name(k, result.scenarios[k])
    rows = [c for c in result.constraints if c.kind == SCENARIO_KIND and c.name == name]
    return {"t": [v for c in rows for v in c.t.tolist()],
            "value": [v for c in rows for v in c.value.tolist()]}


def _backoff_json(result, c: PathConstraint) -> dict:
    """``backoff`` β and the imposed margin c − s·ρ − β of a row block (second order);
    a kind that takes no back-off (the transversality rows) writes its margin c − ρ
    alone."""
    if c.kind == "constraint" and result.backoff is None:
        return {}
    if type(row_kind(c.kind)).backoff is RowKind.backoff:
        return {"imposed_margin": (c.value - c.radius).tolist()}
    beta = np.zeros_like(c.value) if result.backoff is None else \
        result.backoff.get((c.mode_index, c.name, c.kind), np.zeros_like(c.value))
    scale = result.problem.tube_options.radius_scale
    out = {"backoff": np.asarray(beta).tolist(),
           "imposed_margin": (c.value - scale * c.radius - beta).tolist()}
    if result.backoff_upper is not None:
        out["backoff_upper"] = np.asarray(result.backoff_upper.get(
            (c.mode_index, c.name, c.kind), np.zeros_like(c.value))).tolist()
    return out


def _mode_json(result, i: int, u: np.ndarray, dt: float, start: float) -> dict:
    entry = {"name": result.problem.modes[i].name, "dt": float(dt), "u": u.tolist(),
             "t": (start + dt * np.arange(len(u) + 1)).tolist()}
    if result.trajectory is not None:
        mt = result.trajectory.modes[i]
        entry.update(t=mt.node_times.tolist(), x=mt.nodes.tolist(),
                     t_points=mt.t.reshape(-1).tolist(),
                     x_points=mt.x.reshape(-1, mt.x.shape[-1]).tolist())
        if mt.theta is not None:
            entry["theta_points"] = mt.theta.reshape((-1,) + mt.theta.shape[2:]).tolist()
    return with_old_names(entry, ALSO_WRITTEN_MODE)


def fields_from_json(data: dict, model: Optional[CompiledModel] = None,
                     problem: Optional[Problem] = None) -> dict:
    """The fields of a result read back from its JSON (``SolveResult(**fields)``): validated
    (:func:`check_result`), old key names accepted, nothing re-simulated.

    ``model``: the user's compiled model when the result was solved with a model file.
    ``problem``: the problem of a result JSON that does not carry its own
    ``problem_definition`` (METHOD.md's minimal result, e.g. a plan of another tool).
    ``trajectory`` holds what the file records — x (and Θ) at every sub-step point of
    every mode, no z-derivatives and no switch records (None if the file has no points).
    """
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.problem.schema import problem_from_dict

    if not isinstance(data, dict):
        raise ProblemError("result", f"expected a JSON object, got {kind_of(data)}")
    data = upgrade_result_keys(data)
    if "problem_definition" in data:
        problem = problem_from_dict(data["problem_definition"], model=model)
    elif problem is None:
        raise ProblemError("problem_definition", "is required (is this a result of "
                                                 "`sqp-robust solve`?)")
    check_result(data, problem)
    layout = plan_layout(problem)
    inputs = [np.asarray(m["u"], dtype=float) for m in data["modes"]]
    dts = [float(m["dt"]) for m in data["modes"]]
    gains = None
    if data.get("feedback"):
        gains = [np.asarray(K, dtype=float) for K in data["feedback"]["gains"]]
    formulation = data.get("formulation", "robust" if data.get("robust", True) else
                           "nominal")
    constraints = _constraints_from_json(data, problem)
    backoff = _backoff_from_json(data, problem, "backoff")
    return dict(
        status=str(data.get("status", "solved")), message=str(data.get("message", "")),
        problem=problem, formulation=formulation, z=layout.pack(inputs, dts),
        cost=_float_or_nan(data.get("cost")), iterations=int(data.get("iterations", 0) or 0),
        solve_time_s=_float_or_nan(data.get("solve_time_s")),
        max_violation=_float_or_nan(data.get("max_violation")),
        trajectory=_recorded_trajectory(data, problem, inputs, dts), constraints=constraints,
        history=tuple(data.get("history", []) or ()), gains=gains, backoff=backoff,
        backoff_upper=_backoff_from_json(data, problem, "backoff_upper") if backoff else None,
        backoff_rounds=tuple(data.get("second_order", []) or ()),
        model_file=data.get("model_file"), model_code_sha1=data.get("model_code_sha1"),
        scenarios=_scenarios_from_json(data, problem),
        scenario_rounds=tuple(data.get("scenario_rounds", []) or ()))


def _scenarios_from_json(data: dict, problem: Problem) -> tuple:
    """The scenario rows of a refined plan (``scenarios``), each checked: θ of n_θ finite
    numbers, a constraint of the problem, a finite offset."""
    entries = data.get("scenarios", []) or []
    if not isinstance(entries, list):
        raise ProblemError("scenarios", f"expected a list, got {kind_of(entries)}")
    n_theta = problem.p_nominal.size + (0 if problem.x0_delta is None else problem.x0.size)
    known = {(c.mode, c.name) for c in problem.constraints}
    out = []
    for k, entry in enumerate(entries):
        field = f"scenarios[{k}]"
        try:
            scenario = Scenario.from_json(entry)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ProblemError(field, f"expected an object with theta, mode, constraint and "
                                      f"offset ({exc})") from None
        if scenario.theta.shape != (n_theta,) or not np.all(np.isfinite(scenario.theta)):
            raise ProblemError(f"{field}.theta", f"expected {n_theta} finite numbers")
        if (scenario.mode, scenario.constraint) not in known:
            raise ProblemError(f"{field}.constraint", f"{scenario.constraint!r} in mode "
                                                      f"{scenario.mode!r} is not a constraint "
                                                      f"of the problem")
        if not np.isfinite(scenario.offset):
            raise ProblemError(f"{field}.offset", "must be finite")
        out.append(scenario)
    return tuple(out)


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


def _recorded_trajectory(data: dict, problem: Problem, inputs, dts
                         ) -> Optional[PlannedTrajectory]:
    """The sub-step points a result file records (x, Θ), as a trajectory without tangents."""
    from sqp_robust.problem.layout import plan_layout
    from sqp_robust.problem.uncertainty import uncertainty_of

    if not all("x_points" in m and "t_points" in m for m in data["modes"]):
        return None
    model = problem.compiled_model()
    spec, _ = uncertainty_of(problem, model)
    S = problem.substeps
    modes = []
    for i, (entry, u, dt) in enumerate(zip(data["modes"], inputs, dts)):
        N = len(u)
        x = np.asarray(entry["x_points"], dtype=float).reshape(N, S + 1, model.n_x)
        theta = entry.get("theta_points")
        theta = None if theta is None else \
            np.asarray(theta, dtype=float).reshape(N, S + 1, model.n_x, -1)
        modes.append(ModeTrajectory(entry["name"], i, dt,
                                    np.asarray(entry["t_points"], dtype=float).reshape(N, S + 1),
                                    x, theta, None, None, None, u))
    last = modes[-1]
    return PlannedTrajectory(modes, [], problem.p_nominal, spec if last.theta is not None
                             else None, plan_layout(problem), final_x=last.x[-1, -1].copy(),
                             final_theta=None if last.theta is None else last.theta[-1, -1])


def _backoff_from_json(data: dict, problem: Problem, key: str) -> Optional[dict]:
    """The second-order back-off β per row block {(mode index, name, kind): array}, or None."""
    out = {}
    for kind_key, fixed in (("constraints", "constraint"), ("check_points", None)):
        entries = data.get(kind_key) or []
        for c, i in zip(entries, row_mode_indices(entries, problem)):
            if key in c:
                out[(i, c["name"], fixed or c["kind"])] = np.asarray(c[key], dtype=float)
    return out or None


def _constraints_from_json(data: dict, problem: Problem) -> tuple[PathConstraint, ...]:
    """Every row block the file records: constraints, check points, input tubes."""
    out = []
    for fixed, key in (("constraint", "constraints"), (None, "check_points"),
                       ("input", "input_tubes")):
        entries = data.get(key) or []
        for c, i in zip(entries, row_mode_indices(entries, problem)):
            value = np.array([np.nan if v is None else v for v in c["value"]], dtype=float)
            radius = np.array([np.nan if v is None else v for v in c["radius"]], dtype=float)
            out.append(PathConstraint(c["mode"], i, c["name"],
                                      np.asarray(c.get("t", []), dtype=float), value, radius,
                                      kind=fixed or c["kind"]))
    return tuple(out)
