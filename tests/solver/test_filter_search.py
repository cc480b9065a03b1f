"""The filter line search (solver/filter.py; Wächter & Biegler 2006), the trust region
(solver/trust_region.py) and where a solve's time goes (issue 33, levers 1 and 5): the
filter's tests by hand, filter and trust-region solves that reach the reference costs of the
merit search, and iteration records that account for the solve."""

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.problem.loading import load_problem
from sqp_robust.solver import filter as F
from sqp_robust.solver.api import solve
from sqp_robust.solver.sqp import SQPSolver

DATA = Path(__file__).parents[1] / "data"
SLIP_ROBUST = 31.6904          # REFERENCE-COUNTS: the first-order SLIP robust plan's cost


def test_the_filter_forbids_the_region_of_its_corners():
    filt = F.Filter.start(2.0, 1.0)
    assert filt.theta_max == pytest.approx(2e4) and filt.theta_min == pytest.approx(2e-4)
    filt = filt.augmented(1.0, 5.0)               # corner (1 − 1e-5, 5 − 1e-8)
    assert filt.acceptable(0.5, 100.0)            # less violation
    assert filt.acceptable(3.0, 4.9)              # less cost
    assert not filt.acceptable(1.0, 5.0)          # the iterate itself
    assert not filt.acceptable(2e4, -1e9)         # θ ≥ θ_max
    assert not filt.acceptable(np.nan, 0.0)
    # a corner that dominates an earlier one replaces it
    assert len(filt.augmented(0.5, 4.0).corners) == 1
    assert len(filt.augmented(0.5, 6.0).corners) == 2


def test_switching_condition_and_the_two_step_types():
    filt = F.Filter.start(1.0, 1.0)               # θ_min = 1e-4
    # nearly feasible, the cost model decreases: an f-type step judged by Armijo on f alone
    assert F.switching(-1.0, 1.0, 1e-6)
    accept = F.judge(filt, 1e-6, 1.0, -1.0, 1.0, 5e-6, 0.5)
    assert accept.accepted and accept.f_type      # more violation, less cost: accepted
    assert not F.judge(filt, 1e-6, 1.0, -1.0, 1.0, 5e-6, 1.0).accepted   # no Armijo decrease
    # far from feasible: an h-type step, either measure decreasing is enough
    assert not F.switching(-1e-3, 1.0, 0.5)      # (1e-3)^2.3 < 0.5^1.1
    h = F.judge(filt, 0.5, 1.0, -1e-3, 1.0, 0.4, 1.2)
    assert h.accepted and not h.f_type
    assert not F.judge(filt, 0.5, 1.0, -1e-3, 1.0, 0.6, 1.2).accepted
    # α_min (eq. 23) is positive and below every step tried by halving from 1
    assert 0.0 < F.alpha_min(filt, 0.5, -1e-3) < 1e-5


def test_filter_search_takes_the_correction_when_the_full_step_adds_violation():
    filt = F.Filter.start(1e-3, 1.0).augmented(1e-3, 1.0)
    calls = []

    def trial(alpha, first):
        calls.append(alpha)
        return "full", 0.2, 1.0 + alpha            # more violation and more cost: rejected

    def corrected(values):
        assert values == "full"
        return "soc", 1e-4, 0.99                    # the correction removes the violation

    out = F.filter_search(filt, 1e-3, 1.0, -1.0, trial, corrected, 20)
    assert (out.accepted, out.alpha, out.corrected) == ("soc", 1.0, True)
    assert calls == [1.0]


@pytest.mark.parametrize("u, solver", [
    (100.0, {"globalisation": "filter"}), (-100.0, {"globalisation": "filter"}),
    (100.0, {"globalisation": "trust_region"}), (-100.0, {"globalisation": "trust_region"}),
    # a trust region starting at 1 % of the bound widths must grow to get there (from
    # u = −100 it ends in another local minimum, cost 41.33: a small Δ₀ is not neutral)
    (100.0, {"globalisation": "trust_region", "trust_region": 0.01})])
def test_filter_and_trust_region_solves_reach_the_reference_costs(u, solver):
    """From poor guesses (J(z₀) = 1.5e4)."""
    data = load_problem("slip_hopper").first_order().to_json()
    data["modes"][1]["initial_guess"]["u"] = [u]
    data["solver"] = solver
    result = solve(load_problem(data), "robust", strategy="direct")
    assert result.status == "solved", result.message
    assert result.cost == pytest.approx(SLIP_ROBUST, abs=1e-4)
    assert result.max_violation <= 1e-6


def test_an_unknown_globalisation_is_refused_naming_the_field():
    data = load_problem("slip_hopper").to_json()
    data["solver"] = {"globalisation": "watchdog"}
    with pytest.raises(ValueError, match="solver.globalisation"):
        load_problem(data)


@pytest.mark.parametrize("name, tube", [("slip_hopper", "first_order"),
                                        ("slip_hopper", "own"),
                                        ("variants/slip_N30_guess.json", "first_order")])
