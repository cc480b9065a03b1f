"""One front door: the object a user builds runs the whole method; the row kinds as classes."""

from dataclasses import replace

import numpy as np
import pytest

import sqp_robust as sr
from sqp_robust.problem import TubeOptions, load_problem
from sqp_robust.problem.layout import initial_guess
from sqp_robust.problem.schema import problem_from_dict
from sqp_robust.solver import iteration
from sqp_robust.solver.nlp import PlanningNLP
from sqp_robust.solver.sqp import SQPSolver
from sqp_robust.tubes import kinds
from sqp_robust.tubes.kinds import ROW_KINDS, result_kinds, row_kind
from sqp_robust.tubes.path import evaluate_path_constraints
from sqp_robust.tubes.rows import RowBlock, RowKind, causal_intervals


def test_the_solver_object_is_the_method():
    """SQPSolver(problem, "robust").solve() and sr.solve(problem, "robust") give one plan
    (cost to 1e-8, same iterations), back-off and all, on the contact-robust SLIP (it used
    to give 31.7730 in 3 iterations against 31.9153 in 6: the rounds lived in sr.solve)."""
    problem = load_problem("slip_hopper")
    assert not problem.tube_options.is_first_order
    a = SQPSolver(problem, "robust").solve()
    b = sr.solve(problem, "robust")
    assert a.status == b.status == "solved"
    assert abs(a.cost - b.cost) <= 1e-8 * abs(b.cost) and a.iterations == b.iterations
    assert a.backoff is not None and set(a.backoff) == set(b.backoff)
    assert a.cost > 31.9                 # the back-off is imposed (first-order: 31.6904)


def test_update_keeps_the_structure_and_gives_the_fresh_solvers_plan():
    """update(delta_max=…) solves what a solver built for the changed set solves (cost and
    plan to 1e-10), with the NLP's row structure and the QP object kept (osqp's update)."""
    problem = load_problem("slip_hopper").first_order()
    solver = SQPSolver(problem, "robust", strategy="direct")
    structure, qp = solver.nlp.structure, solver.qp
    half = solver.update(delta_max=0.5 * problem.delta_max).solve()
    fresh = SQPSolver(replace(problem, delta_max=0.5 * problem.delta_max), "robust",
                      strategy="direct").solve()
    assert solver.nlp.structure is structure and solver.qp is qp
    assert half.status == fresh.status == "solved"
    assert abs(half.cost - fresh.cost) <= 1e-10 * fresh.cost
    np.testing.assert_allclose(half.z, fresh.z, atol=1e-10)
    back = solver.update(delta_max=problem.delta_max).solve()
    assert abs(back.cost - sr.solve(problem, "robust", strategy="direct").cost) <= 1e-10 * back.cost
    with pytest.raises(ValueError, match="delta_max"):
        solver.update(delta_max=[0.1])
    with pytest.raises(ValueError, match="no initial-state"):
        solver.update(x0_delta=[0.0, 0.0])


def test_update_backoff_fixes_beta():
    """update(backoff=β) imposes that β (no updates inside the iteration): every row
    block's imposed margin c − ρ − β ≥ 0 with the given β."""
    problem = load_problem("slip_hopper")
    beta = {(1, "F_z", "constraint"): np.full(75, 2.0)}
    result = SQPSolver(problem, "robust").update(backoff=beta).solve()
    assert result.status == "solved" and result.backoff_rounds == ()
    rows = {(c["mode"], c["name"]): c for c in result.to_json()["constraints"]}
    fz = rows[("stance", "F_z")]
    np.testing.assert_allclose(fz["backoff"], 2.0)
    assert min(fz["imposed_margin"]) >= -1e-6
    margin = np.asarray(fz["value"]) - np.asarray(fz["radius"])
    assert margin.min() >= 2.0 - 1e-6


def test_the_continuation_runs_its_stages_on_one_solver(monkeypatch):
    """strategy="continuation": a nominal run and the robust stages — two iterations objects
    in all (the robust stages reuse the front door's NLP through update)."""
    built = []
    original = iteration.SQPIteration.__init__

    def counting(self, *args, **kwargs):
        built.append(args[1] if len(args) > 1 else kwargs.get("formulation"))
        original(self, *args, **kwargs)

    monkeypatch.setattr(iteration.SQPIteration, "__init__", counting)
    problem = load_problem("slip_hopper").first_order()
    result = sr.solve(problem, "robust", strategy="continuation")
    assert result.status == "solved" and "nominal" in result.message
    assert built == ["robust", "nominal"]
    assert abs(result.cost - 31.6904) < 1e-3


