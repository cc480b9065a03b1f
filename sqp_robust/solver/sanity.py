"""Model sanity checks of a plan: guards that can switch, constraints that can be tightened.

A plan fixes the mode sequence; the solver only imposes g(x⁻) = 0 at the end of each mode, an
equality that is blind to the guard's sign.  A guard written with the wrong sign (negative in
its mode) gives the same plan, and a replay on the true hybrid system then switches at once.
These checks catch that before (and after) a solve:

**Guard rule** (paper §III: the switch happens when g crosses zero from above), for every
planned transition A → B, on the nominal trajectory of mode A at its RK4 sub-step points:

1. *armed*: g > 0 at some point of mode A before the planned switch.  A guard may be ≤ 0 when
   mode A is entered (the natural liftoff guard ℓ₀ − ℓ is exactly 0 at touchdown); it becomes
   *armed* once it is positive, and only an armed guard can fire.  The replay
   (:mod:`sqp_robust.analysis.montecarlo`) follows the same rule.  A guard that is never positive in its
   mode would fire at once: that is an error (its sign is usually reversed).
2. *crossing from above* at the planned switch: ġ = g_t + g_x f < −margin (the denominator of
   the saltation matrix, eq. 10), with margin = :data:`GUARD_RATE_MARGIN` · max|g| / T_A.
   Checked on a solution, and on an initial guess whose mode already ends on the guard
   (|g| ≤ :data:`ON_GUARD` · max|g|).

**Zero-at-switch constraints**: a robust constraint c ≥ ρ_c with ρ_c > 0 cannot hold where c
is 0 whatever the plan does — e.g. a contact force, or a friction cone (μF_z)² − F_x², of a
stance mode that ends at liftoff (F_z = 0 on the liftoff guard).  Such a constraint is detected
by sampling states on the guard surface g = 0 near the planned switch (Newton-projected random
perturbations); if |c| is 0 (to :data:`ZERO_TOLERANCE`) at all of them the robust solve is
rejected with a hint — for a constraint of the mode that ends there.  One of the mode that
*starts* there (after the reset: a spring-leg force with the actuator unloaded at touchdown)
is treated instead (issue 33, lever 4; :func:`vanishing_at_entry`): its tube is not imposed
at the switch instant nor on the early-switch branch, where c is 0 and negative by
construction, and the solve says so.  (A massless leg's ground force points along the leg, so both F_x and
F_z, and μF_z ± F_x with them, vanish at liftoff.)

Every failure raises :class:`ModelSanityError` with one line naming the transition, the mode
and the values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel, CompiledTransition
from sqp_robust.simulation.trajectory import ModeTrajectory, PlannedTrajectory

GUARD_RATE_MARGIN = 1e-6   # ġ must be below −margin, margin relative to max|g| / mode duration
ON_GUARD = 1e-3            # an initial guess "ends on the guard" when |g| ≤ ON_GUARD · max|g|
SURFACE_SAMPLES = 12       # states sampled on the guard surface per switch
SURFACE_SPREAD = 1e-2      # relative size of their perturbations
ZERO_TOLERANCE = 1e-8      # "identically 0": |c| ≤ this × (1 + max|c| along the mode)


class ModelSanityError(ValueError):
    """The model cannot produce the planned switches (one line naming transition and mode)."""


@dataclass(frozen=True)
class GuardProfile:
    """The guard of one planned transition along the nominal trajectory of its source mode."""

    transition: CompiledTransition
    t: np.ndarray           # (n_pts,) sub-step point times of the source mode
    g: np.ndarray           # (n_pts,) guard values
    g_dot: float            # ġ = g_t + g_x f at the planned switch (end of the mode)

    @property
    def label(self) -> str:
        return f"{self.transition.source}->{self.transition.target}"

    @property
    def scale(self) -> float:
        return float(np.abs(self.g).max(initial=0.0))

    def armed(self) -> bool:
        """g > 0 somewhere in the mode before the planned switch (the arming rule)."""
        return bool(np.any(self.g[:-1] > 0.0))

    def rate_margin(self) -> float:
        duration = max(float(self.t[-1] - self.t[0]), 1e-12)
        return GUARD_RATE_MARGIN * max(self.scale, 1e-12) / duration


def _mode_points(model: CompiledModel, traj: PlannedTrajectory, mt: ModeTrajectory):
    """y = (x, u, p, t) at every sub-step point of a mode, interval-major (n_pts, n_y)."""
    n_pts = mt.t.size
    u = traj.point_inputs(mt.index).reshape(n_pts, model.n_u)
    return model.stack(mt.x.reshape(n_pts, model.n_x), u, traj.p, mt.t.reshape(-1))


def guard_rate(model: CompiledModel, tr: CompiledTransition, y: np.ndarray) -> np.ndarray:
    """ġ = g_t + g_x f(y) at points y (…, n_y) of the source mode (inputs held constant)."""
    g = tr.guard(y, 1)
    f, _ = model.mode(tr.source).dynamics(y, 0)
    return g.jac[..., model.t_index] + np.einsum("...a,...a->...", g.jac[..., model.x_slice],
                                                 f.value)


def guard_profiles(model: CompiledModel, traj: PlannedTrajectory) -> list[GuardProfile]:
    """The guard of every planned switch over its source mode (see the module docstring)."""
    out = []
    for mt, nxt in zip(traj.modes[:-1], traj.modes[1:]):
        tr = model.transition(mt.name, nxt.name)
        y = _mode_points(model, traj, mt)
        g = tr.guard(y, 0).value
        out.append(GuardProfile(tr, mt.t.reshape(-1), g, float(guard_rate(model, tr, y[-1]))))
    return out


def check_guards(model: CompiledModel, traj: PlannedTrajectory, at: str) -> None:
    """Raise :class:`ModelSanityError` unless every planned guard is armed and crosses from
    above (rule 2 on a solution, ``at="solution"``, or where a guess ends on its guard)."""
    for prof in guard_profiles(model, traj):
        mode, where = prof.transition.source, f"transition {prof.label}"
        if not prof.armed():
            raise ModelSanityError(
                f"{where}: its guard is never positive in mode {mode} before the planned "
                f"switch ({at}: g = {prof.g[0]:.4g} at the start, t = {prof.t[0]:.4g} s, "
                f"max {prof.g[:-1].max(initial=prof.g[0]):.4g}, g = {prof.g[-1]:.4g} at the "
                f"switch, t = {prof.t[-1]:.4g} s); a guard must be positive in its mode and "
                "reach zero from above — is its sign reversed?")
        on_guard = at == "solution" or abs(prof.g[-1]) <= ON_GUARD * prof.scale
        if on_guard and not prof.g_dot < -prof.rate_margin():
            raise ModelSanityError(
                f"{where}: its guard does not cross zero from above at the planned switch out "
                f"of mode {mode} ({at}: t = {prof.t[-1]:.4g} s, g = {prof.g[-1]:.4g}, "
                f"ġ = g_t + g_x f = {prof.g_dot:.4g}, needs < {-prof.rate_margin():.3g}); "
                "the switch would be grazing or from below — is its sign reversed?")


def _project_on_guard(model: CompiledModel, tr: CompiledTransition, y: np.ndarray,
                      iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Newton steps in x (minimum norm) onto g = 0; returns (y, converged mask)."""
    xs = model.x_slice
    y = y.copy()
    for _ in range(iterations):
        g = tr.guard(y, 1)
        gx = g.jac[..., xs]
        norm2 = np.einsum("...a,...a->...", gx, gx)
        step = np.where(norm2 > 0, g.value / np.where(norm2 > 0, norm2, 1.0), 0.0)
        y[..., xs] -= step[..., None] * gx
    g = tr.guard(y, 0).value
    scale = 1.0 + np.abs(y[..., xs]).max(axis=-1)
    return y, np.abs(g) <= 1e-9 * scale


