"""The hold-input guess of a landing (sqp_robust.problem.guess.hold_guess): its switches are
the planned guards' roots on the true dynamics, a contact out of the planned order is refused
naming its row, and the last mode ends before its first unplanned contact."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from sqp_robust.models import planar_quadruped as pq
from sqp_robust.problem.guess import GuessError, hold_guess, touchdown_times
from sqp_robust.problem.loading import load_problem


@pytest.fixture(scope="module")
def problem():
    return load_problem("planar_quadruped")


def _closed_form_front_touchdown():
    """Under zero input the quadruped's flight is closed form (tests/model/test_lagrangian.py)."""
    def height(t):
        theta = pq.QDOT0[2] * t
        return (pq.Q0[1] - 9.81 * t ** 2 / 2 + pq.BODY_LENGTH / 2 * math.sin(theta)
                + pq.THIGH_LENGTH * math.sin(theta + pq.ALPHA_REST)
                + pq.SHANK_LENGTH * math.sin(theta + pq.BETA_REST))
    return brentq(height, 0.0, 0.2, xtol=1e-14)


def test_switches_are_the_guards_roots(problem):
    guess = hold_guess(problem)
    t_front, t_rear = guess.switch_times
    assert t_front == pytest.approx(_closed_form_front_touchdown(), abs=1e-9)
    # the rear touchdown (after the front impact: no closed form) against the DOP853 event
    # location of touchdown_times at 1e-12
    expected = touchdown_times(problem.compiled_model(), problem.mode_names, problem.x0,
                               problem.p_nominal)
    np.testing.assert_allclose(guess.switch_times, expected, atol=1e-8)
    # double stance has no unplanned-contact row: it keeps the planned duration
    assert guess.first_contact is None
    flight, front, double = problem.modes
    assert guess.end_time == pytest.approx(t_rear + double.intervals * double.guess_dt)
    assert guess.dts == pytest.approx((t_front / flight.intervals,
                                       (t_rear - t_front) / front.intervals, double.guess_dt))
    applied = guess.apply(problem)
    assert [m.guess_dt for m in applied.modes] == list(guess.dts)
    assert all(np.array_equal(a.guess_u, m.guess_u) for a, m in zip(applied.modes, problem.modes))


def test_a_contact_out_of_the_planned_order_is_refused(problem):
    """Pitching the other way, the rear foot lands first: the flight's rear_height (an
    unplanned contact) vanishes before the planned front touchdown."""
    x0 = np.array(problem.x0, float)
    x0[len(x0) // 2 + 2] = 1.0          # θ̇ = +1 instead of −1
    with pytest.raises(GuessError, match=r"mode flight: rear_height vanishes at t = .* "
                                         r"before the planned switch to front_stance"):
        hold_guess(replace(problem, x0=x0))


def test_the_last_mode_ends_before_its_first_unplanned_contact(problem):
    """flight → front_stance alone, the rear foot's height an unplanned contact there: the
    last mode lasts 0.8 of the time to the rear touchdown (shorter than its planned guess)."""
    constraints = tuple(replace(c, failure="unplanned_contact")
                        if (c.mode, c.name) == ("front_stance", "rear_height") else c
                        for c in problem.constraints if c.mode != "double_stance")
    front = replace(problem.modes[1], guess_dt=0.01)          # planned: 10 × 0.01 s
    short = replace(problem, modes=(problem.modes[0], front), constraints=constraints)
    t_front, t_rear = touchdown_times(problem.compiled_model(), problem.mode_names, problem.x0,
                                      problem.p_nominal)
    guess = hold_guess(short)
    row, t = guess.first_contact
    assert row == "rear_height"
    assert t == pytest.approx(t_rear, abs=1e-8)
    assert guess.end_time == pytest.approx(t_front + 0.8 * (t_rear - t_front), abs=1e-8)
    assert guess.dts[1] == pytest.approx(0.8 * (t_rear - t_front) / front.intervals, abs=1e-9)
