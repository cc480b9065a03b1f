"""Model sanity checks (sqp_robust.solver.sanity): guards that can switch, constraints that can be
tightened at a switch — through the CLI (exit 2, one line) and the library."""

import json
from pathlib import Path

import numpy as np
import pytest

from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.sanity import ModelSanityError, check_guards, guard_profiles, guard_rate
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.problem.layout import initial_guess, plan_layout as layout_of
from sqp_robust.solver.api import solve
from cli_runner import run

SLIP_SOURCE = Path(__file__).resolve().parents[2] / "models" / "slip_hopper.py"




def slip_variant(tmp_path: Path, guard: str) -> tuple[str, str]:
    """The SLIP model written as a user model file with another touchdown guard."""
    source = SLIP_SOURCE.read_text().replace("guard=z - leg_length", f"guard={guard}")
    assert f"guard={guard}" in source
    model = tmp_path / "slip_user.py"
    model.write_text(source)
    problem = tmp_path / "slip_user.json"
    problem.write_text(json.dumps(load_problem("slip_hopper").to_json()))
    return str(model), str(problem)


@pytest.mark.parametrize("mode", ["nominal", "robust"])
def test_wrong_sign_guard_exits_2_with_one_line_naming_the_transition(tmp_path, mode):
    model, problem = slip_variant(tmp_path, "leg_length - z")
    out = tmp_path / "r.json"
    code, stdout, err = run(["solve", problem, "--model-file", model, "--formulation", mode,
                             "--out", out])
    assert code == 2 and stdout == "" and not out.exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "transition flight->stance" in lines[0] and "mode flight" in lines[0]
    assert "never positive" in lines[0] and "sign reversed" in lines[0]
    assert "g = -0.25 at the start" in lines[0]          # the value: ℓ₀ − z₀ = 0.25 − 0.5


def test_sensitivity_of_a_wrong_sign_guard_exits_2(tmp_path):
    model, problem = slip_variant(tmp_path, "leg_length - z")
    code, stdout, err = run(["sensitivity", problem, "--model-file", model, "--perturb",
                             "1.1,110"])
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1
    assert "transition flight->stance" in err


def test_right_guard_passes_and_its_rate_is_reported_at_the_switch():
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    traj = simulate_plan(model, layout_of(problem), problem.x0, problem.p_nominal,
                         initial_guess(problem))
    (prof,) = guard_profiles(model, traj)
    assert prof.armed() and prof.g[0] == pytest.approx(0.25)
    # the unloaded leg touches down at the end of the guess, falling at √(2 g 0.25) m/s
    assert prof.g_dot == pytest.approx(-np.sqrt(2 * 9.81 * 0.25), rel=1e-3)
    check_guards(model, traj, "solution")


def test_guard_rate_matches_a_finite_difference_along_the_trajectory():
    problem = load_problem("planar_quadruped")
    model = problem.compiled_model()
    traj = simulate_plan(model, layout_of(problem), problem.x0, problem.p_nominal,
                         initial_guess(problem))
    tr = model.transition("flight", "front_stance")
    mt = traj.modes[0]
    u = mt.inputs[0]
    h = 1e-6
    for k, s in ((2, 1), (9, 3)):
        x, t = mt.x[k, s], mt.t[k, s]
        f = model.mode("flight").dynamics(model.stack(x, u, traj.p, t), 0)[0].value
        g = [float(tr.guard(model.stack(x + sign * h * f, u, traj.p, t + sign * h), 0).value)
             for sign in (1.0, -1.0)]
        rate = float(guard_rate(model, tr, model.stack(x, u, traj.p, t)))
        assert rate == pytest.approx((g[0] - g[1]) / (2 * h), rel=1e-6, abs=1e-9)


def test_a_guard_crossing_from_below_at_the_solution_is_rejected():
    # a plan whose flight ends while the body is still rising has ġ > 0 at the switch
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    layout = layout_of(problem)
    z = initial_guess(problem)
    traj = simulate_plan(model, layout, np.array([0.25, 3.0]), problem.p_nominal, z)
    with pytest.raises(ModelSanityError, match=r"flight->stance.*from above.*ġ = g_t \+ g_x f"):
        check_guards(model, traj, "solution")


def test_armed_once_positive_accepts_a_guard_that_starts_at_zero():
    # the guard of the liftoff kind starts at 0: flight from the guard itself, rising
    problem = load_problem("slip_hopper")
    model = problem.compiled_model()
    z = initial_guess(problem)
    traj = simulate_plan(model, layout_of(problem), np.array([0.25, 1.5]), problem.p_nominal, z)
    (prof,) = guard_profiles(model, traj)
    assert prof.g[0] == pytest.approx(0.0, abs=1e-12) and prof.armed()


def test_a_robust_guard_constraint_is_kept_clear_not_refused(tmp_path):
    """The flight constraint foot_height *is* the touchdown guard (0 at every planned switch).
    Robust, it was refused with the zero-at-switch hint; now it gets the clearance rows of its
    valleys (tubes/guard_clearance.py, issue 33) — the SLIP's foot rises, then falls: no
    valley, so the plan is the one of the constraint without a tube."""
    data = load_problem("slip_hopper").to_json()
    data["constraints"].append({"mode": "flight", "name": "foot_height", "robust": True,
                                "failure": None})
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    code, _, err = run(["solve", path, "--out", tmp_path / "r.json"])
    assert code == 0, err
    robust = json.loads((tmp_path / "r.json").read_text())
    data["constraints"][-1]["robust"] = False
    loose = solve(load_problem(data), "robust")
    assert loose.success
    assert abs(robust["cost"] - loose.cost) <= 1e-9 * abs(loose.cost)
