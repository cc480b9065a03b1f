"""Initial guesses from the model: when does each planned contact happen under a given input?

A problem file names its initial guess (PROBLEMS.md).  For a landing, a good guess puts every
planned switch where the guard is reached under zero input: :func:`touchdown_times` integrates
each planned mode from x₀ until the guard of its transition crosses zero, applies the reset,
and goes on; δt_m = (t_m − t_{m−1}) / N_m then ends mode m on its guard.  :func:`hold_guess` does the same
for a problem (its x₀, its planned sequence) and checks that no other contact (a row whose
failure is ``unplanned_contact``) happens first: the guess of a 3-D landing, whose order of
touchdowns the dynamics decide (docs/urdf.md, "Planning for a 3-D robot").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem

UNPLANNED_CONTACT = "unplanned_contact"   # the failure label of a row that is a contact's gap


def touchdown_times(model: CompiledModel, modes: Sequence[str], x0, p,
                    u: Optional[np.ndarray] = None, horizon: float = 1.0) -> tuple[float, ...]:
    """The times of the planned switches ``modes[0] → modes[1] → …`` under the constant input
    ``u`` (default zero) from ``x0`` at parameters ``p``: each guard located as an event
    (DOP853, rtol = atol = 1e-12; the crossing from above), the reset applied at it.

    Raises :class:`RuntimeError` naming the switch that does not happen within ``horizon`` s
    of the previous one.
    """
    from scipy.integrate import solve_ivp

    p = np.asarray(p, dtype=float)
    u = np.zeros(model.n_u) if u is None else np.asarray(u, dtype=float)
    x, t = np.asarray(x0, dtype=float).copy(), 0.0
    times = []
    for source, target in zip(modes[:-1], modes[1:]):
        mode, tr = model.mode(source), model.transition(source, target)

        def rhs(s, xs, mode=mode):
            return mode.dynamics(model.stack(xs, u, p, s))[0].value

        def guard(s, xs, tr=tr):
            return float(tr.guard(model.stack(xs, u, p, s)).value)

        guard.terminal, guard.direction = True, -1
        sol = solve_ivp(rhs, (t, t + horizon), x, method="DOP853", events=guard,
                        rtol=1e-12, atol=1e-12)
        if not sol.t_events[0].size:
            raise RuntimeError(f"no {source} -> {target} switch within {horizon:g} s")
        t = float(sol.t_events[0][0])
        x = tr.reset(model.stack(sol.y_events[0][0], u, p, t)).value
        times.append(t)
    return tuple(times)


class GuessError(RuntimeError):
    """The hold input's simulation does not follow the planned mode sequence (one line)."""


@dataclass(frozen=True)
class HoldGuess:
    """What :func:`hold_guess` found: the simulated switches of the planned sequence under
    the hold input, the first unplanned contact of the last mode, and the δt of every mode
    that ends each mode on its guard (the last one before that contact)."""

    switch_times: tuple[float, ...]
    end_time: float                     # the end of the last mode
    first_contact: Optional[tuple[str, float]]   # (row, time) in the last mode, or None
    dts: tuple[float, ...]

    def apply(self, problem: Problem) -> Problem:
        """The problem with these δt as its initial guess (inputs unchanged)."""
        modes = tuple(replace(m, guess_dt=float(dt)) for m, dt in zip(problem.modes, self.dts))
        return replace(problem, modes=modes)


def _contact_rows(problem: Problem, mode: str, names: Sequence[str]) -> list[int]:
    """Indices (in the mode's constraint vector) of the problem's rows of ``mode`` whose
    failure is an unplanned contact: a foot's height above the ground that must not vanish."""
    rows = {c.name for c in problem.constraints
            if c.mode == mode and c.failure == UNPLANNED_CONTACT}
    return [i for i, n in enumerate(names) if n in rows]


