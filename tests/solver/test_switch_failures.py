"""A failure label on the guard of the transition out of its mode.

The two-mass hopper of ``tests/data`` labels ``F_ground`` — the stance → flight2 guard —
``early_liftoff``.  At the sample's own liftoff F_ground reaches 0 by construction: that
crossing is the switch, not a failure (every sample used to "fail" there, value −0.0).  A real
violation — F_ground < 0 on entering stance, before the guard is armed — still fails, at the
touchdown instant and value of the closed form.
"""

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sqp_robust.model import kernels
from sqp_robust.model.compiled import CompiledModel
from sqp_robust.model.usermodel import generated_source_of_file
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.replays.compiled_loop import compiled_replay_usable
from sqp_robust.replays.engine import replay
from sqp_robust.replays.ops import mode_ops
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan

DATA = Path(__file__).parents[1] / "data"
LOOPS = ["compiled", "numpy", "plan"]     # the accurate replay's compiled / NumPy loop, plan grid
G, FOOT_MASS, DROP = 9.81, 0.1, 0.2       # the model's constants; the foot starts 0.2 m up


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    """The problem on the model's generated code imported from a file (a module built in
    memory, as a --model-file model is, runs the NumPy loop only: the compiled loop needs a
    file for numba's cache)."""
    _, source = generated_source_of_file(DATA / "two_mass_hopper.py")
    path = tmp_path_factory.mktemp("hopper") / "two_mass_hopper_generated.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("two_mass_hopper_generated", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module           # numba's cache locates a function by its module
    spec.loader.exec_module(module)
    return load_problem(DATA / "two_mass_hopper.json", model=CompiledModel(module))


def _replay(monkeypatch, problem, plan, P, loop):
    if loop == "compiled" and not kernels.available():
        pytest.skip("numba not installed")
    monkeypatch.setenv(kernels.ENV_VAR, "numpy" if loop == "numpy" else "auto")
    ops = mode_ops(problem.compiled_model(), plan)
    if loop != "plan":
        assert compiled_replay_usable(ops) == (loop == "compiled")
    options = IntegratorOptions("plan" if loop == "plan" else "accurate")
    return replay(problem.compiled_model(), plan, P, record=False, options=options,
                  margins=loop != "plan")


def _samples(problem, n=64, seed=3):
    rng = np.random.default_rng(seed)
    return problem.p_nominal + rng.uniform(-1, 1, (n, 3)) * problem.delta_max


def _liftoff_time(p, plan):
    """Touchdown and liftoff of the passive plan (u = 0) by SciPy event location."""
    mb, k, c = p

    def force(s):
        return k * (0.3 - (s[0] - s[1])) - c * (s[2] - s[3])

    t_td = np.sqrt(2 * DROP / G)
    x_td = [0.5 - 0.5 * G * t_td ** 2, 0.0, -G * t_td, 0.0]

    def stance(_, s):
        return [s[2], 0.0, force(s) / mb - G, 0.0]

    def ground(_, s):
        return force(s) + FOOT_MASS * G

    ground.terminal, ground.direction = True, -1
    sol = solve_ivp(stance, (t_td, t_td + 1.0), x_td, events=ground, rtol=1e-12, atol=1e-12)
    return t_td, float(sol.t_events[0][0])


@pytest.mark.parametrize("loop", LOOPS)
def test_the_guard_labelled_as_a_failure_reaching_zero_at_the_switch_is_the_switch(
        monkeypatch, hopper, loop):
    plan = ReplayPlan.from_decision(hopper, plan_layout(hopper), initial_guess(hopper))
    assert np.all(plan.inputs[1] == 0.0)          # the guess: passive, u = 0
    assert ("stance", "F_ground", "early_liftoff") in plan.checks
    # the label alone (the passive guess bottoms out otherwise, and a failed sample stops)
    plan = dataclasses.replace(plan, checks=(("stance", "F_ground", "early_liftoff"),))
    P = _samples(hopper)
    rep = _replay(monkeypatch, hopper, plan, P, loop)
    assert np.isfinite(rep.switch_times).all()          # every sample lands and lifts off
    assert "early_liftoff" not in set(rep.failure[rep.failed])
    if loop != "plan":      # its margin (sqp-robust verify's) is 0 there, not −3e-11
        np.testing.assert_array_equal(rep.margins[:, 0], 0.0)
    if loop != "plan":      # the liftoff is the sample's own (guard F_ground = 0), to 1e-9 s
        for b in (0, 17, 40):
            t_td, t_lo = _liftoff_time(P[b], plan)
            assert abs(rep.switch_times[b, 0] - t_td) < 1e-9
            assert abs(rep.switch_times[b, 1] - t_lo) < 1e-8


@pytest.mark.parametrize("loop", LOOPS)
def test_a_ground_force_negative_on_entering_stance_is_still_an_early_liftoff(
        monkeypatch, hopper, loop):
    """u = −40 N in the first stance interval: F_ground = −c ż_b + u + m_f g < 0 at touchdown
    (ż_b = −√(2 g 0.2), the leg at its rest length), before the guard is armed."""
    layout = plan_layout(hopper)
    z = initial_guess(hopper).copy()
    inputs, dts = layout.unpack(z)
    inputs[1][0] = -40.0
    plan = ReplayPlan(layout.modes, layout.intervals, tuple(dts), tuple(inputs), hopper.x0,
                      layout.substeps, 0.0, (("stance", "F_ground", "early_liftoff"),))
    P = _samples(hopper)
    rep = _replay(monkeypatch, hopper, plan, P, loop)
    t_td = np.sqrt(2 * DROP / G)
    expected = P[:, 2] * np.sqrt(2 * G * DROP) - 40.0 + FOOT_MASS * G
    assert (expected < 0).all()
    assert (rep.failure == "early_liftoff").all()
    if loop != "plan":      # and its margin is that value (a failure is a negative margin)
        np.testing.assert_allclose(rep.margins[:, 0], expected, rtol=0, atol=1e-6)
    assert (rep.failure_mode == 1).all() and (rep.failure_constraint == "F_ground").all()
    tol = 1e-9 if loop != "plan" else 1e-6
    np.testing.assert_allclose(rep.failure_time, t_td, rtol=0, atol=tol)
    np.testing.assert_allclose(rep.failure_value, expected, rtol=0, atol=1e-6)
