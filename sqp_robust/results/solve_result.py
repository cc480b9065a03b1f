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
(older: ``state_names``/``input_names``), ``units`` {name: unit} of the model's states,
inputs, parameters and constraints (as declared; for axis labels), ``parameters`` = {names,
nominal, delta_max}.  Each
constraint carries ``value``, ``radius``, ``margin`` = value − radius (METHOD.md; computed for
nominal plans too) and ``tightened`` (whether the plan imposed value − radius ≥ 0 or value ≥ 0).
``check_points`` (issue 12): the extra rows of the continuous-time tubes (``tube`` options),
each {name, mode, kind: between | ante | post, t, value, radius, margin}."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.model.compiled import CompiledModel
from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.fields import kind_of
from sqp_robust.results.checks import CHECK_POINT_KINDS, check_result
from sqp_robust.simulation.trajectory import ModeTrajectory, PlannedTrajectory
from sqp_robust.tubes.kinds import result_kinds
from sqp_robust.tubes.path import PathConstraint
from sqp_robust.tubes.scenarios import KIND as SCENARIO_KIND
from sqp_robust.tubes.scenarios import Scenario
from sqp_robust.tubes.scenarios import row_name as scenario_row_name

# old key → new key, read from result files written by earlier versions
RENAMED_KEYS = {"mode": "formulation", "switch_times": "mode_boundaries",
                "state_names": "states", "input_names": "inputs"}
RENAMED_MODE_KEYS = {"Pi_points": "theta_points"}
# renamed in 0.2: still written under the old name too, until 0.3 (docs/CHANGELOG.md)
ALSO_WRITTEN = {"formulation": "mode", "mode_boundaries": "switch_times",
                "states": "state_names", "inputs": "input_names"}
ALSO_WRITTEN_MODE = {"theta_points": "Pi_points"}