def test_the_records_account_for_the_solve_time(name, tube):
    """Every second of a run in its records: the sum of their parts (linearisation,
    direction with every QP solve, line search with its recovery, back-off, the rest) is the
    run's wall time (SolveResult.solve_time_s: the run itself, from its starting point to
    its result) to within the bookkeeping between the timed parts."""
    problem = load_problem(str(DATA / name) if name.endswith(".json") else name)
    if tube == "first_order":
        problem = problem.first_order()
    solver = SQPSolver(problem, "robust", strategy="direct")
    result = solver.solve()
    assert result.history
    accounted = sum(h.accounted_s for h in result.history)
    assert accounted <= result.solve_time_s
    assert result.solve_time_s - accounted <= 0.02 * result.solve_time_s + 0.02, \
        (accounted, result.solve_time_s)


def test_the_records_name_every_qp_solve():
    result = solve(load_problem("slip_hopper"), "robust", strategy="direct")
    counts = Counter(s for h in result.history for s in h.qp_solves)
    assert all(h.qp_solves for h in result.history)
    assert sum(counts.values()) >= len(result.history)
    assert all(s.split(":")[0] in ("daqp", "osqp") for s in counts)
    assert all(h.direction_time_s >= h.qp_time_s for h in result.history)


def _record(k, solves):
    from sqp_robust.solver.records import IterationRecord
    return IterationRecord(k, 1.0, 0.0, 1e-5, 1.0, False, 1.0, 100.0, "solved", 10, 0.0, 0.0,
                           0.0, 0.0, 0.0, qp_solves=solves)


def test_a_stationary_window_of_exact_steps_needs_no_tighter_qp():
    from sqp_robust.solver.termination import STATIONARY_WINDOW, exact_steps

    exact = [_record(k, ("daqp:solved",)) for k in range(STATIONARY_WINDOW)]
    assert exact_steps(exact)
    assert not exact_steps(exact[1:])                            # a window too short
    mixed = exact[:-1] + [_record(9, ("daqp:solved", "osqp:inaccurate"))]
    assert not exact_steps(mixed)                                # an ADMM step among them
    assert not exact_steps(exact[:-1] + [_record(9, ())])        # unknown solves


def test_the_cli_offers_every_globalisation():
    import argparse

    from sqp_robust.cli.parser import add_solve_arguments
    from sqp_robust.problem.description import GLOBALISATIONS

    parser = argparse.ArgumentParser()
    add_solve_arguments(parser)
    action = next(a for a in parser._actions if a.dest == "globalisation")
    assert tuple(action.choices) == GLOBALISATIONS


def test_cli_globalisation(tmp_path):
    import json

    from cli_runner import run

    slip = tmp_path / "slip_first_order.json"
    slip.write_text(json.dumps(load_problem("slip_hopper").first_order().to_json()))
    out = tmp_path / "r.json"
    code, _, err = run(["solve", slip, "--globalisation", "filter", "--out", out])
    assert code == 0, err
    result = json.loads(out.read_text())
    assert result["status"] == "solved"
    assert result["cost"] == pytest.approx(SLIP_ROBUST, abs=1e-4)
    code, _, err = run(["solve", slip, "--globalisation", "watchdog"])
    assert code == 2 and "--globalisation" in err


def test_the_trust_region_shrinks_on_a_rejected_step_and_grows_on_a_good_one():
    from types import SimpleNamespace

    from sqp_robust.solver import trust_region as T

    class Values(SimpleNamespace):
        def max_violation(self):              # infeasible: not a stalled end
            return 1.0

    merits = iter([0.9, 0.5])                 # φ₀ = 1: the first step rises, the second falls

    class Solver:
        options = SimpleNamespace(line_search_steps=5, tolerance=1e-6,
                                  constraint_tolerance=1e-6)
        linearise_trials = False

        def merit(self, values, scaling, penalty):
            return 1.0 if values is state.values else values.phi

        def _trial(self, z, state, linearise):
            return Values(z=z, phi=next(merits) + 0.2 * (len(calls) == 0))

        def _second_order_correction(self, *args):
            return None

        def direction(self, state, values, scaling, penalty):
            calls.append(state.radius)
            return SimpleNamespace(norm=state.radius, step=np.full(2, state.radius),
                                   predicted=0.4, penalty=penalty, qp=SimpleNamespace(ok=True))

    calls = []
    state = SimpleNamespace(values=Values(z=np.zeros(2)), radius=1.0)
    first = SimpleNamespace(norm=1.0, step=np.ones(2), predicted=0.5, penalty=10.0,
                            qp=SimpleNamespace(ok=True))
    accepted, alpha, corrected, used = T.trust_region_search(Solver(), state, first, None)
    # φ 1 → 1.1: rejected, Δ = ¼‖d‖ = 0.25, the QP again; φ 1 → 0.5 of a predicted 0.4:
    # ratio 1.25 on the box, Δ doubled
    assert calls == [0.25] and accepted.phi == 0.5 and not corrected
    assert alpha == pytest.approx(0.25) and used.norm == 0.25
    assert state.radius == pytest.approx(0.5)