def test_row_kinds_are_registered_once_and_unknown_kinds_fail():
    names = [k.name for k in ROW_KINDS]
    assert names == ["constraint", "between", "ante", "post", "impact", "input", "scenario",
                     "transversality", "crossing", "entry_rate"]
    assert result_kinds("check_points") == ("between", "ante", "post", "impact",
                                            "transversality", "crossing", "entry_rate")
    with pytest.raises(ValueError, match="unknown row kind 'midpoint'.*constraint"):
        row_kind("midpoint")


class _ShiftedPoints(RowKind):
    """A test kind: every plan constraint again, at the plan points, 1 higher (c + 1 ≥ 0)."""

    name = "shifted"
    result_key = "check_points"

    def blocks(self, ctx):
        S = ctx.problem.substeps
        return [RowBlock(i, c.name, self.name, causal_intervals(m.intervals, S + 1), False)
                for i, m in enumerate(ctx.problem.modes)
                for c in ctx.problem.constraints if c.mode == m.name]

    def evaluate(self, ctx, rows, blocks):
        modes = ctx.problem.mode_names
        found = evaluate_path_constraints(rows.model, rows.traj,
                                          [(modes[b.mode_index], b.name) for b in blocks],
                                          rows.uncertainty, rows.derivatives)
        return [replace(c, kind=self.name, value=c.value + 1.0) for c in found]


def test_a_new_row_kind_is_one_class(monkeypatch):
    """A kind added to the registry is stacked by the NLP (its rows, their Jacobians) with
    no other change."""
    import sqp_robust.solver.nlp as nlp_module

    problem = load_problem("slip_hopper").first_order()
    plain = PlanningNLP(problem, "robust")
    z = sr.solve(problem, "robust").z
    monkeypatch.setattr(kinds, "ROW_KINDS", ROW_KINDS + (_ShiftedPoints(),))
    monkeypatch.setitem(kinds._BY_NAME, "shifted", _ShiftedPoints())
    monkeypatch.setattr(nlp_module, "ROW_KINDS", kinds.ROW_KINDS)
    extended = PlanningNLP(problem, "robust")
    a, b = plain.evaluate(z, linearise=True), extended.evaluate(z, linearise=True)
    n = a.tightened.size
    assert {blk.kind for blk in extended.structure.blocks} == {"constraint", "shifted"}
    values = np.concatenate([c.value for c in b.constraints if c.kind == "constraint"])
    np.testing.assert_allclose(b.tightened[n:], values + 1.0)
    np.testing.assert_allclose(b.tightened_z[:n], a.tightened_z)
    assert b.tightened.size == 2 * n


def test_one_default_tube_and_ellipsoid_is_the_papers():
    """A problem without ``tube``, an object's missing keys and ``TubeOptions()`` are the
    contact-robust tube; a norm alone and ``TubeOptions.first_order()`` the paper's."""
    assert TubeOptions() == TubeOptions.contact_robust()
    assert TubeOptions().second_order and TubeOptions().event_timing
    paper = TubeOptions.first_order()
    assert paper.is_first_order and not TubeOptions().is_first_order
    assert (paper.between_points, paper.event_timing, paper.second_order) == (0, False, False)
    data = load_problem("slip_hopper").to_json()
    data.pop("tube")
    assert problem_from_dict(data).tube_options == TubeOptions()
    data["tube"] = "ellipsoid"
    assert problem_from_dict(data).tube_options == paper
    data["tube"] = {"norm": "box"}
    box = problem_from_dict(data)
    assert box.tube == "box" and box.tube_options == TubeOptions()
    data["tube"] = {"norm": "box", "second_order": False}
    assert problem_from_dict(data).tube_options == replace(TubeOptions(), second_order=False)
    assert load_problem("slip_hopper").first_order().tube_options == paper


def test_the_old_first_order_property_still_answers_and_warns():
    with pytest.warns(DeprecationWarning, match="is_first_order"):
        assert TubeOptions.first_order().first_order is True
    with pytest.warns(DeprecationWarning):
        assert TubeOptions().first_order is False


def test_an_euler_singularity_in_a_tube_is_a_simulation_failure_not_a_bug(monkeypatch):
    # issue 35: a 3-D robust solve's event-window branch (one RK4 step over τ ± ρ_τ) reached
    # the ZYX-Euler singularity and the CLI said "internal error … this is a bug"; the NLP
    # now raises the planned simulation's SingularStateError, which the line search rejects
    from sqp_robust.compiled.rigid3d.contact import EulerSingularityError
    from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES, SingularStateError

    problem = load_problem("slip_hopper")
    nlp = PlanningNLP(problem, "robust")
    z = initial_guess(problem)
    kind, blocks = nlp._kinds[-1]

    def singular(*args, **kwargs):
        raise EulerSingularityError("pitch 1.5708 rad: the ZYX-Euler singularity")

    monkeypatch.setattr(kind, "evaluate", singular)
    with pytest.raises(SingularStateError, match="singularity") as caught:
        nlp.evaluate(z)
    assert isinstance(caught.value, NUMERICAL_FAILURES)
