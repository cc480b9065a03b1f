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
each {name, mode, kind: between | ante | post, t, value, radius, margin}."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.model.compiled import CompiledModel
from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.fields import (
    kind_of,
)
from sqp_robust.results.checks import check_result
from sqp_robust.simulation.trajectory import PlannedTrajectory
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
    from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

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
