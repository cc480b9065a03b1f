"""What :func:`sqp_robust.analysis.verify.verify` reports: :class:`VerifyResult` and its JSON.

JSON (strict: non-finite numbers are written as null; ``schema_version`` the package's
(:mod:`sqp_robust.common.version`), ``kind`` ``verify``): ``verdict`` (``falsified`` | ``no_violation_found``), ``worst_margin`` (in the
units of ``worst_constraint``; ``worst_margin_normalised`` in its tube radii), ``theta_worst``
(θ = p[, x₀], named by ``theta_names``), ``s_worst`` and ``s_norm`` (its scaled coordinates
and their norm per group: ≤ 1 inside the set), ``time_worst``; ``constraints``: per checked
constraint (and the contact, ``constraint`` = ``contact``, margin in s) its lowest margin
with θ, s and time (null margin: no replay was in that mode) and ``informative`` (false for
a guard, or a constraint vanishing with it, at its own switch: 0 by construction; the worst
margin is the worst informative one); ``replays`` (accurate replays of the search),
``replays_to_failure`` (1-based position of the first failing replay in the search's
evaluation order, null if none), ``numerical_failures`` (how many replays failed
numerically — failures, as Monte Carlo counts them — and the first one's position, θ and s);
``search`` (the evidence: starts by source, every
local search with its end, step, convergence and projected-gradient norm, how many ended at
the best point); ``confirmation`` (θ_worst replayed at a 10× tighter tolerance and by
fixed-step RK4); ``uncertainty_set``, ``integrator``, ``time_s``, ``cpu_s`` (the whole
command, the confirmation included).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.replays.engine import replay
from sqp_robust.replays.events import TIE_TOLERANCE
from sqp_robust.replays.options import IntegratorOptions

VERDICTS = ("falsified", "no_violation_found")
END_POINT = 1e-2        # end points of local searches closer than this (in s) are the same


def _float(v) -> Optional[float]:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _read(v, default=math.inf) -> float:
    return default if v is None else float(v)


@dataclass(frozen=True, eq=False)
class WorstCase:
    """The lowest replayed margin of one checked constraint (or the contact) over the set."""

    mode: str
    constraint: str
    label: str
    scale: float                 # its largest first-order tube radius over the plan
    margin: float                # +inf: no replay was in that mode
    theta: np.ndarray
    s: np.ndarray
    time: float
    failed: bool
    replay: int                  # index of that replay in the search's evaluation order
    informative: bool = True     # False: 0 by construction, at its own switch (a guard)

    @property
    def normalised(self) -> float:
        return self.margin / self.scale

    def to_json(self) -> dict:
        return {"mode": self.mode, "constraint": self.constraint, "label": self.label,
                "scale": self.scale, "margin": _float(self.margin),
                "normalised_margin": _float(self.normalised), "theta": self.theta.tolist(),
                "s": self.s.tolist(), "time": _float(self.time), "failed": self.failed,
                "replay": self.replay, "informative": self.informative}

    @classmethod
    def from_json(cls, d: dict) -> "WorstCase":
        return cls(d["mode"], d["constraint"], d["label"], float(d["scale"]),
                   _read(d["margin"]), np.asarray(d["theta"], dtype=float),
                   np.asarray(d["s"], dtype=float), _read(d["time"], math.nan),
                   bool(d["failed"]), int(d["replay"]), bool(d.get("informative", True)))


@dataclass(frozen=True, eq=False)
class VerifyResult:
    """The outcome of :func:`~sqp_robust.analysis.verify.verify` (module docstring for the JSON)."""

    problem: str
    formulation: str
    cost: float
    tube: object
    uncertainty_set: dict
    integrator: dict
    verdict: str
    constraints: tuple[WorstCase, ...]
    replays: int
    replays_to_failure: Optional[int]
    search: dict
    confirmation: dict
    time_s: float
    cpu_s: float
    schema_version: str = SCHEMA_VERSION
    numerical_failures: Optional[dict] = None    # {count, first_replay, theta, s}

    @property
    def worst(self) -> WorstCase:
        """The constraint with the lowest margin in tube radii, among the informative ones
        (not a guard at its own switch, 0 by construction) if any is."""
        return lowest_margin(self.constraints)

    @property
    def numerical(self) -> int:
        """Replays of the search that failed numerically."""
        return int((self.numerical_failures or {}).get("count", 0))

    @property
    def worst_margin(self) -> float:
        return self.worst.margin

    @property
    def theta_worst(self) -> np.ndarray:
        return self.worst.theta

    @property
    def falsified(self) -> bool:
        return self.verdict == "falsified"

    @classmethod
    def build(cls, problem, result, sset, options: IntegratorOptions, worst, replays: int,
              to_failure, search: dict, confirm, started: tuple[float, float],
              numerical: Optional[dict] = None):
        """The result of a finished search (``confirm(worst case)`` replays θ_worst again;
        ``started``: (perf_counter, process_time) at the start, so that ``time_s`` and
        ``cpu_s`` include the confirmation).  Falsified when a replayed θ fails: a margin
        < 0, or a replay that fails numerically (Monte Carlo's rule: the plan is not shown to
        hold where the system cannot be followed)."""
        numerical = numerical or {"count": 0}
        failed = any(w.failed for w in worst) or numerical.get("count", 0) > 0
        verdict = "falsified" if failed else "no_violation_found"
        confirmation = confirm(lowest_margin(worst))
        return cls(problem.name, result.formulation, float(result.cost), problem.tube_json,
                   sset.to_json(), options.to_json(), verdict, tuple(worst), replays,
                   to_failure, search, confirmation, time.perf_counter() - started[0],
                   time.process_time() - started[1], SCHEMA_VERSION, numerical)

    def to_json(self) -> dict:
        w = self.worst
        groups = self.uncertainty_set["groups"]
        names = self.uncertainty_set["uncertain"]
        s_norm = [float(np.linalg.norm([w.s[names.index(n)] for n in g])) for g in groups] \
            if self.uncertainty_set["shape"] == "ellipsoid" else [float(np.abs(w.s).max())]
        return {
            "kind": "verify", "schema_version": self.schema_version, "problem": self.problem,
            "formulation": self.formulation, "cost": self.cost, "tube": self.tube,
            "verdict": self.verdict, "worst_margin": _float(w.margin),
            "worst_margin_normalised": _float(w.normalised),
            "worst_constraint": {"mode": w.mode, "constraint": w.constraint, "label": w.label},
            "theta_names": self.uncertainty_set["names"], "theta_worst": w.theta.tolist(),
            "s_worst": w.s.tolist(), "s_norm": s_norm, "time_worst": _float(w.time),
            "constraints": [c.to_json() for c in self.constraints],
            "replays": self.replays, "replays_to_failure": self.replays_to_failure,
            "numerical_failures": self.numerical_failures or {"count": 0},
            "search": self.search, "confirmation": self.confirmation,
            "uncertainty_set": self.uncertainty_set, "integrator": self.integrator,
            "time_s": self.time_s, "cpu_s": self.cpu_s,
        }

    @classmethod
    def from_json(cls, d: dict) -> "VerifyResult":
        """Read back a report of :meth:`to_json` (ValueError naming what is wrong)."""
        if not isinstance(d, dict) or d.get("kind") != "verify":
            raise ValueError("not a verify report (kind must be 'verify')")
        if d.get("schema_version") != SCHEMA_VERSION:
            raise ValueError(f"verify report schema_version {d.get('schema_version')!r} is "
                             f"not {SCHEMA_VERSION}")
        if d.get("verdict") not in VERDICTS:
            raise ValueError(f"verdict must be one of {', '.join(VERDICTS)}")
        try:
            return cls(d["problem"], d["formulation"], float(d["cost"]), d["tube"],
                       d["uncertainty_set"], d["integrator"], d["verdict"],
                       tuple(WorstCase.from_json(c) for c in d["constraints"]),
                       int(d["replays"]), d["replays_to_failure"], d["search"],
                       d["confirmation"], float(d["time_s"]), float(d["cpu_s"]),
                       SCHEMA_VERSION, d.get("numerical_failures"))
        except KeyError as exc:
            raise ValueError(f"verify report: missing key {exc.args[0]!r}") from None

    def summary(self) -> str:
        """One line: the verdict, the worst informative margin and where, the replays (and
        how many failed numerically), the independent check."""
        w, c = self.worst, self.confirmation
        norm = ", ".join(f"{v:.3f}" for v in self.to_json()["s_norm"])
        first = "" if self.replays_to_failure is None else \
            f", first failure at replay {self.replays_to_failure}"
        numerical, lead = self.numerical_failures or {}, ""
        if numerical.get("count"):
            count = numerical["count"]
            which = "every replay" if count == self.replays else \
                f"{count} of {self.replays} replays"
            lead = (f"{which} failed numerically (first at replay "
                    f"{numerical['first_replay']}); ")
        if math.isfinite(w.margin):
            worst = (f"worst margin {_text(w.margin)} ({w.mode}.{w.constraint}, "
                     f"{_text(w.normalised)} tube radii) at ‖s‖ = {norm}, t = {_text(w.time)} s")
        else:
            worst = "no margin (no replay gave one)"
        return (f"{self.problem}: {self.verdict} — {lead}{worst}; {self.replays} "
                f"replay{'s' if self.replays != 1 else ''}{first}; {_check_text(c)}; "
                f"{self.time_s:.1f} s")


def lowest_margin(worst) -> WorstCase:
    """The lowest margin in tube radii among the informative columns (all, if none is)."""
    informative = [w for w in worst if w.informative] or list(worst)
    return min(informative, key=lambda w: w.normalised)


def _check_text(confirmation: dict) -> str:
    """The independent replay of θ_worst in words: it fails (label), or holds (margin ≥ 0),
    or counts no failure with a margin < 0; and whether it agrees with the search."""
    check = confirmation.get("fixed_step") or confirmation.get("tighter")
    margin = check["margin"]
    if check["failure"]:
        status = f"fails ({check['failure']})"
    elif margin is None or margin >= 0:
        status = "holds"
    else:
        status = "no failure counted"
    text = f"{check['method_short']}: {status}, margin {_text(margin)}"
    if check.get("agrees") is False:
        text += " — disagrees with the search"
    return text


def _text(v) -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return "0" if v == 0 else f"{v:.4g}"


def _projected_gradient_norm(sset, s, gradient) -> Optional[float]:
    if gradient is None:
        return None
    return float(np.linalg.norm(sset.project((s - gradient)[None])[0] - s))


def _column_name(columns, j: int) -> str:
    return "any" if j < 0 else f"{columns[j][0]}.{columns[j][1]}"


def search_evidence(budget, sources, chosen, ends, columns, sset, options, stencil) -> dict:
    """The ``search`` entry: starts by source, each local search's end, how many searches
    ended (or merged into one that ended) within END_POINT of the best end point, and how
    many distinct end points there are (any objective)."""
    searches = []
    for k, (i, e) in enumerate(zip(chosen, ends)):
        searches.append({
            "start": int(i), "source": str(sources[i]), "column": _column_name(columns,
                                                                               e.column),
            "start_s": e.start.tolist(), "start_value": _float(e.start_value),
            "s": e.s.tolist(), "value": _float(e.value),
            "s_norm": sset.norms(e.s[None])[0].tolist(), "rounds": e.rounds,
            "evaluations": e.evaluations, "step": e.step, "converged": e.converged,
            "merged_into": e.merged_into,
            "gradient": None if e.gradient is None else e.gradient.tolist(),
            "projected_gradient_norm": _projected_gradient_norm(sset, e.s, e.gradient)})
    best = min(range(len(ends)), key=lambda k: ends[k].value) if ends else None

    def root(k):
        while ends[k].merged_into is not None:
            k = ends[k].merged_into
        return k

    same = [k for k in range(len(ends)) if best is not None and
            np.linalg.norm(ends[root(k)].s - ends[best].s) <= END_POINT]
    distinct = []
    for e in ends:
        if e.merged_into is None and all(np.linalg.norm(e.s - d) > END_POINT for d in distinct):
            distinct.append(e.s)
    return {"budget": budget, "stencil_replays": stencil,
            "starts": dict(Counter(str(s) for s in sources)), "starts_replayed": len(sources),
            "options": {"initial_step": options.initial_step, "min_step": options.min_step,
                        "decrease": options.decrease},
            "local_searches": searches, "converged": sum(e.converged for e in ends),
            "merged": sum(e.merged_into is not None for e in ends),
            "distinct_end_points": len(distinct), "ended_at_best": len(same),
            "best_search": best}


def _column_of(columns, worst) -> int:
    return [(m, c) for m, c, _ in columns].index((worst.mode, worst.constraint))


def _grid_margin(rep, column, columns) -> float:
    """The column's smallest recorded value on a replay's grid (contact: T_end − τ_last)."""
    mode, name, _ = columns[column]
    if name == "contact" and column == len(columns) - 1:
        last = rep.switch_times[0, -1] if rep.switch_times.shape[1] else math.nan
        return float(rep.plan.mode_starts[-1] - last) if math.isfinite(last) else -math.inf
    values = []
    for i, rec in enumerate(rep.modes):
        if rec.name != mode or name not in rec.constraint_names:
            continue
        v = rec.constraints[0][..., rec.constraint_names.index(name)][rec.in_mode[0]]
        t = np.broadcast_to(rec.t, rec.in_mode[0].shape)[rec.in_mode[0]]
        exit_time = rep.switch_times[0, i] if i < rep.switch_times.shape[1] else math.nan
        # at the sample's own switch out of the mode (a guard an input jump fired, or the
        # grid point of the event) a value < 0 is the switch, not a failure: the replay's rule
        at_switch = np.abs(t - exit_time) <= TIE_TOLERANCE
        values.append(np.where(at_switch & (v < 0), 0.0, v))
    values = np.concatenate(values) if values else np.zeros(0)
    return float(values.min()) if values.size else math.inf


def confirm(model, plan, sset, worst: WorstCase, columns, options: IntegratorOptions,
            fine_step: float) -> dict:
    """θ_worst replayed again: the accurate replay at 10× tighter tolerance (its margin) and,
    for an open-loop plan, fixed-step RK4 with h ≤ ``fine_step`` on the refined plan grid
    with crossings located on every step (its failure and its margin on that grid)."""
    P, X0 = sset.split(worst.theta[None])
    j = _column_of(columns, worst)
    tight_options = options.tighter()
    tight = replay(model, plan, P, record=False, x0_samples=X0, options=tight_options,
                   margins=True)
    tight_margin = float(np.append(tight.margins[0], tight.contact_margin[0])[j])
    out = {"theta": worst.theta.tolist(), "constraint": _column_name(columns, j),
           "margin": _float(worst.margin),
           "tighter": {"method": "accurate replay (DOPRI5) at rtol "
                                 f"{tight_options.rtol:g}, atol {tight_options.atol:g}",
                       "method_short": "10x tighter replay", "failure": tight.failure[0],
                       "margin": _float(tight_margin),
                       "difference": _float(tight_margin - worst.margin)}}
    if not plan.closed_loop:
        fine = replay(model, plan.refined(fine_step), P, record=True, x0_samples=X0,
                      options=IntegratorOptions.rk4_grid())
        grid = _grid_margin(fine, j, columns)
        out["fixed_step"] = {
            "method": f"fixed-step RK4, h <= {fine_step:g} s (the plan grid refined), guard "
                      "and constraint crossings located by root finding on every step",
            "method_short": "fixed-step RK4 replay", "failure": fine.failure[0],
            "failure_time": _float(fine.failure_time[0]), "margin": _float(grid),
            "agrees": bool((fine.failure[0] is not None) == worst.failed)}
    return out
