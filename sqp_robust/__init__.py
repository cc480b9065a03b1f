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

__version__ = "0.1.0"

# Names are imported on first use (PEP 562), so that ``import sqp_robust`` (and so the
# ``sqp-robust`` command's start-up, before its signal handler is installed) stays light.
_EXPORTS = {
    "CompiledModel": "sqp_robust.compiled", "load_model": "sqp_robust.compiled",
    "ReplayPlan": "sqp_robust.montecarlo", "monte_carlo": "sqp_robust.montecarlo",
    "MonteCarloResult": "sqp_robust.montecarlo", "IntegratorOptions": "sqp_robust.hybrid_sim",
    "replay": "sqp_robust.montecarlo", "sample_parameters": "sqp_robust.montecarlo",
    "PlanningNLP": "sqp_robust.nlp",
    "SensitivityReport": "sqp_robust.prediction", "sensitivity_report": "sqp_robust.prediction",
    "Problem": "sqp_robust.problem", "ProblemError": "sqp_robust.problem",
    "SolverOptions": "sqp_robust.problem", "load_problem": "sqp_robust.problem",
    "SolveResult": "sqp_robust.results",
    "PlanLayout": "sqp_robust.simulate", "SensitivitySpec": "sqp_robust.simulate",
    "simulate_plan": "sqp_robust.simulate",
    "IterationRecord": "sqp_robust.sqp", "SQPSolver": "sqp_robust.sqp", "solve": "sqp_robust.sqp",
}
_SUBMODULES = ("plotting",)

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
