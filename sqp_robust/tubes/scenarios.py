"""Scenario rows: a checked constraint of the plan at a fixed parameter vector (issue 23).

A :class:`Scenario` is a θ_s = (p_s[, x₀,s]) in the uncertainty set — in practice a worst case
the search of :mod:`sqp_robust.analysis.verify` found on the true system — and one constraint
(mode, name).  Its rows are

    c(x(t; z, θ_s), u, p_s, t) − b_s ≥ 0      at every RK4 sub-step point of the mode,

with x from single shooting at θ_s (:func:`~sqp_robust.simulation.planned.simulate_plan`
with ``tangents``, so ∂c/∂z is exact) and b_s ≥ 0 a constant offset of the scenario, frozen
within a solve.  What it models: the plan's own mode schedule at θ_s — the switches at the
planned times, each reset applied at the planned switch state — not the replay's event
times (a contact that comes early or late at θ_s is only represented through b_s, which the
refinement loop sets from the replay: :mod:`sqp_robust.solver.refinement`).  A plan that
satisfies its scenario rows is therefore verified on the true system again, not trusted.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.tubes.path import PathConstraint, evaluate_path_constraints
from sqp_robust.tubes.rows import RowBlock, RowContext, RowKind, RowPass, causal_intervals

KIND = "scenario"


@dataclass(frozen=True, eq=False)
class Scenario:
    """θ_s (p, then x₀ when the problem has an initial-state set), the constraint, b_s."""

    theta: np.ndarray
    mode: str
    constraint: str
    offset: float = 0.0

    def to_json(self) -> dict:
        return {"theta": np.asarray(self.theta).tolist(), "mode": self.mode,
                "constraint": self.constraint, "offset": float(self.offset)}

    @classmethod
    def from_json(cls, d: dict) -> "Scenario":
        return cls(np.asarray(d["theta"], dtype=float), str(d["mode"]), str(d["constraint"]),
                   float(d.get("offset", 0.0)))


def row_name(k: int, scenario: Scenario) -> str:
    """The row block name of scenario k: ``constraint@k`` (unique per mode and kind)."""
    return f"{scenario.constraint}@{k}"


def scenario_blocks(mode_names: Sequence[str], scenarios: Sequence[Scenario]):
    """(planned mode index, row block name) of every scenario's rows."""
    return [(i, row_name(k, s)) for k, s in enumerate(scenarios)
            for i, name in enumerate(mode_names) if name == s.mode]


def evaluate_scenarios(model, layout, x0, scenarios: Sequence[Scenario], z, uncertainty,
                       gains: Optional[Sequence[np.ndarray]] = None,
                       linearise: bool = False) -> list[PathConstraint]:
    """Every scenario's rows (kind ``scenario``, radius 0, value c − b_s) at z, with ∂/∂z when
    ``linearise``: one simulation per scenario (a handful: the search's worst cases), from the
    scenario's x₀ if θ_s has one, else the planned ``x0``."""
    out = []
    for k, s in enumerate(scenarios):
        theta = np.asarray(s.theta, dtype=float)
        p = theta[:model.n_p]
        start = theta[model.n_p:] if theta.size > model.n_p else x0
        traj = simulate_plan(model, layout, start, p, z, tangents=linearise, gains=gains)
        for c in evaluate_path_constraints(model, traj, [(s.mode, s.constraint)], uncertainty,
                                           "value" if linearise else "none"):
            out.append(dataclasses.replace(c, name=row_name(k, s), kind=KIND,
                                           value=c.value - s.offset,
                                           radius=np.zeros_like(c.value)))
    return out



@dataclass(frozen=True)
class ScenarioRound:
    """What a verifier tells the refinement loop about one plan (:mod:`sqp_robust.solver.
    refinement`): whether the true system fails somewhere in the set, the scenarios to add,
    and a JSON-ready log entry."""

    falsified: bool
    new: tuple[Scenario, ...] = ()
    entry: dict = dataclasses.field(default_factory=dict)


class ScenarioRows(RowKind):
    """The row kind of the scenarios of ``RowContext.scenarios``: c − b_s ≥ 0 at every
    sub-step point of the scenario's mode, at θ_s (:func:`evaluate_scenarios`); the result
    writes them with the scenarios (``scenarios``), not as rows."""

    name = KIND
    result_key = "scenarios"
    scales_radius = False

    def blocks(self, ctx: RowContext) -> list[RowBlock]:
        S = ctx.problem.substeps
        return [RowBlock(i, name, self.name,
                         causal_intervals(ctx.problem.modes[i].intervals, S + 1), False)
                for i, name in scenario_blocks(ctx.problem.mode_names, ctx.scenarios)]

    def evaluate(self, ctx: RowContext, rows: RowPass, blocks) -> list[PathConstraint]:
        traj = rows.traj
        return evaluate_scenarios(rows.model, traj.layout, ctx.problem.x0, ctx.scenarios,
                                  rows.z, rows.uncertainty, rows.gains,
                                  rows.derivatives != "none")