def with_old_names(data: dict, renamed: dict) -> dict:
    """``data`` with every key of ``renamed`` also under its old name (deprecated, one minor
    version); the old name follows the new one."""
    out = {}
    for key, value in data.items():
        out[key] = value
        if key in renamed:
            out[renamed[key]] = value
    return out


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
    ``evaluated`` for :func:`sqp_robust.solver.nlp.evaluate_plan`); ``z`` the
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
    # the user's model file the plan was solved with (``--model-file``), and the SHA1 of its
    # generated code, so that a replay can insist on the same model; None for a built-in
    model_file: Optional[str] = None
    model_code_sha1: Optional[str] = None
    # scenario refinement (tube.scenarios, sqp_robust.solver.refinement): the scenario rows
    # imposed in the last solve, and one entry per verification of the true system
    scenarios: tuple = ()
    scenario_rounds: tuple = ()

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
        from sqp_robust.models import units_of
        from sqp_robust.problem.layout import plan_layout

        problem = self.problem
        model = problem.compiled_model()
        layout = plan_layout(problem)
        inputs, dts = layout.unpack(self.z)
        boundaries = layout.mode_boundaries(dts)
        tightened = {(c.mode, c.name): self.robust and c.robust for c in problem.constraints}
        data = {
            "schema_version": SCHEMA_VERSION,
            "status": self.status, "message": self.message, "problem": problem.name,
            "model": problem.model, "robust": self.robust, "formulation": self.formulation,
            "cost": self.cost, "iterations": self.iterations, "solve_time_s": self.solve_time_s,
            "max_violation": self.max_violation,
            "parameters": {"names": list(model.parameter_names),
                           "nominal": problem.p_nominal.tolist(),
                           "delta_max": problem.delta_max.tolist()},
            "tube": problem.tube_json, "substeps": problem.substeps, "x0": problem.x0.tolist(),
            "states": list(model.state_names), "inputs": list(model.input_names),
            "units": units_of(model),
            "theta_names": _theta_names(problem, model),
            "modes": [self._mode_json(i, u, dt, boundaries[i])
                      for i, (u, dt) in enumerate(zip(inputs, dts))],
            "constraints": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                             "t": c.t.tolist(),
                             "value": c.value.tolist(), "radius": c.radius.tolist(),
                             "margin": (c.value - c.radius).tolist(),
                             "robust": _spec(problem, c.mode, c.name).robust,
                             "tightened": tightened[(c.mode, c.name)],
                             **self._backoff_json(c)}
                            for c in self.constraints
                            if c.kind in result_kinds("constraints")],
            "check_points": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                              "kind": c.kind,
                              "t": c.t.tolist(), "value": c.value.tolist(),
                              "radius": c.radius.tolist(), **self._backoff_json(c)}
                             for c in self.constraints if c.kind in CHECK_POINT_KINDS],
            "second_order": list(self.refinement),
            "scenarios": [{**s.to_json(), **self._scenario_json(k)}
                          for k, s in enumerate(self.scenarios)],
            "scenario_rounds": list(self.scenario_rounds),
            "mode_boundaries": boundaries.tolist(),
            "history": [h.to_json() if hasattr(h, "to_json") else dict(h) for h in self.history],
            "input_tubes": [{"name": c.name, "mode": c.mode, "mode_index": c.mode_index,
                             "t": c.t.tolist(),
                             "value": c.value.tolist(), "radius": c.radius.tolist()}
                            for c in self.constraints
                            if c.kind in result_kinds("input_tubes")],
            "feedback": None if self.gains is None else {
                "law": "u = u_ff + K (x_ref - x), sampled at every RK4 sub-step point",
                "gains": [K.tolist() for K in self.gains]},
            "problem_definition": problem.to_json(),
        }
        if self.model_file is not None:
            data.update(model_file=self.model_file, model_code_sha1=self.model_code_sha1)
        return with_old_names(data, ALSO_WRITTEN)

    def _scenario_json(self, k: int) -> dict:
        """The plan's rows of scenario k: times and c − b_s (value) on the planned schedule."""
        name = scenario_row_name(k, self.scenarios[k])
        rows = [c for c in self.constraints if c.kind == SCENARIO_KIND and c.name == name]
        return {"t": [v for c in rows for v in c.t.tolist()],
                "value": [v for c in rows for v in c.value.tolist()]}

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
        return with_old_names(entry, ALSO_WRITTEN_MODE)

    @classmethod
    def from_json(cls, data: dict, model: Optional[CompiledModel] = None,
                  problem: Optional[Problem] = None) -> "SolveResult":
        """A result read back from its JSON: validated (:func:`check_result`), old key names
        accepted, nothing re-simulated.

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
        return cls(str(data.get("status", "solved")), str(data.get("message", "")), problem,
                   formulation, layout.pack(inputs, dts), _float_or_nan(data.get("cost")),
                   int(data.get("iterations", 0) or 0),
                   _float_or_nan(data.get("solve_time_s")),
                   _float_or_nan(data.get("max_violation")),
                   _recorded_trajectory(data, problem, inputs, dts), constraints,
                   tuple(data.get("history", []) or ()), gains, backoff,
                   _backoff_from_json(data, problem, "backoff_upper") if backoff else None,
                   tuple(data.get("second_order", []) or ()), data.get("model_file"),
                   data.get("model_code_sha1"),
                   _scenarios_from_json(data, problem),
                   tuple(data.get("scenario_rounds", []) or ()))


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


def as_solve_result(result, problem: Optional[Problem] = None) -> "SolveResult":
    """A :class:`SolveResult` as it is, or one read from its JSON (with the compiled model of
    ``problem`` when that is a model of the user's own)."""
    if isinstance(result, SolveResult):
        return result
    if isinstance(result, dict):
        model = None if problem is None else problem.model_override
        return SolveResult.from_json(result, model=model, problem=problem)
    raise TypeError(f"expected a SolveResult or a result JSON dict, got {type(result).__name__}")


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


def _row_mode_indices(entries: list, problem: Problem) -> list[int]:
    """The planned-mode index of each row entry: ``mode_index`` where written (0.2), else the
    mode's first occurrence (files of 0.1, whose plans never repeat a mode name)."""
    first = {m.name: i for i, m in reversed(list(enumerate(problem.modes)))}
    return [int(c["mode_index"]) if isinstance(c.get("mode_index"), int) else first[c["mode"]]
            for c in entries]


def _backoff_from_json(data: dict, problem: Problem, key: str) -> Optional[dict]:
    """The second-order back-off β per row block {(mode index, name, kind): array}, or None."""
    out = {}
    for kind_key, fixed in (("constraints", "constraint"), ("check_points", None)):
        entries = data.get(kind_key) or []
        for c, i in zip(entries, _row_mode_indices(entries, problem)):
            if key in c:
                out[(i, c["name"], fixed or c["kind"])] = np.asarray(c[key], dtype=float)
    return out or None


def _constraints_from_json(data: dict, problem: Problem) -> tuple[PathConstraint, ...]:
    """Every row block the file records: constraints, check points, input tubes."""
    out = []
    for fixed, key in (("constraint", "constraints"), (None, "check_points"),
                       ("input", "input_tubes")):
        entries = data.get(key) or []
        for c, i in zip(entries, _row_mode_indices(entries, problem)):
            value = np.array([np.nan if v is None else v for v in c["value"]], dtype=float)
            radius = np.array([np.nan if v is None else v for v in c["radius"]], dtype=float)
            out.append(PathConstraint(c["mode"], i, c["name"],
                                      np.asarray(c.get("t", []), dtype=float), value, radius,
                                      kind=fixed or c["kind"]))
    return tuple(out)
