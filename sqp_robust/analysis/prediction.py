"""First-order (eq. 12) and extended (eqs. 18–20) predictions of perturbed hybrid trajectories.

The first-order prediction x̃(t) = x_n(t) + Π(t) Δp resets Π at the *nominal* switch time τ
(Remark 1), so it is wrong between τ and the perturbed τ̄.  The extended prediction continues
the ante-event trajectory past τ and the post-event trajectory back before τ (eqs. 18–19,
each with its own sensitivity), and switches between the two branches at the predicted time
τ + Δτ with Δτ from eq. 15 (eq. 20).  The truth comes from the event-driven replay
(:func:`sqp_robust.replays.engine.replay`, the accurate integrator at rtol 1e-10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sqp_robust.common.version import SCHEMA_VERSION
from sqp_robust.models import units_of
from sqp_robust.problem.layout import PlanLayout, initial_guess, plan_layout
from sqp_robust.problem.loading import load_problem
from sqp_robust.problem.uncertainty import SensitivitySpec
from sqp_robust.replays.engine import replay
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan
from sqp_robust.simulation.planned import simulate_plan
from sqp_robust.solver.sanity import ON_GUARD, guard_profiles

TRUTH = IntegratorOptions(rtol=1e-10, atol=1e-12)   # the perturbed truth: the accurate replay


def _unique_points(a: np.ndarray) -> np.ndarray:
    """(N, S+1, …) sub-step records → the N·S + 1 distinct points of the mode, in time order."""
    return np.concatenate([a[:, :-1].reshape((-1,) + a.shape[2:]), a[-1:, -1]], axis=0)


def _branch(model, mode: str, x, theta, u, p, dt: float, intervals: int, substeps: int,
            t0: float):
    """Simulate ``mode`` from (x, Θ) at t0 with constant input u for ``intervals`` steps of
    ``dt`` (negative: backwards in time); returns the distinct points (x, Θ)."""
    layout = PlanLayout((mode,), (intervals,), model.n_u, substeps)
    z = layout.pack([np.tile(u, (intervals, 1))], [dt])
    spec = SensitivitySpec(np.array(theta, dtype=float), np.eye(model.n_p))
    mt = simulate_plan(model, layout, x, p, z, spec, t0=t0).modes[0]
    return _unique_points(mt.x), _unique_points(mt.theta)


@dataclass(frozen=True)
class SensitivityReport:
    """What :func:`sensitivity_report` computes, field by field; :meth:`to_json` is the
    sensitivity JSON of METHOD.md (``t``, ``x_nominal``, ``Pi`` per time × n_x × n_p,
    ``perturbations``) and :meth:`from_json` reads it back.  ``report["key"]`` reads a key
    of that JSON (as 0.2's dict-backed report did)."""

    problem: str
    model: str
    states: tuple
    inputs: tuple
    units: dict
    parameters: dict                 # names, nominal, delta_max
    t: list                          # every distinct sub-step point, in time order
    mode: list                       # the mode index of each point
    x_nominal: list
    Pi: list                         # Θ = ∂x/∂p at each point (n_x × n_p)
    switch_times: list
    guard_residuals: list
    guards: list
    extensions: list                 # per switch: the extended ante/post branches (eqs. 18–19)
    perturbations: list              # per p̄: the truth, both predictions and their errors

    FIELDS = ("problem", "model", "states", "inputs", "units", "parameters", "t", "mode",
              "x_nominal", "Pi", "switch_times", "guard_residuals", "guards", "extensions",
              "perturbations")

    def __getitem__(self, key):        # the report reads like its JSON
        return self.to_json()[key]

    @property
    def data(self) -> dict:
        """The report's JSON (0.2's name for it)."""
        return self.to_json()

    def to_json(self) -> dict:
        out = {"schema_version": SCHEMA_VERSION, "kind": "sensitivity"}
        out.update({name: getattr(self, name) for name in self.FIELDS})
        out["states"], out["inputs"] = list(self.states), list(self.inputs)
        out["p_nominal"] = self.parameters["nominal"]   # 0.1's key: parameters.nominal
        return out

    @classmethod
    def from_json(cls, data: dict) -> "SensitivityReport":
        missing = [k for k in cls.FIELDS if k not in data and k not in OPTIONAL_KEYS]
        if data.get("kind") != "sensitivity" or missing:
            raise ValueError("not a sensitivity report of `sqp-robust sensitivity`"
                             + (f" (missing {', '.join(missing)})" if missing else ""))
        values = {k: data.get(k, OPTIONAL_KEYS.get(k)) for k in cls.FIELDS}
        values["states"], values["inputs"] = tuple(values["states"]), tuple(values["inputs"])
        if not values["parameters"]:
            values["parameters"] = {"nominal": data.get("p_nominal", [])}
        return cls(**values)


# keys a report of an earlier version may lack, and what they read as
OPTIONAL_KEYS = {"problem": None, "model": None, "inputs": (), "units": {}, "parameters": {},
                 "mode": [], "switch_times": [], "guard_residuals": [], "guards": [],
                 "extensions": []}


def _extensions(model, layout: PlanLayout, z, traj, t):
    """Extended branches around every switch j (mode j → j+1), eqs. 18–19: the ante branch
    forward over mode j+1's points, the post branch backward over mode j's points."""
    inputs, dts = layout.unpack(z)
    p_n, S = traj.p, layout.substeps
    ante, post = [], []
    for j, sw in enumerate(traj.switches):
        tau = t[j][-1]
        ante.append(_branch(model, layout.modes[j], sw.x_minus, sw.theta_minus, inputs[j][-1],
                            p_n, dts[j + 1], layout.intervals[j + 1], S, tau))
        xb, thb = _branch(model, layout.modes[j + 1], sw.x_plus, sw.theta_plus,
                          inputs[j + 1][0], p_n, -dts[j], layout.intervals[j], S, tau)
        post.append((xb[::-1], thb[::-1]))
    return ante, post


def _predictions(traj, t, x, th, ante, post, dp):
    """First-order x_n + ΠΔp (eq. 12) and extended (eq. 20) predictions per mode."""
    first = [xi + thi @ dp for xi, thi in zip(x, th)]
    ext = [f.copy() for f in first]
    for j, sw in enumerate(traj.switches):
        tau_hat = t[j][-1] + float(sw.dtau_dtheta @ dp)
        late = t[j] > tau_hat                       # mode j's points already past τ + Δτ
        ext[j][late] = (post[j][0] + post[j][1] @ dp)[late]
        early = t[j + 1] <= tau_hat                 # mode j+1's points still before it
        ext[j + 1][early] = (ante[j][0] + ante[j][1] @ dp)[early]
    return first, ext


def switch_windows(t, true_switches, predicted) -> tuple[list, list]:
    """Per planned switch j: the window [lo, hi] spanning the nominal, the predicted (eq. 15)
    and the true switch time, and inside it the *mismatch* [min, max] of the predicted and the
    true one (to the horizon end if the truth never switches).  In the mismatch the extended
    prediction (eq. 20) is past the switch and the truth not (or the reverse), so it differs
    from the truth by the jump of the reset (a velocity reversal) however good it is
    elsewhere; in the rest of the window it is on the truth's branch and the first-order
    prediction is not."""
    end = float(t[-1][-1])
    windows, mismatch = [], []
    for j, tau_pred in enumerate(predicted):
        tau, tau_true = float(t[j][-1]), float(true_switches[j])
        tau_true = tau_true if np.isfinite(tau_true) else end
        windows.append([min(tau, tau_pred, tau_true), max(tau, tau_pred, tau_true)])
        mismatch.append([min(tau_pred, tau_true), max(tau_pred, tau_true)])
    return windows, mismatch


def _errors(model, t, true, first, ext, true_switches, predicted) -> dict:
    """Max |prediction − truth| per state: overall, away from every switch window, in the
    window on the truth's side of the predicted switch, and in the mismatch between the
    predicted and the true switch (:func:`switch_windows`).  The scalar
    ``max_error_first_order`` / ``_extended`` are those of the first state."""
    err_first = np.concatenate([np.abs(f - tr) for f, tr in zip(first, true)])
    err_ext = np.concatenate([np.abs(e - tr) for e, tr in zip(ext, true)])
    times = np.concatenate(t)
    windows, mismatch = switch_windows(t, true_switches, predicted)

    def inside(spans):
        mask = np.zeros(times.size, dtype=bool)
        for lo, hi in spans:
            mask |= (times >= lo) & (times <= hi)
        return mask

    near, wrong_side = inside(windows), inside(mismatch)

    def by_state(mask):
        a = err_first[mask].max(axis=0) if mask.any() else np.zeros(model.n_x)
        b = err_ext[mask].max(axis=0) if mask.any() else np.zeros(model.n_x)
        return {name: {"first_order": float(ea), "extended": float(eb)}
                for name, ea, eb in zip(model.state_names, a, b)}

    return {
        "max_error_state": model.state_names[0],
        "max_error_first_order": float(err_first[:, 0].max()),
        "max_error_extended": float(err_ext[:, 0].max()),
        "max_error_first_order_per_state": err_first.max(axis=0).tolist(),
        "max_error_extended_per_state": err_ext.max(axis=0).tolist(),
        "max_error_by_state": by_state(np.ones(times.size, dtype=bool)),
        "switch_windows": windows, "switch_mismatch": mismatch,
        "max_error_away_from_switch_by_state": by_state(~near),
        "max_error_near_switch_by_state": by_state(near & ~wrong_side),
        "max_error_switch_mismatch_by_state": by_state(wrong_side),
    }


def guard_reached(model, traj) -> list[dict]:
    """Per planned switch of the initial-guess plan: whether it sits on its guard (|g| ≤
    ON_GUARD · max|g| over the source mode, the rule of
    :func:`sqp_robust.solver.sanity.check_guards`), with g there and the time.  A switch off
    its guard is no event of the nominal trajectory: Π's jump there (eq. 13) and the
    switch-time prediction (eq. 15) are of a switch the system does not make."""
    return [{"transition": prof.label, "reached": bool(abs(prof.g[-1]) <= ON_GUARD *
                                                       prof.scale),
             "guard": float(prof.g[-1]), "t": float(prof.t[-1])}
            for prof in guard_profiles(model, traj)]


def sensitivity_report(problem, perturbations) -> SensitivityReport:
    """Nominal trajectory with Π, first-order and extended predictions against the truth.

    ``problem`` is a Problem, a built-in name or a path; ``perturbations`` a list of
    parameter vectors (each of n_p values).  The plan is the problem's initial guess; its
    planned switches should sit on the guards (their residuals are ``guard_residuals``).
    """
    problem = load_problem(problem)
    model = problem.compiled_model()
    perturbations = [np.asarray(p, dtype=float).reshape(-1) for p in perturbations]
    for i, p in enumerate(perturbations):
        if p.size != model.n_p or not np.all(np.isfinite(p)):
            raise ValueError(f"perturbation {i}: expected {model.n_p} finite values "
                             f"({', '.join(model.parameter_names)}), got {p.size}")
    layout = plan_layout(problem)
    z = initial_guess(problem)
    p_n = problem.p_nominal
    traj = simulate_plan(model, layout, problem.x0, p_n, z,
                         SensitivitySpec.parameters(model.n_x, model.n_p))
    t = [_unique_points(mt.t) for mt in traj.modes]
    x = [_unique_points(mt.x) for mt in traj.modes]
    th = [_unique_points(mt.theta) for mt in traj.modes]
    ante, post = _extensions(model, layout, z, traj, t)
    P = np.array(perturbations, dtype=float).reshape(-1, model.n_p)
    truth = replay(model, ReplayPlan.from_decision(problem, layout, z), P,
                   options=TRUTH) if len(P) else None
    out = []
    for b, p in enumerate(P):
        first, ext = _predictions(traj, t, x, th, ante, post, p - p_n)
        true = [_unique_points(rec.x[b]) for rec in truth.modes]
        predicted = [float(t[j][-1] + sw.dtau_dtheta @ (p - p_n))
                     for j, sw in enumerate(traj.switches)]
        out.append({
            "p": p.tolist(),
            "x_true": np.concatenate(true).tolist(),
            "x_first_order": np.concatenate(first).tolist(),
            "x_extended": np.concatenate(ext).tolist(),
            "switch_times_true": truth.switch_times[b].tolist(),
            "switch_times_predicted": predicted,
            **_errors(model, t, true, first, ext, truth.switch_times[b], predicted),
        })
    return SensitivityReport(
        problem=problem.name, model=model.name,
        states=tuple(model.state_names), inputs=tuple(model.input_names),
        units=units_of(model),
        parameters={"names": list(model.parameter_names), "nominal": p_n.tolist(),
                    "delta_max": problem.delta_max.tolist()},
        t=np.concatenate(t).tolist(),
        mode=np.concatenate([np.full(len(ti), i) for i, ti in enumerate(t)]).tolist(),
        x_nominal=np.concatenate(x).tolist(),
        Pi=np.concatenate(th).tolist(),
        switch_times=[float(ti[-1]) for ti in t[:-1]],
        guard_residuals=[sw.guard for sw in traj.switches],
        guards=guard_reached(model, traj),
        extensions=[{"ante_t": t[j + 1].tolist(), "ante_x": ante[j][0].tolist(),
                     "post_t": t[j].tolist(), "post_x": post[j][0].tolist()}
                    for j in range(len(traj.switches))],
        perturbations=out)