def _surface_samples(model: CompiledModel, tr: CompiledTransition, y_end: np.ndarray,
                     rng: np.random.Generator) -> Optional[np.ndarray]:
    """States on the guard surface near y_end (None when the projection fails)."""
    base, ok = _project_on_guard(model, tr, y_end[None])
    if not ok[0]:
        return None
    n = SURFACE_SAMPLES
    spread = SURFACE_SPREAD * (1.0 + np.abs(base[0]))
    pert = rng.standard_normal((n, model.n_y)) * spread
    pert[:, model.p_slice] = 0.0
    pert[:, model.t_index] = 0.0
    samples, ok = _project_on_guard(model, tr, base + pert)
    samples = samples[ok]
    return np.concatenate([base, samples]) if samples.size else base


_ZERO_HINT = ("mark it \"robust\": false in the problem (c ≥ 0 is then imposed without a "
              "tube), or write it so that it does not vanish with the guard — e.g. a friction "
              "cone as a ratio μ − |F_x|/F_z or the split form μF_z ± F_x only on modes that do "
              "not end at liftoff, a force bound F_z ≥ F_min > 0 on a mode that ends before "
              "liftoff, or end the mode with a guard on another quantity")


@dataclass(frozen=True)
class ZeroAtSwitch:
    """A robust constraint that is 0 everywhere on a planned switch's guard surface: of the
    source mode ``at its end`` (it is the guard, or vanishes with it) or of the target mode
    ``at its start`` (after the reset: a force that ramps from 0 at touchdown)."""

    switch: int
    mode: str
    constraint: str
    transition: str
    side: str
    largest: float
    samples: int

    @property
    def at_start(self) -> bool:
        return self.side == "at its start"

    def describe(self) -> str:
        return (f"constraint {self.constraint} of mode {self.mode} is robust but identically 0 "
                f"on the guard surface of transition {self.transition} (|c| ≤ "
                f"{self.largest:.2g} at {self.samples} states sampled on it, {self.side})")


