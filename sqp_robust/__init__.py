"""sqp-robust: contact-robust trajectory optimisation of hybrid systems.

Plans inputs and phase durations whose contact constraints hold for every parameter in an
uncertainty set, using hybrid parametric sensitivities (Belvedere et al., eqs. 4, 12–15) and
sensitivity tubes (eqs. 6–7)::

    import sqp_robust as sr
    problem = sr.load_problem("slip_hopper")
    result = sr.solve(problem, "robust")
    report = sr.monte_carlo(problem, result, samples=100)
"""

import importlib

from sqp_robust import _moved
from sqp_robust.common.version import VERSION as __version__  # noqa: F401

_moved.install()

# Names are imported on first use (PEP 562), so that ``import sqp_robust`` (and so the
# ``sqp-robust`` command's start-up, before its signal handler is installed) stays light.
_EXPORTS = {
    "CompiledModel": "sqp_robust.compiled.model", "load_model": "sqp_robust.compiled.model",
    "ReplayPlan": "sqp_robust.replays.plan", "monte_carlo": "sqp_robust.analysis.montecarlo",
    "MonteCarloResult": "sqp_robust.analysis.montecarlo",
    "IntegratorOptions": "sqp_robust.replays.options", "replay": "sqp_robust.replays.engine",
    "sample_parameters": "sqp_robust.analysis.sampling",
    "PlanningNLP": "sqp_robust.solver.nlp",
    "SensitivityReport": "sqp_robust.analysis.prediction", "sensitivity_report": "sqp_robust.analysis.prediction",
    "Problem": "sqp_robust.problem.description",
    "ProblemError": "sqp_robust.problem.description",
    "SolverOptions": "sqp_robust.problem.description", "load_problem": "sqp_robust.problem.loading",
    "SolveResult": "sqp_robust.results.solve_result",
    "PlanLayout": "sqp_robust.problem.layout", "SensitivitySpec": "sqp_robust.problem.uncertainty",
    "simulate_plan": "sqp_robust.simulation.planned",
    "IterationRecord": "sqp_robust.solver.records", "SQPSolver": "sqp_robust.solver.sqp",
    "solve": "sqp_robust.solver.api",
    "verify": "sqp_robust.analysis.verify", "VerifyResult": "sqp_robust.analysis.verify_report",
    "solve_refined": "sqp_robust.analysis.refinement",
}
_SUBMODULES = ("common", "model", "problem", "simulation", "tubes", "results", "replays", "solver",
               "analysis", "plotting", "cli")

__all__ = list(_EXPORTS) + list(_SUBMODULES)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"sqp_robust.{name}")
    else:
        raise AttributeError(f"module 'sqp_robust' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
