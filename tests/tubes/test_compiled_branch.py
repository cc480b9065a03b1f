"""The extended branches on the compiled kernels (tubes/compiled_branch.py, kernels/_branch.py)
equal the NumPy reference (M calls of tubes.continuous.partial_steps): x, Θ, ∂x/∂z, ∂Θ/∂z, t
and ∂t/∂z at the end of M RK4 steps, forwards (the ante branch) and backwards (the post
branch), M = 1, 3, 8, with a dense ∂h/∂z; on a built-in Lagrangian model (the planar
quadruped) and a model file (two_mass_hopper), with and without a held input sensitivity Θ_u
(feedback; random here, the built-in closed loop has none at its switch).  The rows'
own z-derivatives against finite differences run on the compiled path in
test_guard_crossing.py and test_window_substeps.py (the kernels are the default)."""

from pathlib import Path

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust import kernels
from sqp_robust.compiled.usermodel import load_model_file
from sqp_robust.problem.layout import initial_guess, plan_layout
from sqp_robust.problem.uncertainty import uncertainty_of
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.tubes import compiled_branch as cb
from sqp_robust.tubes.continuous import PointStates, _switch_side, sub_stepped_branch

pytest.importorskip("numba")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FRACTIONS = np.array([0.3, 0.6, 1.0])


def _problem(name):
    if (EXAMPLES / f"{name}.py").is_file():
        return sr.load_problem(str(EXAMPLES / f"{name}.json"),
                               model=load_model_file(str(EXAMPLES / f"{name}.py")))
    return sr.load_problem(name)


def _branches(problem):
    """Every switch's ante (forwards) and post (backwards) start, three points each, with a
    length and a dense ∂h/∂z that are not those of any window (so no step is special)."""
    model = problem.compiled_model()
    sensitivity, _ = uncertainty_of(problem, model)
    layout = plan_layout(problem)
    traj = simulate_plan(model, layout, problem.x0, problem.p_nominal, initial_guess(problem),
                         sensitivity=sensitivity, tangents=True)
    h_dt = np.linspace(-1.0, 1.0, layout.n_z) * 0.01
    for j in range(len(problem.modes) - 1):
        for post, sign in ((False, 1.0), (True, -1.0)):
            mt, _, one = _switch_side(model, traj, j, post)
            start = PointStates(*(None if getattr(one, f) is None
                                  else np.repeat(getattr(one, f), FRACTIONS.size, axis=0)
                                  for f in PointStates.__dataclass_fields__))
            h = sign * FRACTIONS * 0.4 * mt.dt
            yield model, traj, mt.name, start, h, sign * np.outer(FRACTIONS, h_dt)


def _relative(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-300))


def _with_held_input_sensitivity(start, n_u, rng):
    B, n_x, n_th, n_z = start.theta_z.shape
    return PointStates(start.x, start.theta, start.u, start.t, start.x_z, start.theta_z,
                       start.u_z, start.t_z, rng.standard_normal((B, n_u, n_th)),
                       rng.standard_normal((B, n_u, n_th, n_z)))


@pytest.mark.parametrize("name,closed", [("planar_quadruped", False), ("two_mass_hopper", False),
                                         ("two_mass_hopper", True)])
def test_the_compiled_branch_is_the_numpy_branch(name, closed, monkeypatch):
    problem = _problem(name)
    if not kernels.is_usable(problem.compiled_model()):
        pytest.skip("no compiled kernels for this model here")
    worst, compared = 0.0, 0
    rng = np.random.default_rng(0)
    for model, traj, mode, start, h, h_z in _branches(problem):
        if closed:
            start = _with_held_input_sensitivity(start, model.n_u, rng)
        S = traj.sensitivity.p_select
        for M in (1, 3, 8):
            got = cb.compiled_branch(model, mode, start, traj.p, S, h, h_z, M)
            assert got is not None
            monkeypatch.setenv(kernels.ENV_VAR, "numpy")
            assert cb.compiled_branch(model, mode, start, traj.p, S, h, h_z, M) is None
            ref = sub_stepped_branch(model, mode, start, traj.p, S, h, h_z, M)
            monkeypatch.delenv(kernels.ENV_VAR)
            for a, b in zip((ref.x, ref.theta, ref.x_z, ref.theta_z, ref.t, ref.t_z), got):
                assert a is not None and b is not None and a.shape == b.shape
                worst = max(worst, _relative(a, b))
                compared += 1
    assert compared > 0
    print(f"\n{name} (Θ_u {closed}): {compared} arrays, worst relative difference {worst:.1e}")
    assert worst <= 1e-12, worst