def zero_at_switch(problem, model: CompiledModel, traj: PlannedTrajectory
                   ) -> list[ZeroAtSwitch]:
    """Every robust constraint 0 at every state sampled on a planned switch's guard surface
    (Newton-projected perturbations of the plan's switch state; module docstring)."""
    if not np.any(problem.delta_max > 0) and problem.x0_delta is None:
        return []
    robust = {(c.mode, c.name) for c in problem.constraints if c.tightened}
    rng = np.random.default_rng(0)
    n_x, us = model.n_x, model.u_slice
    out = []
    for j, (mt, nxt) in enumerate(zip(traj.modes[:-1], traj.modes[1:])):
        tr = model.transition(mt.name, nxt.name)
        y_end = _mode_points(model, traj, mt)[-1]
        samples = _surface_samples(model, tr, y_end, rng)
        if samples is None:
            continue
        x_plus = tr.reset(samples, 0).value
        y_plus = samples.copy()
        y_plus[..., :n_x] = x_plus
        y_plus[..., us] = nxt.inputs[0]
        for mode, y, side in ((mt.name, samples, "at its end"),
                              (nxt.name, y_plus, "at its start")):
            out += [ZeroAtSwitch(j, mode, name, f"{tr.source}->{tr.target}", side, largest,
                                 count)
                    for name, largest, count in _surface_zeros(model, traj, mode, y, robust)]
    return out


def check_zero_at_switch(problem, model: CompiledModel, traj: PlannedTrajectory) -> None:
    """Raise :class:`ModelSanityError` (with a hint) for a robust constraint of a robust solve
    that is 0 everywhere on a planned switch's guard surface at the end of its mode (so
    c ≥ ρ_c > 0 cannot hold).  One that vanishes at the *start* of its mode is treated by
    the rows instead (:func:`vanishing_at_entry`, issue 33 lever 4)."""
    for found in zero_at_switch(problem, model, traj):
        if not found.at_start and not _is_exit_guard(model, traj, found):
            raise ModelSanityError(f"{found.describe()}, so c ≥ ρ_c > 0 can never hold at "
                                   f"the planned switch; {_ZERO_HINT}")


