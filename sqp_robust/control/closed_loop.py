"""Model-predictive control on the true hybrid system: :func:`mpc` runs the closed loop of
:mod:`sqp_robust.control.loop` for parameter samples of the uncertainty set and reports, per
sample, the executed trajectory and its failure, per period the re-solve's time, iterations
and status (:class:`MPCResult`, its JSON with ``schema_version``)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from sqp_robust.analysis.sampling import sample_parameters
from sqp_robust.analysis.statistics import probability_json
from sqp_robust.common.progress import per_item_callback, progress_lines
from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.control.horizon import HeldPlan
from sqp_robust.control.loop import Controller, SampleRun, run_sample
from sqp_robust.control.replan import PlanSolvers
from sqp_robust.problem.description import Problem
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.results.solve_result import SolveResult
from sqp_robust.solver.sqp import SQPSolver


@dataclass(frozen=True, eq=False)
class MPCResult:
    """The closed-loop runs of :func:`mpc`: the settings, the initial plan and one
    :class:`~sqp_robust.control.loop.SampleRun` per sample."""

    problem: Problem
    formulation: str
    period: float
    rti: bool
    seed: Optional[int]
    initial: SolveResult
    runs: tuple[SampleRun, ...]

    @property
    def failures(self) -> int:
        return sum(run.failed for run in self.runs)

    def solve_times(self) -> np.ndarray:
        """Every period's re-solve wall time (s), all samples."""
        return np.array([r.solve_s for run in self.runs for r in run.periods])

    def solve_cpu_times(self) -> np.ndarray:
        """Every period's re-solve process CPU time (s): the rate on one core under load."""
        return np.array([r.solve_cpu_s for run in self.runs for r in run.periods])

    def iterations(self) -> np.ndarray:
        return np.array([r.iterations for run in self.runs for r in run.periods], dtype=int)

    def failure_labels(self) -> dict:
        counts: dict = {}
        for run in self.runs:
            if run.failed:
                counts[run.failure[0]] = counts.get(run.failure[0], 0) + 1
        return counts

    def summary(self) -> dict:
        """Failure rate (95 % Clopper–Pearson), costs and per-period timing."""
        times, n = self.solve_times(), len(self.runs)
        kept = sum(run.kept for run in self.runs)
        cpu = self.solve_cpu_times()
        timing = {} if not times.size else {
            "periods": int(times.size), "median_s": float(np.median(times)),
            "p99_s": float(np.percentile(times, 99)), "max_s": float(times.max()),
            "median_cpu_s": float(np.median(cpu)), "p99_cpu_s": float(np.percentile(cpu, 99)),
            "median_iterations": float(np.median(self.iterations())), "kept": int(kept)}
        if self.rti:
            timing["rti_fallbacks"] = sum(r.rti_step == "line_search" for run in self.runs
                                          for r in run.periods)
        return {"samples": n, "failures": self.failures,
                "failure_probability": probability_json(self.failures, n),
                "failure_labels": self.failure_labels(),
                "effort_mean": float(np.mean([r.effort for r in self.runs])),
                "terminal_cost_mean": float(np.mean([r.terminal_cost for r in self.runs])),
                "timing": timing}

    def to_json(self) -> dict:
        return {"schema_version": SCHEMA_VERSION, "kind": "mpc", "problem": self.problem.name,
                "formulation": self.formulation, "period": self.period, "rti": self.rti,
                "seed": self.seed, "initial_plan": {"status": self.initial.status,
                                                    "cost": self.initial.cost,
                                                    "iterations": self.initial.iterations,
                                                    "z": self.initial.z.tolist()},
                "summary": self.summary(), "samples": [r.to_json() for r in self.runs]}


def initial_plan(problem: Problem, formulation: str = "robust") -> SolveResult:
    """The plan at the nominal parameters from the problem's x₀: the controller's first plan
    and the open-loop plan it is compared with."""
    return SQPSolver(problem, formulation).solve()


def controller(problem: Problem, initial: SolveResult, rti: bool = False,
               options: Optional[IntegratorOptions] = None,
               log: Optional[Callable[[str], None]] = None, max_iterations: int = 20,
               reuse: bool = True, rti_line_search: bool = False) -> Controller:
    """The controller of ``initial``'s formulation, holding ``initial``'s plan first; its
    re-solves keep ``initial``'s back-off fixed (``reuse``, ``rti_line_search``:
    :class:`~.replan.PlanSolvers`)."""
    solvers = PlanSolvers(initial.formulation, rti, initial.backoff, max_iterations, reuse,
                          rti_line_search)
    if initial.history:       # RTI: the QP's ℓ1 penalty starts where the initial plan's ended
        solvers.penalty = float(initial.history[-1].penalty)
    return Controller(problem, solvers, HeldPlan.of(problem, 0, 0.0, initial.z),
                      options or IntegratorOptions(), log)


def mpc(problem: Problem, samples: int = 20, period: float = 0.02, rti: bool = False,
        seed: Optional[int] = 0, formulation: str = "robust", p_samples=None,
        initial: Optional[SolveResult] = None, options: Optional[IntegratorOptions] = None,
        progress=False, on_sample: Optional[Callable[[int, SampleRun], None]] = None,
        trace: int = 0, reuse: bool = True, log: Optional[Callable[[str], None]] = None,
        rti_line_search: bool = False) -> MPCResult:
    """Closed-loop runs at ``samples`` parameter vectors drawn uniformly from the problem's
    uncertainty ellipsoid (``seed``; or the given ``p_samples``), period ``period`` s, full
    re-solves or RTI (the safeguarded full step, :mod:`~.rti`; ``rti_line_search``: one
    SQP iteration with its line search instead).  ``initial``: the first plan (default: solved here); ``trace``: pieces
    per period recorded with their checked constraints (:func:`~.loop.run_sample`);
    ``reuse`` (default): one solver per first mode updated to each new state (the same
    re-solves as a solver set up every period, ``reuse=False``; :class:`~.replan.PlanSolvers`).  ``progress``: the library's convention
    (:mod:`sqp_robust.common.progress`: the controller's lines — a kept plan, a re-identified
    phase); ``on_sample(b, run)`` is called after every sample.  ``log=`` (a line callable)
    is the same as ``progress=`` and warns."""
    if log is not None:
        warnings.warn("mpc(log=...) is deprecated; pass the callable as progress=",
                      DeprecationWarning, stacklevel=2)
        progress = log
    on_sample = on_sample or per_item_callback(progress, "mpc", "on_sample")
    log = None if on_sample is progress else progress_lines(progress)
    if not period > 0 or not np.isfinite(period):
        raise ValueError(f"period must be a positive number of seconds, got {period!r}")
    if problem.feedback is not None:
        raise ValueError("mpc replans open-loop plans; the problem has a feedback law")
    P = (sample_parameters(problem.p_nominal, problem.delta_max, samples, "ellipsoid", seed)
         if p_samples is None else np.atleast_2d(np.asarray(p_samples, dtype=float)))
    if initial is None:
        initial = initial_plan(problem, formulation)
    if not initial.success:
        raise ValueError(f"the initial plan was not solved ({initial.status}: "
                         f"{initial.message})")
    ctrl = controller(problem, initial, rti, options, log, reuse=reuse,
                      rti_line_search=rti_line_search)
    runs = []
    for b, p in enumerate(P):
        runs.append(run_sample(ctrl, p, period, b, trace))
        if on_sample is not None:
            on_sample(b, runs[-1])
    return MPCResult(problem, initial.formulation, float(period), bool(rti), seed, initial,
                     tuple(runs))