def test_without_tangents_and_without_sensitivity(monkeypatch):
    """x and Θ alone (the line search's value-only rows), and x alone (order 0)."""
    problem = _problem("two_mass_hopper")
    if not kernels.is_usable(problem.compiled_model()):
        pytest.skip("no compiled kernels for this model here")
    model, traj, mode, start, h, _ = next(iter(_branches(problem)))
    S = traj.sensitivity.p_select
    for keep in (("x", "theta", "u", "t", "theta_u"), ("x", "u", "t")):
        part = PointStates(*(getattr(start, f) if f in keep else None
                             for f in PointStates.__dataclass_fields__))
        got = cb.compiled_branch(model, mode, part, traj.p, S, h, None, 8)
        monkeypatch.setenv(kernels.ENV_VAR, "numpy")
        ref = sub_stepped_branch(model, mode, part, traj.p, S, h, None, 8)
        monkeypatch.delenv(kernels.ENV_VAR)
        assert got[2] is None and got[3] is None and got[5] is None
        assert (got[1] is None) == ("theta" not in keep)
        assert _relative(ref.x, got[0]) <= 1e-13
        if "theta" in keep:
            assert _relative(ref.theta, got[1]) <= 1e-13
        np.testing.assert_array_equal(ref.t, got[4])


def test_sub_stepped_branch_runs_compiled_by_default(monkeypatch):
    problem = _problem("two_mass_hopper")
    if not kernels.is_usable(problem.compiled_model()):
        pytest.skip("no compiled kernels for this model here")
    calls = []
    original = cb.branch_loop

    def spy():
        loop = original()
        calls.append(loop is not None)
        return loop

    monkeypatch.setattr(cb, "branch_loop", spy)
    model, traj, mode, start, h, h_z = next(iter(_branches(problem)))
    sub_stepped_branch(model, mode, start, traj.p, traj.sensitivity.p_select, h, h_z, 2)
    assert calls == [True]


@pytest.mark.parametrize("name", ["planar_quadruped", "two_mass_hopper"])
def test_the_back_off_samples_run_compiled_and_equal_the_reference(name, monkeypatch):
    """x alone over a batch of samples at their own parameters (the guard-crossing and
    guard-clearance back-offs, partial_steps without Θ or tangents): the compiled batched
    step equals the NumPy step, and crossing_samples (the whole plan re-simulated at each
    sample, then each sample's branch) is the same either way."""
    from sqp_robust.tubes.continuous import partial_steps
    from sqp_robust.tubes.guard_crossing import crossing_samples

    problem = _problem(name)
    if not kernels.is_usable(problem.compiled_model()):
        pytest.skip("no compiled kernels for this model here")
    model, traj, mode, start, h, _ = next(iter(_branches(problem)))
    rng = np.random.default_rng(1)
    P = problem.p_nominal + rng.uniform(-1, 1, (3, model.n_p)) * problem.delta_max
    x_only = PointStates(start.x, None, start.u, start.t)
    got = cb.compiled_state_steps(model, mode, start.x, start.u, P, start.t, h)
    assert got is not None
    offsets = rng.uniform(-1, 1, (4, model.n_p))
    z = initial_guess(problem)
    fast = crossing_samples(problem, z, offsets)
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")
    assert cb.compiled_state_steps(model, mode, start.x, start.u, P, start.t, h) is None
    ref = partial_steps(model, mode, x_only, P, None, h)[0]
    slow = crossing_samples(problem, z, offsets)
    monkeypatch.delenv(kernels.ENV_VAR)
    assert _relative(ref, got) <= 1e-14
    print(f"\n{name}: crossing_samples compiled vs NumPy, max difference {np.max(np.abs(fast - slow)):.1e} of {np.max(np.abs(slow)):.1e}")
    np.testing.assert_allclose(fast, slow, rtol=1e-10, atol=1e-12 * np.max(np.abs(slow)))


@pytest.mark.parametrize("name", ["planar_quadruped", "two_mass_hopper"])
def test_the_between_points_step_is_the_numpy_step(name, monkeypatch):
    """partial_steps with Θ and tangents (between_points: one step of φh from every sub-step
    start of a mode, a large batch) on the compiled recursion equals the NumPy recursion."""
    from sqp_robust.tubes import continuous

    problem = _problem(name)
    if not kernels.is_usable(problem.compiled_model()):
        pytest.skip("no compiled kernels for this model here")
    model = problem.compiled_model()
    sensitivity, _ = uncertainty_of(problem, model)
    traj = simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal,
                         initial_guess(problem), sensitivity=sensitivity, tangents=True)
    calls = []
    original = continuous.compiled_partial_step

    def spy(*args):
        out = original(*args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(continuous, "compiled_partial_step", spy)
    fast = [continuous.between_points(model, traj, mt, (0.25, 0.75)) for mt in traj.modes]
    assert calls and all(calls)
    monkeypatch.setattr(continuous, "compiled_partial_step", lambda *args: None)
    slow = [continuous.between_points(model, traj, mt, (0.25, 0.75)) for mt in traj.modes]
    worst = max(_relative(getattr(a, f), getattr(b, f)) for a, b in zip(slow, fast)
                for f in ("x", "theta", "x_z", "theta_z") if np.any(getattr(a, f)))
    print(f"\n{name}: between points, worst relative difference {worst:.1e}")
    assert worst <= 1e-13
