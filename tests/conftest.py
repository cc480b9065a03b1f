"""Test-session settings: the generated-code cache of user models lives in a temporary
directory (never in the user's ~/.cache), shared by in-process and subprocess CLI runs."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_code_cache(tmp_path_factory):
    previous = os.environ.get("SQP_ROBUST_CACHE_DIR")
    os.environ["SQP_ROBUST_CACHE_DIR"] = str(tmp_path_factory.mktemp("code-cache"))
    yield
    if previous is None:
        os.environ.pop("SQP_ROBUST_CACHE_DIR", None)
    else:
        os.environ["SQP_ROBUST_CACHE_DIR"] = previous


@pytest.fixture(scope="session")
def solved():
    """``solved(problem, formulation, first_order=False)``: the plan of a built-in problem,
    solved once per test session (a SolveResult is frozen; ``to_json()`` gives a fresh dict)."""
    import sqp_robust as sr

    plans = {}

    def plan(name: str, formulation: str, first_order: bool = False):
        key = (name, formulation, first_order)
        if key not in plans:
            problem = sr.load_problem(name)
            plans[key] = sr.solve(problem.first_order() if first_order else problem,
                                  formulation)
        return plans[key]

    return plan
