"""The result of a solve: :class:`SolveResult`, the one hand-off of a plan.

In the spirit of ``scipy.optimize.OptimizeResult`` (``status``, ``message`` and the
numbers), it is what :func:`sqp_robust.solve` returns; :meth:`SolveResult.to_json` writes the
result JSON of METHOD.md and :meth:`SolveResult.from_json` reads one back (the codec:
:mod:`sqp_robust.results.result_json`; older files' key names: :mod:`sqp_robust.results.compat`).
Wherever the library accepts a result it accepts either.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem
from sqp_robust.results import result_json
from sqp_robust.results import compat
from sqp_robust.simulation.trajectory import PlannedTrajectory
from sqp_robust.tubes.path import PathConstraint

# moved in 0.3 to the codec and the compatibility module: old imports warn, until 0.4
_MOVED = {"RENAMED_KEYS": "compat", "RENAMED_MODE_KEYS": "compat", "ALSO_WRITTEN": "compat",
          "ALSO_WRITTEN_MODE": "compat", "with_old_names": "compat",
          "upgrade_result_keys": "compat", "result_kind": "result_json"}


def __getattr__(name: str):
    if name in _MOVED:
        where = f"sqp_robust.results.{_MOVED[name]}"
        warnings.warn(f"sqp_robust.results.solve_result.{name} is deprecated since "
                      f"sqp-robust 0.3; import it from {where}", DeprecationWarning,
                      stacklevel=2)
        import importlib

        return getattr(importlib.import_module(where), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    # {(mode index, constraint, kind): array} imposed in the last solve, and the back-off
    # rounds, one entry per computation of β (JSON ``second_order``; 0.2: ``refinement``)
    backoff: Optional[dict] = None
    backoff_upper: Optional[dict] = None     # its counterpart above (reported, not imposed)
    backoff_rounds: tuple = ()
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
    def refinement(self) -> tuple:
        """Deprecated name of :attr:`backoff_rounds` (scenario refinement is another thing)."""
        warnings.warn("SolveResult.refinement is deprecated since sqp-robust 0.3; use "
                      "SolveResult.backoff_rounds", DeprecationWarning, stacklevel=2)
        return self.backoff_rounds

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
        """The result JSON of METHOD.md (:func:`~sqp_robust.results.result_json.result_to_json`)."""
        return result_json.result_to_json(self)

    @classmethod
    def from_json(cls, data: dict, model: Optional[CompiledModel] = None,
                  problem: Optional[Problem] = None) -> "SolveResult":
        """A result read back from its JSON: validated, old key names accepted, nothing
        re-simulated (:func:`~sqp_robust.results.result_json.fields_from_json`).

        ``model``: the user's compiled model when the result was solved with a model file.
        ``problem``: the problem of a result JSON that does not carry its own
        ``problem_definition`` (METHOD.md's minimal result, e.g. a plan of another tool).
        ``trajectory`` holds what the file records — x (and Θ) at every sub-step point of
        every mode, no z-derivatives and no switch records (None if the file has no points).
        """
        return cls(**result_json.fields_from_json(data, model, problem))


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
        return compat.upgrade_result_keys(result)
    raise TypeError(f"expected a SolveResult or a result JSON dict, got {type(result).__name__}")