def _run_mode(model: CompiledModel, problem: Problem, index: int, x, t: float, u, p,
              horizon: float):
    """Integrate phase ``index`` from (t, x) until its planned guard (the last phase: until
    an unplanned-contact row vanishes, or ``horizon``); the events of its contact rows too.
    Returns (time, state, row name or None, whether the planned guard ended it)."""
    from scipy.integrate import solve_ivp

    names = problem.mode_names
    mode = model.mode(names[index])
    rows = _contact_rows(problem, names[index], mode.constraint_names)

    def rhs(s, xs):
        return mode.dynamics(model.stack(xs, u, p, s))[0].value

    events, labels = [], []
    for i in rows:
        def row(s, xs, i=i):
            return float(mode.constraints(model.stack(xs, u, p, s)).value[i])
        events.append(row)
        labels.append(mode.constraint_names[i])
    if index + 1 < len(names):
        tr = model.transition(names[index], names[index + 1])

        def guard(s, xs):
            return float(tr.guard(model.stack(xs, u, p, s)).value)
        events.append(guard)
        labels.append(None)
    for ev in events:
        ev.terminal, ev.direction = True, -1
    sol = solve_ivp(rhs, (t, t + horizon), np.asarray(x, float), method="DOP853",
                    events=events, rtol=1e-10, atol=1e-10)
    hits = [(float(te[0]), k) for k, te in enumerate(sol.t_events) if te.size]
    if not hits:
        return float(sol.t[-1]), sol.y[:, -1], None, False
    te, k = min(hits)
    return te, sol.y_events[k][0], labels[k], labels[k] is None


def hold_guess(problem: Problem, u: Optional[np.ndarray] = None, p=None,
               last_fraction: float = 0.8, horizon: float = 1.0) -> HoldGuess:
    """The initial guess of a landing from the true hybrid dynamics under a hold input.

    The input ``u`` (default zero: for a model whose joint law is a PD hold of a posture,
    as examples/solo12_3d.py's, the robot holds its crouch) is applied from x₀ at ``p``
    (default nominal); each planned mode is integrated (DOP853, 1e-10) until the guard of
    its planned transition (the reset applied there), watching the problem's rows of that
    mode whose failure is ``unplanned_contact`` (the other feet's heights).  A planned
    mode in which such a row vanishes before the guard is a :class:`GuessError` naming the
    row, the mode and the time — the planned order of touchdowns is not the one the
    dynamics produce (write the problem in that order).  The last mode lasts its planned
    guess (N δt) or ``last_fraction`` of the time to its first unplanned contact, whichever
    is shorter.  δt_m = (duration of mode m) / N_m, clipped to the mode's δt bounds.
    """
    model = problem.compiled_model()
    p = problem.p_nominal if p is None else np.asarray(p, float)
    u = np.zeros(model.n_u) if u is None else np.asarray(u, float)
    names = problem.mode_names
    x, t, starts, first = np.asarray(problem.x0, float), 0.0, [0.0], None
    for index, name in enumerate(names):
        last = index + 1 == len(names)
        te, xe, row, on_guard = _run_mode(model, problem, index, x, t, u, p, horizon)
        if last:
            planned = problem.modes[index].intervals * problem.modes[index].guess_dt
            first = (row, te) if row is not None else None
            end = t + (min(planned, last_fraction * (te - t)) if row is not None else planned)
            starts.append(end)
            break
        if not on_guard:
            what = f"{row} vanishes" if row else "no switch happens"
            raise GuessError(f"mode {name}: {what} at t = {te:.6g} s under the hold input, "
                             f"before the planned switch to {names[index + 1]}")
        tr = model.transition(name, names[index + 1])
        x, t = tr.reset(model.stack(xe, u, p, te)).value, te
        starts.append(te)
    durations = np.diff(starts)
    dts = tuple(float(np.clip(d / m.intervals, *m.dt_bounds))
                for d, m in zip(durations, problem.modes))
    return HoldGuess(tuple(starts[1:-1]), float(starts[-1]), first, dts)
