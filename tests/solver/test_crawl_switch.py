"""``globalisation: "auto"`` switches to the trust region on a crawl of its line search
(issue 33, item 1: solver/trust_region.py ``switch_on_crawl``), and a crawl test's window
does not span the switch (termination ``one_search``)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from sqp_robust.problem.description import SolverOptions
from sqp_robust.solver import trust_region as TR
from sqp_robust.solver.records import IterationRecord
from sqp_robust.solver.termination import (STAGNATION_WINDOW, crawled_feasible, one_search,
                                           stagnated)

OPTIONS = SolverOptions()


def record(k, violation, alpha, radius=None, cost=1.0, step=1e-2):
    return IterationRecord(k, cost, violation, step, alpha, False, 1.0, 100.0, "solved", 10,
                           0.0, 0.0, 0.0, 0.0, 0.0, trust_radius=radius)


def test_consecutive_cut_steps_are_counted_and_a_longer_one_resets_the_count():
    accepted = object()
    assert TR.crawling(0, accepted, 1.0 / 16.0, False) == 1
    assert TR.crawling(1, accepted, 1e-3, False) == 2
    assert TR.crawling(2, accepted, 0.125, False) == 0          # not cut enough
    assert TR.crawling(2, None, 1e-3, False) == 0               # nothing accepted
    assert TR.crawling(2, accepted, 1e-3, True) == 0            # a restoration step


def _search(globalisation, alphas, norm=0.8):
    """Line searches of a fake solver accepting at ``alphas`` in turn; the state after each."""
    solver = SimpleNamespace(options=replace(OPTIONS, globalisation=globalisation))
    steps = iter(alphas)
    solver.line_search = lambda state, direction, scaling: (object(), next(steps), False)
    state = SimpleNamespace(radius=None, cut_steps=0, searched_radius=None)
    direction = SimpleNamespace(norm=norm, restoration=False)
    radii = []
    for _ in alphas:
        TR.search(solver, state, direction, None)
        radii.append(state.radius)
    return radii


def test_auto_switches_after_two_cut_steps_with_a_quarter_of_the_step_as_radius():
    assert TR.CRAWL_SWITCH_STEPS == 2 and TR.CRAWL_SWITCH_ALPHA == 1.0 / 16.0
    assert _search("auto", [1.0, 0.0039, 0.002]) == [None, None, pytest.approx(0.2)]
    # a cut step, a full one, a cut one: never two in a row
    assert _search("auto", [0.002, 1.0, 0.002, 0.5]) == [None] * 4


@pytest.mark.parametrize("globalisation", ["merit", "filter"])
def test_other_globalisations_never_switch(globalisation):
    assert _search(globalisation, [0.002] * 5) == [None] * 5


def test_the_switch_can_be_turned_off(monkeypatch):
    monkeypatch.setattr(TR, "CRAWL_SWITCH", False)
    assert _search("auto", [0.002] * 5) == [None] * 5


def test_a_crawl_window_does_not_span_a_switch_of_the_step_search():
    n = STAGNATION_WINDOW + 1
    line = [record(k, 1e-2, 0.002) for k in range(n)]
    assert one_search(line) and stagnated(line, OPTIONS)
    # the last iteration a trust-region step (its α: ‖d‖∞ over the first trial's): the
    # window holds two step searches, so no crawl yet
    switched = line[:-1] + [record(n - 1, 1e-2, 0.002, radius=0.2)]
    assert not one_search(switched[-STAGNATION_WINDOW:]) and not stagnated(switched, OPTIONS)
    # a window of trust-region steps alone is judged as before
    region = [record(k, 1e-2, 0.1, radius=0.2) for k in range(n)]
    assert stagnated(region, OPTIONS)
    costs = [0.489475 - 3e-6 * k for k in range(n)]
    feasible = [record(k, 4e-11, 1e-4, cost=c, step=0.127) for k, c in enumerate(costs)]
    assert crawled_feasible(feasible, OPTIONS)
    feasible[-1] = replace(feasible[-1], trust_radius=0.03)
    assert not crawled_feasible(feasible, OPTIONS)
