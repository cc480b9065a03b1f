"""Second-order back-off: stencil Hessians, the ball bound, the replay."""

import numpy as np
import pytest

from sqp_robust.problem.layout import initial_guess
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.backoff import (backoff_of_hessians, hessian_stencil, second_order_backoff,
                                     stencil_hessians)


def test_stencil_hessian_is_exact_on_quadratics():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 4))
    H = A + A.T
    g = rng.normal(size=4)
    s = hessian_stencil(4, 0.5)
    assert s.shape == (1 + 8 + 24, 4)
    values = 1.0 + s @ g + 0.5 * np.einsum("bi,ij,bj->b", s, H, s)
    np.testing.assert_allclose(stencil_hessians(values, 4, 0.5), H, atol=1e-12)


def test_backoff_is_the_worst_quadratic_term_over_the_unit_ball():
    """½ min over ‖s‖ ≤ 1 of sᵀĤs, against a dense sampling of the sphere."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    H = A + A.T
    s = rng.normal(size=(200000, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    worst = -0.5 * np.einsum("bi,ij,bj->b", s, H, s).min()
    assert backoff_of_hessians(H) == pytest.approx(max(worst, 0.0), rel=1e-3)
    assert backoff_of_hessians(np.eye(3)) == 0.0       # convex: no back-off


def test_slip_backoff_has_a_value_per_row_point_and_is_positive_where_c_curves():
    """β for every point of every row block of the SLIP's checked constraints (stance F_z
    and z; the window rows too) and of its guard-crossing row, and for nothing else, finite and ≥ 0, and non-zero:
    F_z = k(ℓ₀ − z) + u is bilinear in (k, z(p)), so it curves in p."""
    from sqp_robust.solver.nlp import row_structure

    problem = load_problem("slip_hopper")
    z = initial_guess(problem)
    beta = second_order_backoff(problem, z, eps=0.25)
    checked = {(c.mode, c.name) for c in problem.constraints if c.failure}
    blocks = [b for b in row_structure(problem, "robust").blocks
              if (problem.mode_names[b.mode_index], b.name) in checked
              or b.kind == "crossing"]       # every switch's guard crossing (guard_crossing)
    assert set(beta) == {b.key for b in blocks}
    assert {k[2] for k in beta} == {"constraint", "between", "post", "crossing"}
    crossing = beta[(0, "guard_crossed", "crossing")]
    assert crossing.shape == (1,) and np.isfinite(crossing[0]) and crossing[0] >= 0
    assert all(beta[b.key].shape == (b.size,) for b in blocks)
    assert beta[(1, "F_z", "between")].shape == (15 * 4 * 3,)
    fz = beta[(1, "F_z", "constraint")]
    assert fz.shape == (15 * 5,) and np.all(np.isfinite(fz)) and np.all(fz >= 0)
    assert fz.max() > 0


def test_default_slip_plan_is_contact_robust():
    """The built-in slip_hopper solves with every tube option (between points, event windows,
    second order): every imposed margin c − ρ − β ≥ 0, β settled within the rounds, a cost
    above the first-order plan's, and no failure in 300 accurate replays; the result JSON says
    what was used."""
    import sqp_robust as sr

    problem = load_problem("slip_hopper")
    assert problem.tube_options.second_order and problem.tube_options.event_timing
    res = sr.solve(problem, "robust")
    assert res.status == "solved"
    data = res.to_json()
    assert data["tube"]["between_points"] == 3 and data["tube"]["second_order"] is True
    rows = data["constraints"] + data["check_points"]
    assert {c["kind"] for c in data["check_points"]} == {"between", "post", "transversality",
                                                         "crossing"}
    for row in rows:
        if row.get("tightened", True):
            assert min(row["imposed_margin"]) >= -1e-6, (row["name"], row.get("kind"))
    rounds = data["second_order"]
    assert len(rounds) >= 2 and rounds[-1]["change"] <= 0.05 * rounds[-1]["max_backoff"]
    assert res.cost > 31.69                                  # the first-order robust plan
    mc = sr.monte_carlo(problem, data, samples=300, seed=5, progress=False)
    assert mc["failed"] == 0