def _is_exit_guard(model: CompiledModel, traj: PlannedTrajectory, found: ZeroAtSwitch) -> bool:
    """Whether the constraint found is the guard of its mode's exit itself: robust, it gets the
    clearance rows of its valleys (:mod:`sqp_robust.tubes.guard_clearance`), not a refusal."""
    from sqp_robust.tubes.continuous import guard_constraints

    source, target = found.transition.split("->")
    y_end = _mode_points(model, traj, traj.modes[found.switch])[-1]
    return bool(guard_constraints(model, source, target, [found.constraint], y_end))


def vanishing_at_entry(problem, z0=None) -> tuple[ZeroAtSwitch, ...]:
    """The robust constraints that are 0 on a planned switch's guard surface at the start of
    their mode (after the reset), found along the plan z0 (default: the initial guess)
    simulated at the nominal parameters; () when it cannot be simulated."""
    from sqp_robust.problem.layout import decision_bounds, initial_guess, plan_layout
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

    model = problem.compiled_model()
    lower, upper = decision_bounds(problem)
    z = np.clip(initial_guess(problem) if z0 is None else np.asarray(z0, float), lower, upper)
    try:
        with np.errstate(all="ignore"):
            traj = simulate_plan(model, plan_layout(problem), problem.x0, problem.p_nominal, z)
    except NUMERICAL_FAILURES:
        return ()
    return tuple(f for f in zero_at_switch(problem, model, traj) if f.at_start)


def _surface_zeros(model: CompiledModel, traj: PlannedTrajectory, mode: str, y: np.ndarray,
                   robust: set) -> list[tuple[str, float, int]]:
    """(name, largest |c|, samples) of every robust constraint of ``mode`` that is 0 at every
    guard-surface state ``y`` (relative to its magnitude along the planned mode)."""
    compiled = model.mode(mode)
    names = [n for n in compiled.constraint_names if (mode, n) in robust]
    if not names:
        return []
    mt = next(m for m in traj.modes if m.name == mode)
    along = compiled.constraints(_mode_points(model, traj, mt), 0).value
    values = compiled.constraints(y, 0).value
    out = []
    for name in names:
        j = compiled.constraint_names.index(name)
        scale = 1.0 + max(np.abs(along[:, j]).max(), np.abs(values[:, j]).max())
        if np.all(np.abs(values[:, j]) <= ZERO_TOLERANCE * scale):
            out.append((name, float(np.abs(values[:, j]).max()), values.shape[0]))
    return out


def check_start(problem, formulation: str, z0=None) -> None:
    """:func:`check_plan` at the starting point z0 (default: the problem's initial guess);
    skipped when it cannot be simulated (a solve then reports that itself)."""
    from sqp_robust.problem.layout import decision_bounds, initial_guess, plan_layout
    from sqp_robust.simulation.planned import simulate_plan
    from sqp_robust.simulation.trajectory import NUMERICAL_FAILURES

    lower, upper = decision_bounds(problem)
    z = np.clip(initial_guess(problem) if z0 is None else np.asarray(z0, float), lower, upper)
    try:
        with np.errstate(all="ignore"):
            traj = simulate_plan(problem.compiled_model(), plan_layout(problem), problem.x0,
                                 problem.p_nominal, z)
    except NUMERICAL_FAILURES:
        return
    check_plan(problem, traj, formulation, "initial guess" if z0 is None else "starting point")


def check_plan(problem, traj: PlannedTrajectory, formulation: str, at: str) -> None:
    """All sanity checks of a planned (nominal) trajectory; see the module docstring."""
    model = problem.compiled_model()
    check_guards(model, traj, at)
    if formulation != "nominal":
        check_zero_at_switch(problem, model, traj)


__all__ = ["ModelSanityError", "GuardProfile", "guard_profiles", "guard_rate", "check_guards",
           "check_zero_at_switch", "check_plan", "check_start", "GUARD_RATE_MARGIN",
           "ZeroAtSwitch", "zero_at_switch", "vanishing_at_entry"]
