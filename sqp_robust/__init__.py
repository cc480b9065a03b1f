"""sqp-robust: contact-robust trajectory optimisation of hybrid systems.

Plans inputs and phase durations whose contact constraints hold for every parameter in an
uncertainty set, using hybrid parametric sensitivities (Belvedere et al., eqs. 4, 12–15) and
sensitivity tubes (eqs. 6–7)::

    import sqp_robust as sr
    problem = sr.load_problem("slip_hopper")
    result = sr.solve(problem, "robust")
    report = sr.monte_carlo(problem, result, samples=100)
"""

from sqp_robust import plotting
from sqp_robust.compiled import CompiledModel, load_model
from sqp_robust.hybrid_sim import IntegratorOptions
from sqp_robust.montecarlo import MonteCarloResult, ReplayPlan, monte_carlo, replay, sample_parameters
from sqp_robust.nlp import PlanningNLP
from sqp_robust.prediction import SensitivityReport, sensitivity_report
from sqp_robust.problem import Problem, ProblemError, SolverOptions, load_problem
from sqp_robust.results import SolveResult
from sqp_robust.simulate import PlanLayout, SensitivitySpec, simulate_plan
from sqp_robust.sqp import IterationRecord, SQPSolver, solve

__version__ = "0.1.0"

__all__ = ["CompiledModel", "load_model", "ReplayPlan", "monte_carlo", "replay",
           "IntegratorOptions", "MonteCarloResult",
           "sample_parameters", "PlanningNLP", "SensitivityReport", "sensitivity_report",
           "Problem", "ProblemError", "SolverOptions", "load_problem", "SolveResult",
           "PlanLayout", "SensitivitySpec", "simulate_plan", "IterationRecord", "SQPSolver",
           "solve", "plotting"]
